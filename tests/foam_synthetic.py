"""Synthetic water and foam for the foam-motion tests (plain functions, not fixtures)."""

import numpy as np

from foamfx.world.camera import Camera
from foamfx.foam.context import FoamContext
from foamfx.scene.foam import FoamSection
from foamfx.foam.state import FoamParticles
from foamfx.foam.water import WaterFrame

FPS = 30.0


def water_block(lower, upper, dx, seed=0, jitter=0.3):
    """Positions (n, 3) of a block of water, 8 jittered particles per cell, as the solver seeds."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    counts = np.maximum(np.round((upper - lower) / dx).astype(int), 1)
    cells = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), -1).reshape(-1, 1, 3)
    octants = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), -1).reshape(1, 8, 3)
    rng = np.random.default_rng(seed)
    offsets = 0.5 + jitter * (rng.random((cells.shape[0], 8, 3)) - 0.5)
    return (lower + (cells + 0.5 * (octants + offsets)) * dx).reshape(-1, 3)


def frame(number, x, v=None, omega=None, ids=None):
    """A WaterFrame at time (number - 1) / FPS."""
    n = x.shape[0]
    v = np.zeros((n, 3)) if v is None else np.asarray(v, dtype=float)
    omega = np.zeros((n, 3)) if omega is None else np.broadcast_to(omega, (n, 3)).astype(float)
    ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
    return WaterFrame(number, (number - 1) / FPS, ids, np.ascontiguousarray(x, dtype=float),
                      np.ascontiguousarray(v), np.ascontiguousarray(omega), np.zeros(n))


def context(dx, lower=(0.0, 0.0, 0.0), upper=(1.0, 1.0, 1.0), motion=None, dissolution=None,
            gravity=(0.0, -9.81, 0.0), dim=3, colliders=None, camera=None, width=400, height=300, fps=FPS):
    """A FoamContext with [foam.motion] / [foam.dissolution] overrides (dicts)."""
    params = FoamSection.model_validate({"motion": motion or {}, "dissolution": dissolution or {}})
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if camera is None:
        centre = 0.5 * (lower + upper)
        camera = Camera("test", tuple(centre + [0.0, 0.6, 2.5]), tuple(centre), (0.0, 1.0, 0.0), 45.0)
    return FoamContext(params=params, camera=camera, width=width, height=height, fps=fps, dx=dx,
                       particle_radius=0.25 * dx, particle_mass=1000.0 * dx ** 3 / 8.0,
                       gravity=np.asarray(gravity, dtype=float), lower=lower, upper=upper, dim=dim,
                       colliders=colliders)


def foam_at(points, v=None, lifespan=3.0, foam_type=1):
    """FoamParticles at ``points`` (n, 3) with velocities ``v`` and one lifespan (s)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    foam = FoamParticles.empty(points.shape[0])
    foam.x[...] = points
    if v is not None:
        foam.v[...] = v
    foam.id[...] = np.arange(points.shape[0])
    foam.lifespan[...] = lifespan
    foam.foam_type[...] = foam_type
    return foam


#: [foam.motion] settings that make every foam particle the fast-surface motion type (code 2, no
#: neighbour-count types): for isolated water particles in the transfer tests.
ALL_WAVE = {"spray_fraction": 0.0, "bubble_fraction": 1e9, "fast_speed": 0.0}
