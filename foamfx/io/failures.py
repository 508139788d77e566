"""Solver failures recorded in a water cache: what foamfx sim writes and foamfx inspect reads.

A frame whose pressure solve stopped at its iteration cap, or that needed
more substeps than ``max_substeps``, is counted in its ``__meta__``
(``failures``) and in running totals in the manifest (``failures``); see
docs/solver.md, "Failures". This module holds both ends of that record so
the solver and the inspector (which must not import the solver) agree on it.
"""


class FailureLog:
    """Running totals of solver failures over a cache's frames (the manifest's ``failures``)."""

    def __init__(self, totals=None):
        totals = totals or {}
        self.pressure_substeps = int(totals.get("pressure_unconverged_substeps", 0))
        self.pressure_frames = list(totals.get("pressure_unconverged_frames", []))
        self.capped_frames = list(totals.get("substeps_capped_frames", []))

    def record(self, frame, stats):
        """Count the failures of ``frame`` (FrameStats); True when there were any."""
        unconverged = stats.pressure_unconverged
        if unconverged:
            self.pressure_substeps += unconverged
            self.pressure_frames.append(int(frame))
        if stats.substeps_capped:
            self.capped_frames.append(int(frame))
        return bool(unconverged or stats.substeps_capped)

    def as_dict(self):
        return {"pressure_unconverged_substeps": self.pressure_substeps,
                "pressure_unconverged_frames": list(self.pressure_frames),
                "substeps_capped_frames": list(self.capped_frames)}

    @property
    def frames(self):
        return len(set(self.pressure_frames) | set(self.capped_frames))


def frame_failures(meta):
    """The solver failures of one water frame, from its ``__meta__``."""
    f = meta["failures"]
    return {"pressure_unconverged": int(f.get("pressure_unconverged", 0)),
            "substeps_capped": bool(f.get("substeps_capped", False)),
            "substeps": meta.get("substeps"), "substeps_needed": meta.get("substeps_needed"),
            "max_speed": meta.get("max_speed"), "pressure_residual": meta.get("pressure_residual")}


def totals(manifest_failures):
    """The manifest's running failure totals (None for a cache written before they existed)."""
    if manifest_failures is None:
        return None
    pressure = sorted(manifest_failures.get("pressure_unconverged_frames", []))
    capped = sorted(manifest_failures.get("substeps_capped_frames", []))
    return {"pressure_unconverged_substeps": int(manifest_failures.get("pressure_unconverged_substeps", 0)),
            "pressure_unconverged_frames": pressure, "substeps_capped_frames": capped,
            "failed_frames": len(set(pressure) | set(capped))}


def summary_line(f):
    """One line of text for the totals ``f`` of :func:`totals`."""
    if f is None:
        return "solver failures: not recorded (cache written before foamfx counted them)"
    if not f["failed_frames"]:
        return "solver failures: none"
    parts = []
    if f["pressure_unconverged_frames"]:
        parts.append(f"pressure solve unconverged in {f['pressure_unconverged_substeps']} substeps of "
                     f"{frame_list(f['pressure_unconverged_frames'])}")
    if f["substeps_capped_frames"]:
        parts.append(f"substeps capped at max_substeps in {frame_list(f['substeps_capped_frames'])}")
    return f"solver failures in {f['failed_frames']} frames: " + "; ".join(parts)


def frame_list(frames, shown=8):
    """"frames 2, 3, 4" (the first ``shown`` of them, then the count)."""
    head = ", ".join(str(f) for f in frames[:shown])
    more = f", ... ({len(frames)} in all)" if len(frames) > shown else ""
    return f"{'frame' if len(frames) == 1 else 'frames'} {head}{more}"


def frame_note(entry):
    """"  ! ..." for a per-frame report entry with a failure, else ""."""
    f = entry.get("failures") if entry else None
    if not f or not (f["pressure_unconverged"] or f["substeps_capped"]):
        return ""
    notes = []
    if f["pressure_unconverged"]:
        notes.append(f"pressure unconverged in {f['pressure_unconverged']}/{f['substeps']} substeps")
    if f["substeps_capped"]:
        notes.append(f"needed {f['substeps_needed']} substeps, ran {f['substeps']}")
    return "  ! " + ", ".join(notes)
