"""File layout, frame ranges and the particle data every exporter reads.

::

    DIR/usd/foamfx.usda               root stage (value clips + volume), small
    DIR/usd/foamfx.topology.usda      prim/attribute structure shared by all frames
    DIR/usd/foamfx.manifest.usda      which attributes the clips animate
    DIR/usd/frames/foamfx.0001.usdc   one layer per frame, samples at t = frame
    DIR/vdb/foamfx.0001.vdb           every grid of frame 1
    DIR/ply/water.0001.ply            point clouds (--ply), DIR/vtu/... (--vtu)

Frame numbers in file names are the cache's frame numbers and the USD time
codes (at least four digits: ``foamfx.0001``, ``foamfx.12345``).
"""

import contextlib
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foamfx.io import cache as fcache
from foamfx.core.errors import CacheError, FoamfxError
from foamfx.scene.outputs import DEFAULT_EXPORT_ATTRIBUTES

STEM = "foamfx"
ROOT_NAME = f"{STEM}.usda"
TOPOLOGY_NAME = f"{STEM}.topology.usda"
MANIFEST_NAME = f"{STEM}.manifest.usda"
USD_FRAME_PATTERN = re.compile(rf"^{STEM}\.(\d{{4,}})\.usdc$")
VDB_FRAME_PATTERN = re.compile(rf"^{STEM}\.(\d{{4,}})\.vdb$")
WATER_DENSITY = 1000.0  # kg/m^3, used when a manifest gives mass but no volume


def frame_token(frame):
    return f"{int(frame):04d}"


def usd_frame_path(out_dir, frame):
    return Path(out_dir) / "usd" / "frames" / f"{STEM}.{frame_token(frame)}.usdc"


def vdb_frame_path(out_dir, frame):
    return Path(out_dir) / "vdb" / f"{STEM}.{frame_token(frame)}.vdb"


def points_frame_path(out_dir, kind, frame, fmt):
    """``DIR/ply/water.0001.ply`` or ``DIR/vtu/water.0001.vtu``."""
    return Path(out_dir) / fmt / f"{kind}.{frame_token(frame)}.{fmt}"


def list_frames(folder, pattern):
    """``{frame: path}`` of the files in ``folder`` whose names match ``pattern``."""
    folder = Path(folder)
    found = {}
    if folder.is_dir():
        for p in folder.iterdir():
            m = pattern.match(p.name)
            if m:
                found[int(m.group(1))] = p
    return dict(sorted(found.items()))


def open_caches(out_dir):
    """``{kind: Cache}`` for the water and foam caches of the shot ``out_dir`` (OUT, OUT/water or OUT/foam)."""
    out_dir = fcache.shot_root(out_dir)
    if (out_dir / fcache.MANIFEST).exists():
        raise FoamfxError(f"{out_dir}: a cache folder outside a shot (not named water/ or foam/); pass the "
                          f"folder that holds water/ and foam/")
    caches = fcache.shot_caches(out_dir)  # a foam pass of its own folder brings its water
    if not caches:
        raise fcache.no_cache_error(out_dir)
    return caches


def particle_radius(manifest):
    """Particle radius in m (manifest ``particle_radius``, else half of dx)."""
    if "particle_radius" in manifest:
        return float(manifest["particle_radius"])
    return 0.5 * float(manifest["dx"])


def particle_volume(manifest):
    """Volume one particle stands for, m^3.

    ``particle_volume`` if the manifest has it, else ``particle_mass`` /
    ``rest_density`` (1000 kg/m^3 when absent), else (dx/2)^3 (eight
    particles per cell, the seeding the solver uses).
    """
    if "particle_volume" in manifest:
        return float(manifest["particle_volume"])
    if "particle_mass" in manifest:
        return float(manifest["particle_mass"]) / float(manifest.get("rest_density", WATER_DENSITY))
    return (0.5 * float(manifest["dx"])) ** 3


def foam_particle_volume(manifest):
    """Volume one foam particle stands for in ``foam_density``, m^3.

    ``particle_volume`` if the foam manifest has it, else the sphere of the
    foam splat radius, 4/3 pi r^3 (a foam manifest has no particle mass).
    """
    if "particle_volume" in manifest:
        return float(manifest["particle_volume"])
    return 4.0 / 3.0 * np.pi * particle_radius(manifest) ** 3


def domain_origin(manifest):
    origin = (manifest.get("domain") or {}).get("origin", (0.0, 0.0, 0.0))
    return np.asarray(origin, dtype=np.float64)


#: What ``foamfx export`` writes by default (``[export] attributes``, docs/attributes.md): what
#: renderers shade, fade and blur with. ``position`` and ``id`` always go.
DEFAULT_ATTRIBUTES = DEFAULT_EXPORT_ATTRIBUTES
ALWAYS_EXPORTED = ("position", "id")
#: Export-only data named like attributes: the instancer's angularVelocities (degrees/s, from omega).
EXTRAS = ("angular_velocities",)


def check_attribute_names(names, caches, where="export.attributes"):
    """FoamfxError naming ``where`` for a name that is no water or foam attribute (nor "all")."""
    if names is None:
        return
    known = set(EXTRAS).union(fcache.WATER_ATTRIBUTES, fcache.FOAM_ATTRIBUTES,
                              *(c.attributes for c in caches.values()))
    for name in names:
        if name != "all" and name not in known:
            raise FoamfxError(f"{where}: {name!r}: no such attribute in the shot's caches "
                              f"(has: {', '.join(sorted(known))}; or \"all\")")


def select_attributes(pset, names):
    """``pset`` with only ``position``, ``id`` and the attributes in ``names`` (None or "all": every one).

    Names a cache lacks are skipped (a foam-only name on the water).
    """
    if names is None or "all" in names:
        return pset
    keep = set(names) | set(ALWAYS_EXPORTED)
    return ParticleSet(pset.kind, pset.frame, {k: v for k, v in pset.attributes.items() if k in keep},
                       {k: v for k, v in pset.arrays.items() if k in keep}, pset.manifest, pset.path,
                       extras=tuple(x for x in EXTRAS if x in keep))


@dataclass
class ParticleSet:
    """One cache's particles at one frame: what every exporter writes.

    ``arrays`` maps each attribute the manifest declares to its array, checked
    against the declared dtype and shape; ``attributes`` are the declarations.
    """

    kind: str
    frame: int
    attributes: dict
    arrays: dict
    manifest: dict
    path: Path
    extras: tuple = EXTRAS  # the EXTRAS to write

    @property
    def count(self):
        return int(self.arrays["position"].shape[0])

    @property
    def radius(self):
        return particle_radius(self.manifest)


def empty_set(cache, frame):
    """A zero-particle set for a frame this cache lacks (prims stay consistent)."""
    arrays = {name: np.zeros(spec.shape(0), dtype=spec.dtype) for name, spec in cache.attributes.items()}
    return ParticleSet(cache.kind, frame, dict(cache.attributes), arrays, cache.manifest, cache.path(frame))


def load_set(cache, frame):
    """Read one frame of ``cache`` as a :class:`ParticleSet` (CacheError on bad data)."""
    if not cache.has_frame(frame):
        return empty_set(cache, frame)
    fr = cache[frame]
    arrays = {}
    n = None
    for name, spec in cache.attributes.items():
        a = np.asarray(fr[name])
        if n is None:
            n = a.shape[0] if a.ndim else -1
        if a.shape != spec.shape(max(n, 0)) or a.dtype != np.dtype(spec.dtype):
            raise CacheError(f"{fr.path}: {name}: {a.dtype}{list(a.shape)} but the manifest declares "
                             f"{spec.dtype}{list(spec.shape(max(n, 0)))}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise CacheError(f"{fr.path}: {name}: NaN/Inf values")
        arrays[name] = a
    if "position" not in arrays or "id" not in arrays:
        raise CacheError(f"{cache.folder / fcache.MANIFEST}: attributes: a cache needs 'position' and 'id'")
    return ParticleSet(cache.kind, frame, dict(cache.attributes), arrays, cache.manifest, fr.path)


def stage_settings(caches):
    """fps, metres per unit and up axis shared by every root and frame layer; the shot's cameras."""
    first = next(iter(caches.values())).manifest
    try:
        fps = float(first["fps"])
    except (KeyError, TypeError, ValueError):
        raise CacheError(f"{next(iter(caches.values())).folder / fcache.MANIFEST}: fps: missing or not a number") from None
    from exporters.usd_camera import shot_cameras
    from foamfx.scene.outputs import from_manifests

    return {"fps": fps, "meters_per_unit": float(first.get("meters_per_unit", 1.0)),
            "up_axis": str(first.get("up_axis", "Y")).upper(),
            # the root stage's UsdGeom.Cameras (exporters/usd_camera.py), seen through [render] size
            "cameras": shot_cameras(caches), "render_size": list(from_manifests(caches.values(), "render").size)}


@contextlib.contextmanager
def timed(timings, name):
    """Add the seconds spent in the block to ``timings[name]`` (no-op when timings is None)."""
    if timings is None:
        yield
        return
    start = time.perf_counter()
    try:
        yield
    finally:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - start
