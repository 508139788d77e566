"""The water cache's manifest: the one builder every producer of water uses.

The solver (:mod:`foamfx.solver.simulate`), prescribed water
(:mod:`foamfx.solver.prescribed`) and ``foamfx import``
(:mod:`foamfx.importer.convert`) all write a water cache the foam pass reads
the same way; this module is the single place its fields are spelled
(docs/cache_format.md lists them with units).
"""

import shutil
from pathlib import Path

import numpy as np

from foamfx import __version__
from foamfx.io.cache import MANIFEST
from foamfx.io.checkpoints import FOLDER as CHECKPOINTS
from foamfx.io.failures import FailureLog


def default_camera(origin, size, is_2d=False):
    """A camera looking at the domain's centre from the front, above and to the side.

    ``origin``, ``size``: the domain's corner and extent in m. A 2D domain is
    seen straight on along +z.
    """
    origin = np.asarray(origin, dtype=np.float64)
    size = np.asarray(size, dtype=np.float64)
    center = origin + 0.5 * size
    extent = float(size.max())
    offset = np.array([0.0, 0.0, 1.6]) if is_2d else np.array([0.35, 0.45, 1.9])
    return {"name": "main", "position": (center + offset * extent).tolist(), "look_at": center.tolist(),
            "up": [0.0, 1.0, 0.0], "fov_deg": 45.0}


def water_manifest(*, scene_name, scene_path, preset, parameters, fingerprint, fps, frames, dx, dim, domain,
                   particle_radius, particle_volume, particle_mass, particle_inertia, cameras, seed,
                   failures=None, **extra):
    """The manifest dict of a water cache.

    ``frames``: (first, last) frame numbers; ``domain``: ``{"origin", "size",
    "resolution"}`` in m and cells; ``particle_*`` in m, m³, kg, kg m² (the
    inertia ``I`` of Eq. 13, None without angular momentum); ``failures``: a
    :class:`FailureLog` (none recorded when None). ``extra`` keys (e.g.
    ``import``) are added as given.
    """
    manifest = {
        "kind": "water",
        "foamfx_version": __version__,
        "scene": {"name": scene_name, "path": str(scene_path), "preset": preset},
        "parameters": parameters,
        "fingerprint": fingerprint,
        "fps": float(fps),
        "frame_start": int(frames[0]),
        "frame_end": int(frames[1]),
        "dx": float(dx),
        "dim": int(dim),
        "domain": domain,
        "particle_radius": particle_radius,
        "particle_volume": particle_volume,
        "particle_mass": particle_mass,
        "particle_inertia": particle_inertia,
        "up_axis": "Y",
        "meters_per_unit": 1.0,
        "cameras": cameras,
        "seed": seed,
        "failures": (failures or FailureLog()).as_dict(),
    }
    manifest.update(extra)
    return manifest


def clear_water(water_dir, *extra_files):
    """Remove a water cache's frames, checkpoints, manifest and ``extra_files`` (names in the folder)."""
    water_dir = Path(water_dir)
    if not water_dir.exists():
        return
    for p in water_dir.glob("frame_*.npz"):
        p.unlink()
    shutil.rmtree(water_dir / CHECKPOINTS, ignore_errors=True)
    for name in (*extra_files, MANIFEST):
        (water_dir / name).unlink(missing_ok=True)
