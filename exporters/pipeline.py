"""``export``: caches in, USD / OpenVDB / point-cloud files out, frame by frame.

Each output file is written atomically, so a file that exists is complete:
re-running skips every frame whose file exists (``force=True`` rewrites).
The USD root stage is rebuilt at the end of every run from the files on
disk, also when a bad frame stops the run part-way.

The work is a plan and independent frames, so frames can run anywhere
(foamfx.farm)::

    plan = plan_export(out_dir, usd=True, vdb=True)   # checks, settings (pickles)
    for f in plan.frames:
        export_frame(plan, f)                         # USD layer, VDB, PLY/VTU of frame f
    finish_export(plan)                               # the clip root, from the files on disk

:func:`export` is the serial path on top and returns an :class:`ExportReport`.
"""

import contextlib
import sys
from dataclasses import dataclass, field
from pathlib import Path

from foamfx.io.atomic import remove_stale_temporaries
from foamfx.io.cache import shot_root
from exporters.filecheck import is_whole
from foamfx.io.lock import locks_output
from foamfx.core.errors import FoamfxError
from exporters import layout
from exporters.filecheck import is_whole
from foamfx.core.frames import parse_frames, select_frames
from foamfx.io.lock import locks_output


@dataclass
class ExportReport:
    """What one export run did: files written and skipped per format, the root stage."""

    frames: list = field(default_factory=list)
    written: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)
    root: Path = None

    def count(self, fmt, written=True):
        return (self.written if written else self.skipped).get(fmt, 0)

    def _add(self, fmt, written):
        target = self.written if written else self.skipped
        target[fmt] = target.get(fmt, 0) + 1


def _targets(out_dir, frame, kinds, usd, vdb, point_formats):
    """``[(format, path, kinds)]`` of the files frame ``frame`` produces."""
    targets = []
    if usd:
        targets.append(("usd", layout.usd_frame_path(out_dir, frame), kinds))
    if vdb:
        targets.append(("vdb", layout.vdb_frame_path(out_dir, frame), kinds))
    for fmt in point_formats:
        targets += [(fmt, layout.points_frame_path(out_dir, kind, frame, fmt), [kind]) for kind in kinds]
    return targets


@dataclass
class ExportPlan:
    """What every frame of an export shares: paths, formats and settings (plain values; it pickles)."""

    out_dir: Path  # where the files go
    frames: list
    kinds: list
    usd: bool
    vdb: bool
    point_formats: list
    points: bool
    settings: dict
    grid_settings: object = None
    shot_dir: Path = None  # where the caches are (default: out_dir)
    attributes: tuple = None  # cache attributes to USD and VDB (layout.select_attributes); None: every one

    def caches(self):
        return layout.open_caches(self.shot_dir or self.out_dir)

    def targets(self, frame):
        return _targets(self.out_dir, frame, self.kinds, self.usd, self.vdb, self.point_formats)


def plan_export(shot_dir, *, out=None, usd=True, vdb=True, ply=False, vtu=False, points=False, frames=None,
                voxel_size=None, half=True, attributes=None):
    """Check the caches and options of an export and fix its frames and settings (see :func:`export`).

    Also removes temporaries a killed writer left behind: call it once, in the
    process that plans, before any :func:`export_frame`.
    """
    caches = layout.open_caches(shot_dir)
    layout.check_attribute_names(attributes, caches)
    out_dir = Path(out) if out is not None else shot_root(shot_dir)
    span = frames if isinstance(frames, tuple) else parse_frames(frames)
    grid_settings = None
    if vdb:
        from exporters.vdb import GridSettings, require_pyopenvdb

        require_pyopenvdb()
        first = next(iter(caches.values())).manifest
        grid_settings = GridSettings(caches["water"].manifest if "water" in caches else first,
                                     voxel_size=voxel_size, half=half)
    point_formats = [fmt for fmt, on in (("ply", ply), ("vtu", vtu)) if on]
    settings = layout.stage_settings(caches)
    available = sorted(set().union(*(c.frames for c in caches.values())))
    selected = select_frames(available, span)
    if not selected:
        have = f"{available[0]}..{available[-1]}" if available else "none"
        raise FoamfxError(f"{shot_dir}: no cache frames in --frames {frames} (frames: {have})")
    _remove_temporaries(out_dir)
    return ExportPlan(out_dir=out_dir.resolve(), frames=selected, kinds=list(caches), usd=usd, vdb=vdb,
                      point_formats=point_formats, points=points, settings=settings, grid_settings=grid_settings,
                      shot_dir=Path(shot_dir).resolve(),
                      attributes=None if attributes is None else tuple(attributes))


def export_frame(plan, frame, force=False, caches=None):
    """Write the files of ``frame`` that are missing (all with ``force``); ``[(format, written)]``.

    Idempotent and atomic: run twice, or again after a killed worker, it
    leaves the same files. ``caches`` (``{kind: Cache}``) saves re-opening them.
    """
    todo, done = [], []
    for target in plan.targets(frame):
        # a short file left by a full disk is redone
        (todo if force or not is_whole(target[1]) else done).append(target)
    if not todo:
        return [(fmt, False) for fmt, _, _ in done]
    caches = plan.caches() if caches is None else caches
    sets = {kind: layout.load_set(caches[kind], frame) for kind in plan.kinds}
    chosen = {kind: layout.select_attributes(pset, plan.attributes) for kind, pset in sets.items()}
    for fmt, path, which in todo:
        if fmt == "usd":
            from exporters.usd import write_frame_layer

            write_frame_layer(path, frame, [chosen[k] for k in which], plan.settings, points=plan.points)
        elif fmt == "vdb":
            from exporters.vdb import write_vdb_frame

            write_vdb_frame(path, frame, [chosen[k] for k in which], plan.grid_settings)
        else:
            from exporters.ply import write_point_cloud

            write_point_cloud(path, sets[which[0]], fmt)
    return [(fmt, False) for fmt, _, _ in done] + [(fmt, True) for fmt, _, _ in todo]


def finish_export(plan):
    """The USD root stage from the frame layers and VDB files on disk (None without USD or VDB)."""
    if plan.usd or plan.vdb:
        return _write_root(plan.out_dir, plan.settings)
    return None


@locks_output(lambda a: a["out"] if a["out"] is not None else shot_root(a["shot_dir"]), "export", create=False)
def export(shot_dir: "str | Path", *, out: "str | Path | None" = None, usd: bool = True, vdb: bool = True,
           ply: bool = False, vtu: bool = False, points: bool = False, frames=None,
           voxel_size: "float | None" = None, half: bool = True, force: bool = False, quiet: bool = True,
           run_tasks=None, attributes=None) -> "ExportReport":
    """Export the water and foam caches of the shot ``shot_dir`` (into ``out``, default the shot folder).

    Parameters
    ----------
    shot_dir : simulation output folder holding ``water/`` and optionally ``foam/``
        (``OUT/water`` or ``OUT/foam`` mean ``OUT``).
    out : folder the files go to (default: the shot folder).
    usd, vdb, ply, vtu : formats to write (OUT/usd, OUT/vdb, OUT/ply, OUT/vtu).
    points : also write UsdGeomPoints prims next to the point instancers.
    frames : ``"A:B"`` (inclusive; ``"A:"``, ``":B"``, ``"A"``) or (first, last) or None for all.
    voxel_size : VDB voxel size in m (default: the simulation's dx).
    half : store VDB float grids as 16-bit floats.
    force : rewrite frames whose files already exist.
    quiet : no progress bar.
    run_tasks : ``run_tasks(stage, fn, arglists, names)`` runs the frames elsewhere and returns
        their results in order (the farm's :func:`foamfx.farm.stage.task_runner`); None: here, in order.
    attributes : cache attribute names that go to USD and VDB besides position and id (``"all"``:
        every one, the instancers' angularVelocities included); None: every one. ``foamfx export``
        and ``foamfx run`` pass the scene's ``[export] attributes`` (layout.DEFAULT_ATTRIBUTES).

    Returns an :class:`ExportReport`. Bad input raises FoamfxError.
    """
    plan = plan_export(shot_dir, out=out, usd=usd, vdb=vdb, ply=ply, vtu=vtu, points=points, frames=frames,
                       voxel_size=voxel_size, half=half, attributes=attributes)
    report = ExportReport(frames=plan.frames)
    try:
        if run_tasks is None:
            from tqdm import tqdm

            caches = plan.caches()
            for frame in tqdm(plan.frames, desc="export", unit="frame", disable=quiet, file=sys.stderr):
                for fmt, written in export_frame(plan, frame, force, caches):
                    report._add(fmt, written)
        else:
            results = run_tasks("export", export_frame, [(plan, f, force) for f in plan.frames],
                                [f"frame {f}" for f in plan.frames])
            for outcome in results:
                for fmt, written in outcome:
                    report._add(fmt, written)
    except BaseException:
        # keep the root in step with the frames that did get written
        with contextlib.suppress(Exception):  # the first error is the one to report
            finish_export(plan)
        raise
    # every task is done: a temporary still here was left by a writer that was killed (a lost worker)
    _remove_temporaries(plan.out_dir)
    report.root = finish_export(plan)
    return report


def _remove_temporaries(out_dir):
    for sub in ("usd", "usd/frames", "vdb", "ply", "vtu"):
        remove_stale_temporaries(Path(out_dir) / sub)


def _write_root(out_dir, settings):
    from exporters.usd_root import write_root

    return write_root(out_dir, settings)
