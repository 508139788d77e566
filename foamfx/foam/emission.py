"""Foam particles from region triangles: Weber-number counts, sampling, birth attributes.

Per triangle T of a region (paper §3.1.2; docs/methods.md §1.2, §2.1):

    We_T  = rho |v|^2 L / sigma                   Weber number of the water at T
    Phi_T = (min(We, We_max) - min(We, We_min)) / (We_max - We_min)   in [0, 1]
    n_T   = rate * Phi_T * m_T * A_T * dt          expected births this frame

``|v|^2`` is the mean over T's vertices of the squared speed of the water each
vertex sees, ``L`` a fixed droplet length (``weber_length``, m: not the water's
particle size, so We does not change with the water's resolution), ``m_T`` the
mask's mean at the vertices, ``dt`` the frame duration (so the amount per second
does not change with the fps) and ``A_T`` the triangle's area *as the camera
sees it*, m^2: its area in nodes times the square of a node's footprint at the
triangle's mean distance. ``n_T`` is rounded stochastically (``floor(n_T + U)``)
so that small triangles still emit on average what they should.

Each birth lies uniformly inside the 3D triangle (vertices from Eqs. 7-8),
moves with the water velocity interpolated barycentrically from the vertices,
takes the water's omega the same way, and lives ``lifespan_min + Phi U
(lifespan_max - lifespan_min)`` seconds (docs/methods.md §1.2).
"""

import numpy as np

from foamfx.io.cache import BIRTH_CRITERIA, FOAM_TYPES
from foamfx.foam.state import FoamParticles


def clamp_potential(value, lo, hi):
    """Ihmsen et al.'s clamp Phi(I, lo, hi) in [0, 1] (docs/methods.md §2.1), elementwise."""
    value = np.asarray(value, dtype=np.float64)
    return (np.minimum(value, hi) - np.minimum(value, lo)) / (hi - lo)


def weber_number(speed2, density, length, surface_tension):
    """We = rho |v|^2 L / sigma for squared speeds (m^2/s^2), kg/m^3, m, N/m."""
    return density * np.asarray(speed2, dtype=np.float64) * length / surface_tension


def stochastic_round(expected, rng):
    """(T,) int64 counts with E[count] = expected: ``floor(expected + U)``."""
    return np.floor(expected + rng.random(expected.shape[0])).astype(np.int64)


def sample_triangles(vertices, counts, rng):
    """Uniform points in 3D triangles.

    vertices : (T, 3, 3) float64 m; counts : (T,) int64 points per triangle.
    Returns (which (N,) int64 triangle of each point, bary (N, 3) float64
    barycentric weights). Square-root-free folding: (u, v) ~ U^2, reflected
    into the lower triangle when u + v > 1.
    """
    which = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    uv = rng.random((which.shape[0], 2))
    fold = uv.sum(axis=1) > 1.0
    uv[fold] = 1.0 - uv[fold]
    bary = np.empty((which.shape[0], 3))
    bary[:, 1], bary[:, 2] = uv[:, 0], uv[:, 1]
    bary[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
    return which, bary


def interpolate(bary, which, per_vertex):
    """Barycentric blend (N, k) of per-vertex values (T, 3, k) at points (which, bary)."""
    return np.einsum("nv,nvk->nk", bary, per_vertex[which])


def births(vertices, vertex_v, vertex_omega, phi, counts, criterion, rng, next_id, frame, lifespan,
           fast_speed=1.0):
    """FoamParticles born in triangles (see the module docstring), ids from ``next_id``.

    vertices, vertex_v, vertex_omega : (T, 3, 3) float64 (m, m/s, rad/s);
    phi : (T,) float64; counts : (T,) int64; criterion : "acceleration" (C
    minus C*) or "wave" (C*, Eq. 10: the paper's wave foam), stored in
    ``birth_criterion``; lifespan : (min, max) seconds. The motion type a
    birth starts with is the motion stage's for foam on the surface: surface,
    or fast_surface where its velocity is at least ``fast_speed`` m/s (the
    motion stage decides it again from the water at its next substep).
    """
    which, bary = sample_triangles(vertices, counts, rng)
    n = which.shape[0]
    born = FoamParticles.empty(n)
    born.id[:] = np.arange(next_id, next_id + n, dtype=np.int64)
    born.x[:] = interpolate(bary, which, vertices)
    born.v[:] = interpolate(bary, which, vertex_v)
    born.omega[:] = interpolate(bary, which, vertex_omega)
    fast = (born.v ** 2).sum(axis=1) >= float(fast_speed) ** 2
    born.foam_type[:] = np.where(fast, FOAM_TYPES["fast_surface"], FOAM_TYPES["surface"])
    born.birth_frame[:] = frame
    born.birth_criterion[:] = BIRTH_CRITERIA[criterion]
    lo, hi = lifespan
    born.lifespan[:] = lo + phi[which] * rng.random(n) * (hi - lo)
    return born
