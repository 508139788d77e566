"""Reading USD stages in foamfx's units and axes: one place for every USD reader.

foamfx works in metres with y up. A stage says its unit (``metersPerUnit``)
and its up axis (``upAxis``, Y or Z); :func:`stage_axes` turns both into one
3 x 3 matrix ``C`` that takes a vector of the stage's world space to foamfx
(``C = metersPerUnit * I`` for a y-up stage, ``metersPerUnit * Rx(-90 deg)``,
``(x, y, z) -> (x, z, -y)``, for a z-up one). :func:`world_transform` gives a
prim's local-to-world transform at a time code already converted, as a column
matrix and a translation: ``x_foamfx = L @ p_local + T``.

Time codes: scene frame ``f`` is at ``f / fps`` seconds and reads the stage at
time code ``f / fps * timeCodesPerSecond`` (the frame number itself when the
stage's rate is the scene's fps; :func:`time_code`).

Used by the particle importer (foamfx/importer/readers.py), ``foamfx inspect``
and USD solids (foamfx/world/usd_solids.py). pxr is imported on first use.
"""

import hashlib
from pathlib import Path

import numpy as np

from foamfx.core.errors import FoamfxError

#: z-up -> y-up: the rotation by -90 degrees about x, (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
#: The stage units foamfx reads: metres per unit and time codes per second.
METERS_PER_UNIT = (1e-6, 1e6)
TIME_CODES_PER_SECOND = (1e-3, 1e3)


def _message(e):
    """USD's exception text, or its class when even ``str`` fails (a damaged binary layer's message
    can hold bytes that are not UTF-8)."""
    try:
        return str(e)
    except Exception:  # noqa: BLE001 - whatever str() raises, there is still a file to name
        return type(e).__name__


def open_stage(path):
    """The stage of the USD file ``path``; FoamfxError (one line naming the file) if it cannot be opened."""
    from pxr import Tf, Usd

    path = Path(path)
    if not path.is_file():
        raise FoamfxError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as e:
        # the last quoted part of USD's message says what failed ('Failed to open layer @x@')
        parts = _message(e).strip().split("'")
        reason = parts[-2].strip() if len(parts) >= 3 else "error"
        raise FoamfxError(f"{path}: not a readable USD file ({reason})") from None
    if stage is None:
        raise FoamfxError(f"{path}: not a readable USD file")
    return stage


def check_units(stage, path):
    """The stage's (metersPerUnit, timeCodesPerSecond), each finite and in foamfx's range, or
    FoamfxError naming the file and the field."""
    from pxr import UsdGeom

    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    lo, hi = METERS_PER_UNIT
    if not lo <= mpu <= hi:
        raise FoamfxError(f"{path}: metersPerUnit: {mpu!r} is outside {lo:g}..{hi:g}")
    tcps = float(stage.GetTimeCodesPerSecond())
    lo, hi = TIME_CODES_PER_SECOND
    if not lo <= tcps <= hi:
        raise FoamfxError(f"{path}: timeCodesPerSecond: {tcps!r} is outside {lo:g}..{hi:g}")
    return mpu, tcps


def to_foamfx_axes(a, meters_per_unit, z_up):
    """(n, 3) source vectors -> metres (scaled by meters_per_unit) and y up, float64."""
    a = np.asarray(a, dtype=np.float64) * float(meters_per_unit)
    return a @ Z_UP_TO_Y_UP.T if z_up else a


def stage_axes(stage):
    """(3, 3) float64 C: stage world vector -> foamfx vector (metres, y up)."""
    from pxr import UsdGeom

    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    z_up = str(UsdGeom.GetStageUpAxis(stage)).upper() == "Z"
    return mpu * (Z_UP_TO_Y_UP if z_up else np.eye(3))


def time_code(stage, seconds):
    """The stage time code (float) of ``seconds`` on the scene's clock (frame f at f / fps s)."""
    tcps = float(stage.GetTimeCodesPerSecond() or 24.0)
    return float(seconds) * tcps


def world_transform(prim, time, axes):
    """Local-to-world of ``prim`` at ``time`` in foamfx: (L (3, 3), T (3,)), x = L @ p + T.

    ``axes`` is :func:`stage_axes` of the prim's stage. USD matrices act on
    row vectors (p_world = p M, translation in the last row).
    """
    from pxr import UsdGeom

    m = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time), dtype=np.float64)
    return axes @ m[:3, :3].T, axes @ m[3, :3]


def xform_time_samples(prim):
    """Sorted time codes at which the prim's or any ancestor's transform is sampled."""
    from pxr import UsdGeom

    times = set()
    p = prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdGeom.Xformable):
            times.update(UsdGeom.Xformable(p).GetTimeSamples())
        p = p.GetParent()
    return sorted(times)


def mesh_prim(stage, prim_path, where):
    """The UsdGeom.Mesh at ``prim_path``; FoamfxError ``{where}: ...`` when absent or not a mesh."""
    from pxr import Sdf, UsdGeom

    if not Sdf.Path.IsValidPathString(str(prim_path)) or not str(prim_path).startswith("/"):
        raise FoamfxError(f"{where}: {prim_path!r} is not an absolute prim path")
    prim = stage.GetPrimAtPath(str(prim_path))
    if not prim:
        raise FoamfxError(f"{where}: {prim_path}: no such prim")
    if not prim.IsA(UsdGeom.Mesh):
        kind = str(prim.GetTypeName()) or "typeless prim"
        raise FoamfxError(f"{where}: {prim_path}: is a {kind}, not a Mesh")
    return UsdGeom.Mesh(prim)


def mesh_points(mesh, time, where):
    """(n, 3) float64 points of ``mesh`` at ``time`` in its local space; FoamfxError if unset or not finite."""
    value = mesh.GetPointsAttr().Get(time)
    pts = np.asarray(value if value is not None else [], dtype=np.float64).reshape(-1, 3)
    if pts.shape[0] == 0:
        raise FoamfxError(f"{where}: points: no points")
    if not np.isfinite(pts).all():
        raise FoamfxError(f"{where}: points: NaN or Inf coordinates")
    return pts


def mesh_triangles(mesh, time, n_points, where):
    """Fan-triangulated faces of ``mesh``: (t, 3) int64 indices into its ``n_points`` points.

    Refuses, naming the attribute: a face with fewer than 3 vertices, counts
    that do not add up to the number of indices, an index outside
    0..n_points-1. A ``leftHanded`` mesh is returned with its winding flipped
    (right-handed, as foamfx's meshes are).
    """
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
    index = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
    if counts.size == 0:
        raise FoamfxError(f"{where}: faceVertexCounts: no faces")
    if counts.min() < 3:
        bad = int(np.argmax(counts < 3))
        raise FoamfxError(f"{where}: faceVertexCounts: face {bad} has {counts[bad]} vertices (at least 3)")
    if int(counts.sum()) != index.size:
        raise FoamfxError(f"{where}: faceVertexIndices: {index.size} indices, faceVertexCounts add up to "
                          f"{int(counts.sum())}")
    if index.min() < 0 or index.max() >= n_points:
        bad = int(index[(index < 0) | (index >= n_points)][0])
        raise FoamfxError(f"{where}: faceVertexIndices: index {bad} out of range (the mesh has "
                          f"{n_points} points)")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fans = counts - 2  # triangles per face
    face = np.repeat(np.arange(counts.size), fans)
    corner = np.arange(int(fans.sum())) - np.repeat(np.cumsum(fans) - fans, fans) + 1
    first = starts[face]
    tris = np.stack([index[first], index[first + corner], index[first + corner + 1]], axis=1)
    if str(mesh.GetOrientationAttr().Get()) == "leftHanded":
        tris = tris[:, [0, 2, 1]]
    return tris


def file_digest(path):
    """sha256 (hex, 16 digits) of a USD file and every layer its stage uses (sublayers, references).

    Any change to the file or to a layer it pulls in changes the digest.
    """
    stage = open_stage(path)
    files = sorted({str(Path(layer.realPath).resolve()) for layer in stage.GetUsedLayers() if layer.realPath})
    h = hashlib.sha256()
    for f in files or [str(Path(path).resolve())]:
        h.update(hashlib.sha256(Path(f).read_bytes()).digest())
    return h.hexdigest()[:16]
