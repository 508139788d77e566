"""``export``: caches in, USD / OpenVDB / point-cloud files out, frame by frame.

Each output file is written atomically, so a file that exists is complete:
re-running skips every frame whose file exists (``force=True`` rewrites).
The USD root stage is rebuilt at the end of every run from the files on
disk, also when a bad frame stops the run part-way.
"""

import sys
from dataclasses import dataclass, field
from pathlib import Path

from foamfx.atomic import remove_stale_temporaries
from foamfx.cli_common import shot_root
from foamfx.errors import FoamfxError
from foamfx.exporters import layout
from foamfx.exporters.filecheck import is_whole
from foamfx.frames import parse_frames, select_frames
from foamfx.lock import locks_output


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


@locks_output(lambda a: shot_root(a["out_dir"]), "export", create=False)
def export(out_dir, *, usd=True, vdb=True, ply=False, vtu=False, points=False, frames=None,
           voxel_size=None, half=True, force=False, quiet=True):
    """Export the water and foam caches in ``out_dir``.

    Parameters
    ----------
    out_dir : simulation output folder holding ``water/`` and optionally ``foam/``.
    usd, vdb, ply, vtu : formats to write (DIR/usd, DIR/vdb, DIR/ply, DIR/vtu).
    points : also write UsdGeomPoints prims next to the point instancers.
    frames : ``"A:B"`` (inclusive; ``"A:"``, ``":B"``, ``"A"``) or (first, last) or None for all.
    voxel_size : VDB voxel size in m (default: the simulation's dx).
    half : store VDB float grids as 16-bit floats.
    force : rewrite frames whose files already exist.
    quiet : no progress bar.

    Returns an :class:`ExportReport`. Bad input raises FoamfxError.
    """
    out_dir = Path(out_dir)
    caches = layout.open_caches(out_dir)
    span = frames if isinstance(frames, tuple) else parse_frames(frames)
    if vdb:
        from foamfx.exporters.vdb import GridSettings, require_pyopenvdb, write_vdb_frame

        require_pyopenvdb()
        first = next(iter(caches.values())).manifest
        grid_settings = GridSettings(caches["water"].manifest if "water" in caches else first,
                                     voxel_size=voxel_size, half=half)
    if usd:
        from foamfx.exporters.usd import write_frame_layer
    point_formats = [fmt for fmt, on in (("ply", ply), ("vtu", vtu)) if on]
    if point_formats:
        from foamfx.exporters.ply import write_point_cloud
    settings = layout.stage_settings(caches)

    available = sorted(set().union(*(c.frames for c in caches.values())))
    selected = select_frames(available, span)
    if not selected:
        have = f"{available[0]}..{available[-1]}" if available else "none"
        raise FoamfxError(f"{out_dir}: no cache frames in --frames {frames} (frames: {have})")
    for sub in ("usd", "usd/frames", "vdb", "ply", "vtu"):
        remove_stale_temporaries(out_dir / sub)

    report = ExportReport(frames=selected)
    kinds = list(caches)
    from tqdm import tqdm

    try:
        for frame in tqdm(selected, desc="export", unit="frame", disable=quiet, file=sys.stderr):
            targets = _targets(out_dir, frame, kinds, usd, vdb, point_formats)
            todo = []
            for target in targets:
                if force or not is_whole(target[1]):  # a short file left by a full disk is redone
                    todo.append(target)
                else:
                    report._add(target[0], False)
            if not todo:
                continue
            sets = {kind: layout.load_set(caches[kind], frame) for kind in kinds}
            for fmt, path, which in todo:
                if fmt == "usd":
                    write_frame_layer(path, frame, [sets[k] for k in which], settings, points=points)
                elif fmt == "vdb":
                    write_vdb_frame(path, frame, [sets[k] for k in which], grid_settings)
                else:
                    write_point_cloud(path, sets[which[0]], fmt)
                report._add(fmt, True)
    except BaseException:
        if usd or vdb:  # keep the root in step with the frames that did get written
            try:
                _write_root(out_dir, settings)
            except Exception:  # noqa: BLE001 - the first error is the one to report
                pass
        raise
    if usd or vdb:
        report.root = _write_root(out_dir, settings)
    return report


def _write_root(out_dir, settings):
    from foamfx.exporters.usd_root import write_root

    return write_root(out_dir, settings)
