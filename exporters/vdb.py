"""One OpenVDB file per frame holding every grid of that frame.

Grids (docs/exporting.md has the table)::

    density       FloatGrid  fog volume  water volume fraction (count * particle volume / voxel volume)
    surface       FloatGrid  level set   signed distance to the water surface, m, narrow band
    vel           Vec3SGrid  unknown     particle-weighted mean velocity, m/s (contravariant relative)
    omega         Vec3SGrid  unknown     particle-weighted mean angular velocity, rad/s
    foam_density  FloatGrid  fog volume  foam volume fraction, opacity-weighted (when a foam cache exists)

Transform: voxel ``(i, j, k)`` has its centre at ``origin + (ijk + 0.5) * voxel``
where ``origin`` is the simulation domain's origin, so with the default voxel
size (the sim's dx) voxel ijk *is* sim cell ijk. A particle at world x lies
in voxel ``floor((x - origin) / voxel)`` = ``round((x - t) / voxel)`` with
``t = origin + voxel / 2`` the transform's translation.

Only voxels near particles are active: the particles are rasterised into a
dense array over their bounding box (plus a margin for the level-set band),
and ``copyFromArray`` with a tolerance leaves every empty voxel inactive.
"""

import math

import numpy as np

from foamfx import __version__
from foamfx.io.atomic import atomic_path
from foamfx.core.errors import FoamfxError
from exporters import raster
from exporters.filecheck import require_whole
from exporters.layout import domain_origin, foam_particle_volume, particle_volume, timed

#: Level-set narrow band, voxels on each side of the surface.
BAND_VOXELS = 3
#: Refuse dense rasterisation boxes larger than this many voxels (~40 bytes each).
MAX_DENSE_VOXELS = 400_000_000
#: splat_trilinear's "no per-particle weights": every particle counts 1.
_NO_WEIGHTS = np.zeros(0, dtype=np.float32)
_INSTALL_HINT = ("pyopenvdb is not importable: install the distribution package python3-openvdb "
                 "(apt-get install python3-openvdb) and create the venv with --system-site-packages")


def require_pyopenvdb():
    """Import pyopenvdb or raise a FoamfxError that says how to install it."""
    try:
        import pyopenvdb
    except ImportError:
        raise FoamfxError(_INSTALL_HINT) from None
    return pyopenvdb


def grid_translation(origin, voxel):
    """World position (m) of voxel (0, 0, 0)'s centre: origin + voxel / 2."""
    return np.asarray(origin, dtype=np.float64) + 0.5 * voxel


def position_bounds(positions):
    """(2, 3) float64 [min, max] of the positions (m)."""
    out = np.empty((2, 3))
    raster.instancer_extent(positions, np.zeros((0, 3), dtype=np.float32), np.zeros(3), np.zeros(3), out)
    return out


def index_box(positions, translation, voxel, pad):
    """Voxel index box ``(lo, shape)`` holding every particle's voxel +- ``pad``."""
    bounds = position_bounds(positions)
    lo = np.floor((bounds[0] - translation) / voxel).astype(np.int64) - pad
    hi = np.floor((bounds[1] - translation) / voxel).astype(np.int64) + 1 + pad
    shape = tuple(int(s) for s in hi - lo + 1)
    voxels = math.prod(shape)
    if voxels > MAX_DENSE_VOXELS:
        raise FoamfxError(f"voxel size {voxel:g} m: the particles span {shape[0]}x{shape[1]}x{shape[2]} voxels, "
                          f"more than {MAX_DENSE_VOXELS:,}; use a larger --voxel-size")
    return lo, shape


def _slabs(positions, settings, lo, nx, reach):
    width = raster.slab_width(reach)
    nslabs = max(1, -(-nx // width))
    order = np.empty(positions.shape[0], dtype=np.int64)
    starts = np.empty(nslabs + 1, dtype=np.int64)
    raster.slab_sort(positions, settings.translation, 1.0 / settings.voxel, int(lo[0]), width, nslabs, order, starts)
    return order, starts


#: The finest VDB voxel: the cache's dx split this many times along each axis.
MIN_VOXELS_PER_CELL = 16


class GridSettings:
    """Voxel size (m), world origin (m), band and precision shared by a frame's grids."""

    def __init__(self, manifest, voxel_size=None, half=True, surface_radius=None, band_voxels=BAND_VOXELS):
        self.voxel = float(voxel_size if voxel_size is not None else manifest["dx"])
        dx = float(manifest["dx"])
        extent = max((manifest.get("domain") or {}).get("size") or [dx])
        lo, hi = dx / MIN_VOXELS_PER_CELL, max(dx, float(extent))
        if not lo <= self.voxel <= hi:  # NaN too; a far finer voxel is a narrow band of 4096x the voxels
            raise FoamfxError(f"--voxel-size (export.voxel_size): {voxel_size!r} m is outside {lo:.4g}..{hi:.4g} m "
                              f"(the cache's dx / {MIN_VOXELS_PER_CELL} to its domain's size)")
        self.origin = domain_origin(manifest)
        self.translation = grid_translation(self.origin, self.voxel)
        self.half = bool(half)
        self.surface_radius = surface_radius
        self.band_voxels = int(band_voxels)

    def transform(self):
        vdb = require_pyopenvdb()
        v, t = self.voxel, self.translation
        return vdb.createLinearTransform([[v, 0, 0, 0], [0, v, 0, 0], [0, 0, v, 0], [t[0], t[1], t[2], 1]])


def _grid(vdb, cls, name, background, settings, frame, units, grid_class=None):
    g = cls(background)
    g.name = name
    g.transform = settings.transform()
    g.saveFloatAsHalf = settings.half
    if grid_class is not None:
        g.gridClass = grid_class
    g["foamfx_frame"] = int(frame)
    g["foamfx_units"] = units
    return g


def water_grids(pset, settings, frame, timings=None):
    """density, surface, vel and omega grids of one water frame.

    ``timings``, if a dict, receives the seconds spent per stage.
    """
    vdb = require_pyopenvdb()
    voxel = settings.voxel
    radius = float(settings.surface_radius or pset.radius)
    half_width = settings.band_voxels * voxel
    density = _grid(vdb, vdb.FloatGrid, "density", 0.0, settings, frame, "", vdb.GridClass.FOG_VOLUME)
    surface = _grid(vdb, vdb.FloatGrid, "surface", half_width, settings, frame, "m", vdb.GridClass.LEVEL_SET)
    vel = _grid(vdb, vdb.Vec3SGrid, "vel", (0.0, 0.0, 0.0), settings, frame, "m/s", vdb.GridClass.UNKNOWN)
    omega = _grid(vdb, vdb.Vec3SGrid, "omega", (0.0, 0.0, 0.0), settings, frame, "rad/s", vdb.GridClass.UNKNOWN)
    for g in (vel, omega):
        g.vectorType = vdb.VectorType.CONTRAVARIANT_RELATIVE
    grids = [density, surface] + ([vel] if "velocity" in pset.arrays else []) + (
        [omega] if "omega" in pset.arrays else [])
    n = pset.count
    if n == 0:
        return grids

    with timed(timings, "sort"):
        positions = np.ascontiguousarray(pset.arrays["position"], dtype=np.float32)
        reach = int(math.ceil(radius / voxel + 0.5))
        lo, shape = index_box(positions, settings.translation, voxel, reach + settings.band_voxels + 1)
        order, starts = _slabs(positions, settings, lo, shape[0], reach)
    ijk = tuple(int(x) for x in lo)
    with timed(timings, "splat"):
        vectors = [pset.arrays.get(name) for name in ("velocity", "omega")]
        velocity, omega_p = (np.zeros((n, 3), dtype=np.float32) if a is None
                             else np.ascontiguousarray(a, dtype=np.float32) for a in vectors)
        weight = np.zeros(shape, dtype=np.float32)
        vel_a = np.zeros(shape + (3,), dtype=np.float32)
        omega_a = np.zeros(shape + (3,), dtype=np.float32)
        raster.splat_trilinear(positions, _NO_WEIGHTS, velocity, omega_p, settings.translation, 1.0 / voxel, lo,
                               order, starts, weight, vel_a, omega_a)
        density_a = np.empty(shape, dtype=np.float32)
        raster.finish_fields(weight, particle_volume(pset.manifest) / voxel ** 3, vel_a, omega_a, density_a)
    with timed(timings, "copy"):
        density.copyFromArray(density_a, ijk=ijk, tolerance=1e-7)
        if "velocity" in pset.arrays:
            vel.copyFromArray(vel_a, ijk=ijk, tolerance=(1e-7,) * 3)
        if "omega" in pset.arrays:
            omega.copyFromArray(omega_a, ijk=ijk, tolerance=(1e-7,) * 3)
        del vel_a, omega_a
    with timed(timings, "level set"):
        d2 = weight  # reuse the float32 buffers
        d2.fill(np.inf)
        nearest = np.full(shape, -1, dtype=np.int32)
        raster.stamp_nearest(positions, settings.translation, voxel, lo, reach, order, starts, d2, nearest)
        phi = density_a
        raster.sphere_union_seeds(d2, radius, phi)
        raster.sweep_distance(phi, nearest, positions, settings.translation, voxel, lo, radius, half_width)
        del nearest
        raster.clamp_to_band(phi, half_width, phi)
    with timed(timings, "copy"):
        surface.copyFromArray(phi, ijk=ijk, tolerance=1e-6 * voxel)
        surface.signedFloodFill()
    return grids


def foam_grids(pset, settings, frame):
    """foam_density: trilinear splat of the foam particles, each weighted by its opacity (fog volume).

    The value is a volume fraction, ``sum(opacity * w) * V_f / voxel^3`` with
    ``w`` the trilinear weights and ``V_f`` :func:`layout.foam_particle_volume`,
    so its integral is ``sum(opacity) * V_f``. Weighting by opacity makes foam
    fade in and out of the volume as it does on the points (no popping at
    birth and death); a cache without ``opacity`` counts every particle fully.
    """
    vdb = require_pyopenvdb()
    g = _grid(vdb, vdb.FloatGrid, "foam_density", 0.0, settings, frame, "", vdb.GridClass.FOG_VOLUME)
    if pset.count == 0:
        return [g]
    positions = np.ascontiguousarray(pset.arrays["position"], dtype=np.float32)
    opacity = _NO_WEIGHTS
    if "opacity" in pset.arrays and pset.attributes["opacity"].components == 1:
        opacity = np.ascontiguousarray(pset.arrays["opacity"], dtype=np.float32)
    lo, shape = index_box(positions, settings.translation, settings.voxel, 1)
    order, starts = _slabs(positions, settings, lo, shape[0], 0)
    weight = np.zeros(shape, dtype=np.float32)
    none = np.zeros((0, 3), dtype=np.float32)
    unused = np.zeros((1, 1, 1, 3), dtype=np.float32)
    raster.splat_trilinear(positions, opacity, none, none, settings.translation, 1.0 / settings.voxel, lo, order,
                           starts, weight, unused, unused)
    weight *= np.float32(foam_particle_volume(pset.manifest) / settings.voxel ** 3)
    g.copyFromArray(weight, ijk=tuple(int(x) for x in lo), tolerance=1e-7)
    return [g]


def write_vdb_frame(path, frame, sets, settings, timings=None):
    """Rasterise the particle sets of one frame and write all grids to ``path``, atomically.

    Parameters
    ----------
    path : output ``.vdb`` path (its name carries the frame number).
    frame : int.
    sets : list of layout.ParticleSet; kind "water" gives density/surface/vel/omega,
        kind "foam" gives foam_density.
    settings : GridSettings.
    timings : optional dict, receives seconds per stage (sort, splat, level set, copy, write).
    """
    vdb = require_pyopenvdb()
    grids = []
    for pset in sets:
        if pset.kind == "water":
            grids += water_grids(pset, settings, frame, timings)
        elif pset.kind == "foam":
            with timed(timings, "splat"):
                grids += foam_grids(pset, settings, frame)
    with timed(timings, "write"), atomic_path(path, check=require_whole) as tmp:
        vdb.write(str(tmp), grids=grids, metadata={"foamfx_version": __version__, "frame": int(frame)})
    return path
