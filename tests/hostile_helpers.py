"""Hostile-input helpers shared by tests/test_hostile_inputs.py and tests/test_fuzz.py.

``bounded_main`` runs ``foamfx.cli.main.main`` in this process (numba's compiled
kernels stay loaded, so an example costs milliseconds, not a process start)
with a time limit: a SIGALRM timer raises :class:`Hang` in the Python code
(a blocking ``open`` of a FIFO included), and a faulthandler watchdog kills
the whole test process a little later if the run sits in a compiled kernel
that never returns to Python. Either way a hang is a failure, never a wait.
"""

import faulthandler
import json
import signal
import struct
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from foamfx.io import cache
from foamfx.cli.main import main

#: Seconds one command may take in the hostile tests (a tiny shot runs any command in well under 10 s).
RUN_LIMIT = 120.0


class Hang(Exception):
    """A command ran past RUN_LIMIT."""


@contextmanager
def time_limit(seconds=RUN_LIMIT):
    def _alarm(signum, frame):
        raise Hang(f"still running after {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(3 * seconds, exit=True, file=sys.__stderr__)  # a kernel that never returns: the process dies
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGALRM, previous)


def bounded_main(capsys, args, seconds=RUN_LIMIT):
    """(status, stderr lines) of ``foamfx.cli.main.main(args)`` run under :func:`time_limit`.

    argparse's usage errors (SystemExit) give their status; any other exception propagates.
    """
    with time_limit(seconds):
        try:
            status = main([str(a) for a in args])
        except SystemExit as e:
            status = e.code
    err = capsys.readouterr().err
    return status, err.strip().splitlines()


def leftovers(folder):
    """Temporary files (foamfx.io.atomic's ``.NAME.PID.tmp.EXT``) under ``folder``."""
    return [p for p in Path(folder).rglob("*") if p.name.startswith(".") and ".tmp" in p.name]


def half_written(folder):
    """Cache folders under ``folder`` whose manifest exists with no frame file beside it."""
    return [p.parent for p in Path(folder).rglob(cache.MANIFEST)
            if p.is_file() and not any(cache.FRAME_PATTERN.match(q.name) for q in p.parent.iterdir())]


def assert_clean(status, lines, folder, manifests_alone=False):
    """Exit 0, 2 or 3; a failure is exactly one ``foamfx: error:`` line; no temporaries; and no
    manifest without a frame beside it (unless ``manifests_alone``: the scene and water-cache
    groups, where ``sim`` writes its manifest with the seeded frame)."""
    assert status in (0, 2, 3), (status, lines)
    assert not any("Traceback" in line for line in lines), lines
    if status != 0:
        errors = [line for line in lines if "warning:" not in line]
        assert len(errors) == 1 and errors[0].startswith("foamfx: error: "), lines
    assert leftovers(folder) == []
    if not manifests_alone:
        assert half_written(folder) == []


def assert_refused(status, lines, *needles):
    """Exit status 2 with one error line containing every needle (the file and the key)."""
    errors = [line for line in lines if "warning:" not in line]
    assert status == 2, (status, lines)
    assert len(errors) == 1 and errors[0].startswith("foamfx: error: "), lines
    for needle in needles:
        assert str(needle) in errors[0], (needle, errors[0])


# -- sources for foamfx import ------------------------------------------------------------------

def lattice(n=6, spacing=0.05, offset=(0.0, 0.0, 0.0)):
    """(n^3, 3) float64 points of a cubic lattice (a block of water seeded one per cell)."""
    g = np.arange(n) * spacing
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    return x + np.asarray(offset)


def write_ascii_ply(path, points, velocity=None, ids=None, dtype="float"):
    """An ASCII PLY of points (and velocity_x/y/z, id) as another solver writes them."""
    points = np.asarray(points)
    names = ["x", "y", "z"] + (["velocity_x", "velocity_y", "velocity_z"] if velocity is not None else [])
    cols = [points] + ([np.asarray(velocity)] if velocity is not None else [])
    lines = ["ply", "format ascii 1.0", f"element vertex {len(points)}"]
    lines += [f"property {dtype} {n}" for n in names]
    if ids is not None:
        lines.append("property int id")
    lines.append("end_header")
    table = np.hstack(cols) if cols else points
    for i, row in enumerate(table):
        extra = f" {int(ids[i])}" if ids is not None else ""
        lines.append(" ".join(repr(float(v)) for v in row) + extra)
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def write_binary_ply(path, points, claimed=None):
    """A binary little-endian PLY of float32 points whose header claims ``claimed`` vertices."""
    points = np.asarray(points, dtype="<f4")
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {claimed or len(points)}\n"
              "property float x\nproperty float y\nproperty float z\nend_header\n").encode()
    Path(path).write_bytes(header + points.tobytes())
    return path


def write_usda_strings(path, attr, n=216):
    """A USD text layer whose points prim authors ``attr`` (points, velocities or ids) as strings at frames 1, 2."""
    x = lattice()[:n]
    pts = "[" + ", ".join(f"({a!r}, {b!r}, {c!r})" for a, b, c in x) + "]"
    strings = "[" + ", ".join('"s"' for _ in range(len(x))) + "]"
    typed = {"points": "point3f[]", "velocities": "vector3f[]", "ids": "int64[]"}
    lines = ["#usda 1.0", "(", "    startTimeCode = 1", "    endTimeCode = 2", ")", 'def Points "water"', "{"]
    for name in ("points", "velocities", "ids"):
        kind, value = ("string[]", strings) if name == attr else (typed[name], pts if name != "ids" else None)
        if value is None:
            continue
        lines.append(f"    {kind} {name}.timeSamples = {{ 1: {value}, 2: {value} }}")
    lines.append("}")
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def write_usd_points(path, frames, meters_per_unit=None, scale=None, as_string=None, ids=None):
    """A USD stage with one UsdGeomPoints whose points are time-sampled at ``frames`` {frame: (n, 3)}.

    ``as_string``: author this attribute ("points", "velocities" or "ids") as a string array instead;
    ``scale``: an Xform scale on the points prim; ``ids``: {frame: ids}.
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    if meters_per_unit is not None:
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    pts = UsdGeom.Points.Define(stage, "/water")
    if scale is not None:
        UsdGeom.Xformable(pts).AddScaleOp().Set(Gf.Vec3f(*scale))
    for f, x in frames.items():
        x = np.asarray(x, dtype=np.float32)
        if as_string == "points":
            pts.GetPrim().RemoveProperty("points")
            attr = pts.GetPrim().CreateAttribute("points", Sdf.ValueTypeNames.StringArray)
            attr.Set(Vt.StringArray([str(v) for v in x[:, 0]]), f)
        else:
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(x), f)
        if as_string == "velocities":
            pts.GetPrim().CreateAttribute("velocities", Sdf.ValueTypeNames.StringArray).Set(
                Vt.StringArray(["v"] * len(x)), f)
        if as_string == "ids":
            pts.GetPrim().CreateAttribute("ids", Sdf.ValueTypeNames.StringArray).Set(
                Vt.StringArray(["i"] * len(x)), f)
        if ids is not None and f in ids:
            pts.GetIdsAttr().Set(Vt.Int64Array([int(i) for i in ids[f]]), f)
    stage.SetStartTimeCode(min(frames))
    stage.SetEndTimeCode(max(frames))
    stage.GetRootLayer().Save()
    return path


def write_usd_mesh(path, points, faces, counts):
    """A USD stage with a points prim (a valid 2-frame source) and a mesh ``/collider``."""
    from pxr import Usd, UsdGeom, Vt

    write_usd_points(path, {1: lattice(), 2: lattice(offset=(0.001, 0, 0))})
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh.Define(stage, "/collider")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray([int(i) for i in faces]))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([int(c) for c in counts]))
    stage.GetRootLayer().Save()
    return path


def png_header_claiming(path, width, height):
    """A PNG file whose IHDR claims ``width`` x ``height`` (the data is one tiny IDAT: a decompression bomb)."""
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                           + chunk(b"IEND", b""))
    return path


def edit_json(path, edit):
    """Apply ``edit(data)`` to a JSON file in place (the edit may return a replacement)."""
    path = Path(path)
    data = json.loads(path.read_text())
    new = edit(data)
    path.write_text(json.dumps(data if new is None else new))
