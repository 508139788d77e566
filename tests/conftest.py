"""Shared fixtures: small real caches written through foamfx.cache.CacheWriter."""

import numpy as np
import pytest

from foamfx import __version__
from foamfx.cache import FOAM_ATTRIBUTES, FOAM_TYPES, WATER_ATTRIBUTES, CacheWriter


def make_manifest(kind, frames, fps=24.0, dx=0.05, resolution=(20, 20, 20), dim=3):
    """A manifest with every field the solver writes (see docs/cache_format.md)."""
    res = list(resolution)
    return {
        "kind": kind,
        "foamfx_version": __version__,
        "scene": {"name": "synthetic", "path": "synthetic.toml", "preset": None},
        "parameters": {},
        "fps": fps,
        "frame_start": frames[0],
        "frame_end": frames[-1],
        "dx": dx,
        "dim": dim,
        "domain": {"origin": [0.0, 0.0, 0.0], "size": [r * dx for r in res], "resolution": res},
        "particle_radius": 0.5 * dx,
        "particle_mass": 1000.0 * dx ** 3 / 8,
        "up_axis": "Y",
        "meters_per_unit": 1.0,
        "cameras": [{"name": "main", "position": [0.5, 0.6, 2.5], "look_at": [0.5, 0.3, 0.5],
                     "up": [0.0, 1.0, 0.0], "fov_deg": 45.0}],
        "seed": 0,
    }


def write_synthetic_cache(folder, kind="water", frames=(1, 2, 3), count=200, seed=0, fps=24.0, dx=0.05):
    """Random but reproducible particles; the count changes per frame like a real sim.

    Returns ``{frame: {attribute: array}}`` exactly as written (after the
    writer's dtype casts), for round-trip comparisons.
    """
    rng = np.random.default_rng(seed)
    attributes = WATER_ATTRIBUTES if kind == "water" else FOAM_ATTRIBUTES
    writer = CacheWriter(folder, attributes)
    writer.write_manifest(make_manifest(kind, list(frames), fps=fps, dx=dx))
    written = {}
    next_id = 0
    for f in frames:
        n = count + 10 * (f - frames[0])
        arrays = {}
        for name, spec in attributes.items():
            if name == "id":
                arrays[name] = np.arange(next_id, next_id + n, dtype=np.int64) * 3 + 2**33
            elif name == "position":
                arrays[name] = rng.uniform(0.1, 0.9, (n, 3))
            elif name == "foam_type":
                arrays[name] = rng.integers(0, len(FOAM_TYPES), n).astype(np.int32)
            elif name in ("birth_frame", "birth_criterion"):
                arrays[name] = rng.integers(0, 2, n).astype(np.int32) + (f if name == "birth_frame" else 0)
            elif name == "opacity":
                arrays[name] = rng.uniform(0.0, 1.0, n)
            elif name in ("lifespan", "age", "acceleration"):
                arrays[name] = rng.uniform(0.0, 5.0, n)
            else:
                arrays[name] = rng.normal(0.0, 1.0, spec.shape(n))
        next_id += 5
        writer.write_frame(f, arrays, {"time": (f - frames[0]) / fps})
        written[f] = {k: np.asarray(v, dtype=attributes[k].dtype) for k, v in arrays.items()}
    return written


@pytest.fixture
def water_cache(tmp_path):
    """(out_dir, written) for a 3-frame synthetic water cache in out_dir/water."""
    written = write_synthetic_cache(tmp_path / "out" / "water", "water")
    return tmp_path / "out", written


@pytest.fixture
def foam_cache(tmp_path):
    """(out_dir, water_written, foam_written): water and foam caches side by side."""
    water = write_synthetic_cache(tmp_path / "out" / "water", "water")
    foam = write_synthetic_cache(tmp_path / "out" / "foam", "foam", count=300, seed=1)
    return tmp_path / "out", water, foam
