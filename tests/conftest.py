"""Shared fixtures: small real caches written through foamfx.io.cache.CacheWriter."""

import numpy as np
import pytest

from foamfx.io.cache import BIRTH_CRITERIA, FOAM_ATTRIBUTES, FOAM_TYPES, WATER_ATTRIBUTES, CacheWriter
from foamfx.io.water_manifest import water_manifest

#: Synthetic foam: splat radius as a fraction of dx, opacity ramps (s), inertia factor of L = I omega.
FOAM_RADIUS_FRACTION = 0.2
FOAM_RAMP_IN = 0.1
FOAM_RAMP_OUT = 0.2
FOAM_INERTIA = 2e-9


def make_manifest(kind, frames, fps=24.0, dx=0.05, resolution=(20, 20, 20), dim=3):
    """A manifest with every field the solver (water) or the foam pass (foam) writes.

    See docs/cache_format.md. A foam manifest has no particle mass: its
    ``particle_radius`` is the foam splat radius, and ``water`` names the
    water cache it was computed from.
    """
    res = list(resolution)
    manifest = water_manifest(
        scene_name="synthetic", scene_path="synthetic.toml", preset=None, parameters={},
        fingerprint="synthetic-water-0", fps=fps, frames=(frames[0], frames[-1]), dx=dx, dim=dim,
        domain={"origin": [0.0, 0.0, 0.0], "size": [r * dx for r in res], "resolution": res},
        particle_radius=0.5 * dx, particle_volume=dx ** 3 / 8, particle_mass=1000.0 * dx ** 3 / 8,
        particle_inertia=None, seed=0,
        cameras=[{"name": "main", "position": [0.5, 0.6, 2.5], "look_at": [0.5, 0.3, 0.5],
                  "up": [0.0, 1.0, 0.0], "fov_deg": 45.0}])
    manifest["kind"] = kind
    if kind == "foam":
        for key in ("particle_mass", "particle_volume", "particle_inertia", "fingerprint", "failures"):
            del manifest[key]
        manifest["particle_radius"] = FOAM_RADIUS_FRACTION * dx
        manifest["water"] = {"path": "../water", "fingerprint": "synthetic-water-0"}
    return manifest


def foam_opacity(age, lifespan):
    """The synthetic opacity ramp: 0 at birth, 1 after FOAM_RAMP_IN s, down to 0 as lifespan runs out."""
    return np.clip(age / FOAM_RAMP_IN, 0.0, 1.0) * np.clip(lifespan / FOAM_RAMP_OUT, 0.0, 1.0)


def _foam_births(rng, n, frame, first_id, fps, initial):
    """``n`` new foam particles born in ``frame`` (``initial``: already alive, of random age)."""
    age = rng.uniform(0.0, 0.5, n) if initial else np.zeros(n)
    omega = rng.normal(0.0, 5.0, (n, 3))
    return {
        "id": np.arange(first_id, first_id + n, dtype=np.int64) * 3 + 2**33,
        "position": rng.uniform(0.1, 0.9, (n, 3)),
        "velocity": rng.normal(0.0, 1.0, (n, 3)),
        "foam_type": rng.integers(0, len(FOAM_TYPES), n),
        # a few particles live less than two frames, so every sequence has deaths
        "lifespan": np.where(rng.uniform(size=n) < 0.1, rng.uniform(0.01, 1.5 / fps, n), rng.uniform(0.2, 3.0, n)),
        "age": age,
        "birth_frame": frame - np.floor(age * fps).astype(np.int64),
        "birth_criterion": rng.integers(0, len(BIRTH_CRITERIA), n),
        "omega": omega,
        "angular_momentum": FOAM_INERTIA * omega,
        "omega_pf": rng.normal(0.0, 2.0, (n, 3)),
    }


def _foam_frames(rng, frames, count, fps):
    """Foam that lives: ids persist, survivors age and move, the dead are replaced by births.

    Frame ``f`` holds ``count + 10 (f - first)`` particles. Yields ``(frame, arrays)``.
    """
    alive = None
    next_id = 0
    for f in frames:
        n = count + 10 * (f - frames[0])
        if alive is None:
            alive = _foam_births(rng, n, f, next_id, fps, initial=True)
            next_id += n
        else:
            dt = 1.0 / fps
            keep = alive["lifespan"] > dt
            alive = {k: v[keep][:n] for k, v in alive.items()}
            alive["lifespan"] = alive["lifespan"] - dt
            alive["age"] = alive["age"] + dt
            alive["position"] = np.clip(alive["position"] + dt * alive["velocity"], 0.05, 0.95)
            born = _foam_births(rng, n - len(alive["id"]), f, next_id, fps, initial=False)
            next_id += len(born["id"])
            alive = {k: np.concatenate([alive[k], born[k]]) for k in alive}
        arrays = dict(alive, opacity=foam_opacity(alive["age"], alive["lifespan"]))
        yield f, arrays


def _water_frames(rng, frames, count):
    """Random water particles; ids shift by 5 per frame, so some persist."""
    next_id = 0
    for f in frames:
        n = count + 10 * (f - frames[0])
        arrays = {}
        for name, spec in WATER_ATTRIBUTES.items():
            if name == "id":
                arrays[name] = np.arange(next_id, next_id + n, dtype=np.int64) * 3 + 2**33
            elif name == "position":
                arrays[name] = rng.uniform(0.1, 0.9, (n, 3))
            elif name == "acceleration":
                arrays[name] = rng.uniform(0.0, 5.0, n)
            else:
                arrays[name] = rng.normal(0.0, 1.0, spec.shape(n))
        next_id += 5
        yield f, arrays


def write_synthetic_cache(folder, kind="water", frames=(1, 2, 3), count=200, seed=0, fps=24.0, dx=0.05):
    """Reproducible particles; the count changes per frame like a real sim.

    Water is random per frame. Foam follows its particles: persistent ids,
    age and lifespan advancing by 1/fps, deaths when the lifespan runs out,
    births with age 0 and ``birth_frame`` = the frame, opacity ramping in
    and out (so exactly 0 and exactly 1 both occur), every type and birth
    criterion present. Returns ``{frame: {attribute: array}}`` exactly as
    written (after the writer's dtype casts), for round-trip comparisons.
    """
    rng = np.random.default_rng(seed)
    attributes = WATER_ATTRIBUTES if kind == "water" else FOAM_ATTRIBUTES
    writer = CacheWriter(folder, attributes)
    writer.write_manifest(make_manifest(kind, list(frames), fps=fps, dx=dx))
    generated = _water_frames(rng, frames, count) if kind == "water" else _foam_frames(rng, frames, count, fps)
    written = {}
    for f, arrays in generated:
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
