"""Reading another solver's particle sequence: USD stages and PLY/VTU file sequences.

A reader yields :class:`SourceFrame` objects in frame order, already in
foamfx's units and axes (metres, y up), positions and velocities float64
(read as the source's float32 and converted), ids int64 or None. What a
source can miss (ids, velocities) is filled in by :mod:`foamfx.importer.derive`.

``--map name=attr`` renames: ``position``, ``velocity`` and ``id`` are looked
up under the mapped source name (a USD attribute or primvar, a PLY property;
a PLY vector may be split into ``attr_x, attr_y, attr_z``).
"""

import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from foamfx.core.paths import check_readable
from foamfx.io.atomic import atomic_open
from foamfx.core.errors import FoamfxError
from foamfx.importer import vtu_points
from foamfx.io.usd_stage import (METERS_PER_UNIT, USD_SUFFIXES, Z_UP_TO_Y_UP,  # noqa: F401 - re-exported
                              mesh_points, mesh_prim, mesh_triangles, open_stage as _open_stage, stage_axes,
                              to_foamfx_axes, world_transform)
MESH_SUFFIXES = (".ply", ".vtu")
SOURCE_ATTRIBUTES = ("position", "velocity", "id")
_HASHES = re.compile(r"#+")
#: Bounds of a source (issue 25): frames a sequence may span, frames per second, the units'
#: scale, and ids (the importer gives new particles ids above the largest it has seen).
MAX_FRAMES = 100_000
MAX_FPS = 1000.0
MAX_ID = 2**62


@dataclass
class SourceFrame:
    frame: int
    position: np.ndarray            # (n, 3) float64, m, y up
    velocity: Optional[np.ndarray]  # (n, 3) float64, m/s, or None
    ids: Optional[np.ndarray]       # (n,) int64 or None
    where: str                      # file (and prim) it came from, for messages


def parse_map(items):
    """``["velocity=v", ...]`` -> {"velocity": "v"}; FoamfxError on a bad item."""
    out = {}
    for item in items or []:
        name, sep, attr = str(item).partition("=")
        if not sep or not attr or name not in SOURCE_ATTRIBUTES:
            raise FoamfxError(f"--map: {item!r}: expected NAME=ATTR with NAME one of "
                              f"{', '.join(SOURCE_ATTRIBUTES)}")
        out[name] = attr
    return out


def check_frame(sf):
    """Refuse mismatched lengths, wrong shapes, NaN/Inf and ids out of bounds, in one line naming the file."""
    n = sf.position.shape[0]
    if sf.position.ndim != 2 or sf.position.shape[1] != 3:
        raise FoamfxError(f"{sf.where}: position: shape {sf.position.shape}, expected (n, 3)")
    if sf.velocity is not None and (sf.velocity.ndim != 2 or sf.velocity.shape[1:] != (3,)):
        raise FoamfxError(f"{sf.where}: velocity: shape {sf.velocity.shape}, expected (n, 3) vectors")
    if sf.ids is not None and sf.ids.size and (int(sf.ids.min()) < 0 or int(sf.ids.max()) >= MAX_ID):
        raise FoamfxError(f"{sf.where}: ids: values {int(sf.ids.min())}..{int(sf.ids.max())} outside 0..2^62")
    for name, a in (("velocity", sf.velocity), ("id", sf.ids)):
        if a is not None and a.shape[0] != n:
            raise FoamfxError(f"{sf.where}: {name}: {a.shape[0]} values for {n} points")
    for name, a in (("position", sf.position), ("velocity", sf.velocity)):
        if a is not None and not np.isfinite(a).all():
            bad = int((~np.isfinite(a)).any(axis=1).sum())
            raise FoamfxError(f"{sf.where}: {name}: {bad} points with NaN/Inf")
    if sf.ids is not None and np.unique(sf.ids).size != n:
        raise FoamfxError(f"{sf.where}: id: {n - np.unique(sf.ids).size} repeated ids")
    return sf


def sequence_files(src):
    """``{frame: path}`` of a file pattern (``frame_####.ply``, ``*.ply``) or a folder."""
    src = str(src)
    p = Path(src)
    if p.is_dir():
        files = sorted(q for q in p.iterdir() if q.suffix.lower() in MESH_SUFFIXES + USD_SUFFIXES)
    elif _HASHES.search(p.name) or any(c in p.name for c in "*?["):
        files = [Path(q) for q in sorted(glob.glob(_HASHES.sub("*", src)))]
    else:
        return None
    frames = {}
    for q in files:
        digits = re.findall(r"(\d+)", q.stem)
        if digits:
            frames.setdefault(int(digits[-1]), q)
    if not frames:
        raise FoamfxError(f"{src}: no files of the sequence found")
    found = sorted(frames)
    check_frame_span(found, src)
    for q in frames.values():
        check_readable(q)
    missing = sorted(set(range(found[0], found[-1] + 1)) - set(found))
    if missing:
        raise FoamfxError(f"{src}: frame {missing[0]} missing from the sequence "
                          f"({found[0]}..{found[-1]}: {len(missing)} missing)")
    return dict(sorted(frames.items()))


def check_frame_span(frames, where):
    """Refuse frame numbers spanning more than :data:`MAX_FRAMES` (before a range of them is built)."""
    if frames and frames[-1] - frames[0] + 1 > MAX_FRAMES:
        raise FoamfxError(f"{where}: frames: {frames[0]}..{frames[-1]} spans {frames[-1] - frames[0] + 1:,} frames, "
                          f"more than a sequence may ({MAX_FRAMES:,})")


def check_fps(fps):
    """``--fps`` within (0, MAX_FPS]."""
    if fps is not None and not (isinstance(fps, (int, float)) and 0.0 < fps <= MAX_FPS):
        raise FoamfxError(f"--fps: {fps!r} is not a frame rate in (0, {MAX_FPS:g}]")


def open_source(src, mapping=None, prim=None, fps=None):
    """The reader for ``src``: a :class:`UsdSource` or a :class:`MeshSequence`."""
    mapping = mapping or {}
    check_fps(fps)
    files = sequence_files(src)
    if files is None:
        path = Path(src)
        if not os.path.lexists(path):
            raise FoamfxError(f"{src}: no such file or directory")
        check_readable(path)
        if path.suffix.lower() in USD_SUFFIXES:
            return UsdSource({None: path}, mapping, prim, fps)
        raise FoamfxError(f"{src}: not a USD file or a PLY/VTU sequence (give a pattern like frame_####.ply)")
    kinds = {q.suffix.lower() in USD_SUFFIXES for q in files.values()}
    if kinds == {True}:
        return UsdSource(files, mapping, prim, fps)
    if any(q.suffix.lower() not in MESH_SUFFIXES for q in files.values()):
        raise FoamfxError(f"{src}: mixes USD and PLY/VTU files")
    if prim is not None:
        raise FoamfxError(f"--prim: {prim}: {src} is a PLY/VTU sequence, which has no prims (--prim is for USD)")
    return MeshSequence(files, mapping, fps)


# -- USD ---------------------------------------------------------------------------------------------


def find_points_prim(stage, path, prim=None):
    """The UsdGeomPoints / PointInstancer to read: ``prim`` or the only one of its kind."""
    from pxr import UsdGeom

    if prim is not None:
        p = stage.GetPrimAtPath(prim)
        if not p or not (p.IsA(UsdGeom.Points) or p.IsA(UsdGeom.PointInstancer)):
            raise FoamfxError(f"{path}: --prim {prim}: no UsdGeomPoints or PointInstancer there")
        return p
    points, instancers = [], []
    for p in stage.Traverse():
        if p.IsA(UsdGeom.Points):
            points.append(p)
        elif p.IsA(UsdGeom.PointInstancer):
            instancers.append(p)
    for group in (points, instancers):
        if len(group) == 1:
            return group[0]
        if len(group) > 1:
            # foamfx's own export: its water points (customData foamfx:cache = water)
            water = [p for p in group if p.GetCustomDataByKey("foamfx:cache") == "water"]
            if len(water) == 1:
                return water[0]
            names = ", ".join(str(p.GetPath()) for p in group[:4])
            raise FoamfxError(f"{path}: {len(group)} point prims ({names}); choose one with --prim")
    raise FoamfxError(f"{path}: no UsdGeomPoints or UsdGeomPointInstancer prim")


def _usd_array(prim, name, time, dtype):
    """Attribute ``name`` (or primvar ``name``) of ``prim`` at ``time`` as numpy, None if unset."""
    from pxr import UsdGeom

    attr = prim.GetAttribute(name)
    if not attr or not attr.HasAuthoredValue():
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
        attr = pv.GetAttr() if pv else None
    if not attr:
        return None
    value = attr.Get(time)
    if value is None:
        return None
    raw = np.asarray(value)
    if raw.dtype.kind not in ("biuf" if dtype is np.float64 else "biu"):  # strings, tokens, paths
        raise FoamfxError(f"{prim.GetStage().GetRootLayer().identifier}: {prim.GetPath()}: {name}: holds "
                          f"{type(value).__name__} values, expected "
                          f"{'numbers' if dtype is np.float64 else 'integers'}")
    return raw.astype(dtype)


class UsdSource:
    """A USD layer with time samples / value clips, or one layer per frame."""

    kind = "usd"

    def __init__(self, files, mapping, prim, fps):
        from pxr import UsdGeom

        self.files = files
        self.mapping = mapping
        first_path = next(iter(files.values()))
        stage = _open_stage(first_path)
        self.prim_path = str(find_points_prim(stage, first_path, prim).GetPath())
        self.meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(stage))
        lo, hi = METERS_PER_UNIT
        if not lo <= self.meters_per_unit <= hi:
            raise FoamfxError(f"{first_path}: metersPerUnit: {self.meters_per_unit!r} is outside {lo:g}..{hi:g}")
        self.up_axis = str(UsdGeom.GetStageUpAxis(stage))
        tcps = stage.GetTimeCodesPerSecond()
        self.fps = float(fps) if fps is not None else float(tcps or stage.GetFramesPerSecond() or 24.0)
        if not 0.0 < self.fps <= MAX_FPS:
            raise FoamfxError(f"{first_path}: timeCodesPerSecond: {self.fps!r} is not a frame rate in (0, {MAX_FPS:g}]")
        self.path = first_path
        if None in files:  # one stage: the frames are the points' time samples
            p = stage.GetPrimAtPath(self.prim_path)
            attr = p.GetAttribute(self._points_name(p))
            times = attr.GetTimeSamples()
            if not times:
                self.frames = [int(round(stage.GetStartTimeCode()))]
            else:
                self.frames = [int(round(t)) for t in times]
                if any(abs(t - round(t)) > 1e-6 for t in times):
                    raise FoamfxError(f"{first_path}: {self.prim_path}: time samples are not whole frames")
                check_frame_span(self.frames, f"{first_path}: {self.prim_path}")
                missing = sorted(set(range(self.frames[0], self.frames[-1] + 1)) - set(self.frames))
                if missing:
                    raise FoamfxError(f"{first_path}: {self.prim_path}: frame {missing[0]} has no sample")
            self._stage = stage
        else:
            self.frames = list(files)
            self._stage = None

    def _points_name(self, p):
        from pxr import UsdGeom

        if "position" in self.mapping:
            return self.mapping["position"]
        return "points" if p.IsA(UsdGeom.Points) else "positions"

    def read(self, frame):
        from pxr import Usd, UsdGeom

        if self._stage is not None:
            stage, path, time = self._stage, self.path, Usd.TimeCode(frame)
        else:
            path = self.files[frame]
            stage = _open_stage(path)
            attr = None
            p = stage.GetPrimAtPath(self.prim_path)
            if not p:
                raise FoamfxError(f"{path}: {self.prim_path}: no such prim in this frame's layer")
            attr = p.GetAttribute(self._points_name(p))
            samples = attr.GetTimeSamples() if attr else []
            time = Usd.TimeCode(samples[0]) if len(samples) == 1 else Usd.TimeCode(frame)
            if len(samples) > 1 and frame not in samples:
                time = Usd.TimeCode.Default()
        p = stage.GetPrimAtPath(self.prim_path)
        where = f"{path}: {self.prim_path} at frame {frame}"
        x = _usd_array(p, self._points_name(p), time, np.float64)
        if x is None:
            raise FoamfxError(f"{where}: {self._points_name(p)}: no value")
        v = _usd_array(p, self.mapping.get("velocity", "velocities"), time, np.float64)
        ids = _usd_array(p, self.mapping.get("id", "ids"), time, np.int64)
        if x.ndim != 2 or x.shape[-1:] != (3,):
            raise FoamfxError(f"{where}: positions: not an array of 3-vectors")
        # the prim's own transform (a Houdini SOP's object transform), then units and axes
        xf = np.array(UsdGeom.Xformable(p).ComputeLocalToWorldTransform(time), dtype=np.float64)
        if not np.allclose(xf, np.eye(4)):
            x = x @ xf[:3, :3] + xf[3, :3]
            if v is not None and v.ndim == 2 and v.shape[1] == 3:
                v = v @ xf[:3, :3]
        z_up = self.up_axis.upper() == "Z"
        # an authored but empty array on a non-empty frame means "not given"
        if v is not None and v.size == 0 and x.shape[0]:
            v = None
        if ids is not None and ids.size == 0 and x.shape[0]:
            ids = None
        sf = SourceFrame(frame, to_foamfx_axes(x, self.meters_per_unit, z_up), v, ids, where)
        if sf.velocity is not None:
            if sf.velocity.ndim != 2 or sf.velocity.shape[1] != 3:
                raise FoamfxError(f"{where}: velocities: not an array of 3-vectors")
            sf.velocity = to_foamfx_axes(sf.velocity, self.meters_per_unit, z_up)
        return check_frame(sf)

    def describe(self):
        return {"format": "usd", "path": str(Path(self.path).resolve()), "prim": self.prim_path,
                "meters_per_unit": self.meters_per_unit, "up_axis": self.up_axis,
                "layers": "one per frame" if self._stage is None else "one"}


def collider_mesh_from_usd(stage_path, prim_path, out_obj):
    """Write the USD mesh ``prim_path`` of ``stage_path`` as an OBJ in foamfx units/axes (world space)."""
    from pxr import Usd

    stage = _open_stage(stage_path)
    mesh = mesh_prim(stage, prim_path, f"{stage_path}: --collider")
    t = Usd.TimeCode.EarliestTime()
    where = f"{stage_path}: --collider {prim_path}"
    local = mesh_points(mesh, t, where)
    tris = mesh_triangles(mesh, t, local.shape[0], where)
    rot, shift = world_transform(mesh.GetPrim(), t, stage_axes(stage))
    pts = local @ rot.T + shift
    lines = [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in pts]
    lines += [f"f {a} {b} {c}" for a, b, c in tris + 1]
    with atomic_open(out_obj, "w") as f:
        f.write("\n".join(lines) + "\n")
    return out_obj


# -- PLY / VTU -----------------------------------------------------------------------------------------


def _column(data, name, where, required=False):
    """A property ``name`` or its ``name_x/_y/_z`` (``name_0/1/2``) parts from meshio point data."""
    if name in data:
        return np.asarray(data[name])
    for suffixes in (("_x", "_y", "_z"), ("_0", "_1", "_2"), ("x", "y", "z")):
        parts = [f"{name}{s}" for s in suffixes]
        if all(p in data for p in parts):
            return np.stack([np.asarray(data[p]) for p in parts], axis=1)
    if required:
        raise FoamfxError(f"{where}: {name}: no such property")
    return None


def ply_vertex_count(path):
    """The vertex count a PLY header promises (``element vertex N``), or None; reads the header only."""
    with open(path, "rb") as f:
        head = f.read(65536)
    end = head.find(b"end_header")
    for line in head[:end if end >= 0 else len(head)].splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"vertex" and parts[2].isdigit():
            return int(parts[2])
    return None


class MeshSequence:
    """One PLY or VTU point file per frame, read through meshio (a VTU of points alone: vtu_points)."""

    kind = "points"

    def __init__(self, files, mapping, fps):
        self.files = files
        self.mapping = mapping
        self.frames = list(files)
        self.fps = float(fps) if fps is not None else 24.0
        check_fps(self.fps)
        self.fps_given = fps is not None
        self.meters_per_unit = 1.0
        self.up_axis = "Y"
        self.path = next(iter(files.values()))

    def read(self, frame):
        import meshio

        path = self.files[frame]
        where = str(path)
        check_readable(path)
        promised = ply_vertex_count(path) if path.suffix.lower() == ".ply" else None
        if path.suffix.lower() == ".vtu" and vtu_points.has_no_cells(path):  # meshio cannot read these
            points, data = vtu_points.read(path)
        else:
            # the format's own reader: meshio.read prints and calls sys.exit(1) on a file it cannot read
            reader = meshio.ply.read if path.suffix.lower() == ".ply" else meshio.vtu.read
            try:
                mesh = reader(str(path))
            except Exception as e:  # noqa: BLE001 - meshio raises many kinds for a bad file
                text = str(e).strip().splitlines()
                raise FoamfxError(f"{path}: unreadable point file ({text[0] if text else type(e).__name__})") from None
            points, data = mesh.points, dict(mesh.point_data)
        if "position" in self.mapping:
            x = _column(data, self.mapping["position"], where, required=True)
        else:
            x = np.asarray(points)
        if x.ndim != 2 or x.shape[1] != 3:
            raise FoamfxError(f"{where}: points: shape {x.shape}, expected (n, 3)")
        if promised is not None and x.shape[0] != promised:
            raise FoamfxError(f"{where}: element vertex: the header promises {promised} vertices, the file holds "
                              f"{x.shape[0]} (truncated?)")
        v = _column(data, self.mapping.get("velocity", "velocity"), where, "velocity" in self.mapping)
        if v is None and "velocity" not in self.mapping:
            v = _column(data, "v", where)
        ids = _column(data, self.mapping.get("id", "id"), where, "id" in self.mapping)
        if ids is not None:
            ids = np.asarray(ids).reshape(-1).astype(np.int64)
        v = None if v is None else np.asarray(v, dtype=np.float64)
        return check_frame(SourceFrame(frame, np.asarray(x, dtype=np.float64), v, ids, where))

    def describe(self):
        return {"format": self.path.suffix.lower().lstrip("."), "path": str(Path(self.path).resolve()),
                "frames": len(self.files), "meters_per_unit": 1.0, "up_axis": "Y"}
