"""Foam types and how each moves (Ihmsen et al. 2012; docs/methods.md §2.4-2.5).

Types (foamfx.io.cache.FOAM_TYPES) are re-evaluated at every substep from the
water-neighbour fraction

    phi = sum_p w_pf / w_full,   w_pf = presence_p (1 - |x_f - x_p|^2 / h^2)^3

where w_full is the same sum inside still water at the cache's nominal
density (8 particles per cell; :func:`full_weight`): phi is about 1 deep in
the water, 1/2 on a flat surface and 0 in the air, whatever the resolution.

==========  ==============================================  ======================================
type        when                                            motion
==========  ==============================================  ======================================
spray       phi < spray_fraction (0.18)                     ballistic, optional air drag
bubble      phi > bubble_fraction (0.6)                     buoyancy -k_b g, drag to the water
fast surf.  otherwise, water speed >= fast_speed (1 m/s)    with the water, no surface hold
surface     otherwise                                       with the water, held at surface_level
==========  ==============================================  ======================================

The defaults match Ihmsen et al.'s neighbour counts (spray below 6, bubbles
above 20 of about 33 in a full neighbourhood of support h = 4 r = 1 dx).
Eq. (15) acts on bubbles, surface and fast-surface foam; surface foam keeps
its tangential part (``tangential_surface``). These are motion types, not the
paper's wave foam: that is foam born in C* (Eq. 10), ``birth_criterion`` 1,
whatever its type, and ``wave_only`` restricts Eq. (15) to it (§6).

Solids: after each substep the foam is kept inside the domain box and pushed
out of the scene's colliders (:meth:`foamfx.world.ColliderSet.push_out`),
the same layer the water solver uses.
"""

import math

import numpy as np

from foamfx.io.cache import BIRTH_CRITERIA, FOAM_TYPES
from foamfx.kernels import foam_integrate, foam_sample
from foamfx.core.constants import PARTICLES_PER_CELL

assert (foam_sample.SPRAY, foam_sample.SURFACE, foam_sample.FAST_SURFACE, foam_sample.BUBBLE) == (
    FOAM_TYPES["spray"], FOAM_TYPES["surface"], FOAM_TYPES["fast_surface"], FOAM_TYPES["bubble"])
assert foam_sample.WAVE_BORN == BIRTH_CRITERIA["wave"]

#: Water particles per cell in the cache (2 x 2 x 2 seeding, kept by the solver).


def full_weight(h, dx, dim=3):
    """sum_p (1 - r^2 / h^2)^3 over still water of 8 particles per cell around a point.

    3D: 8 / dx^3 * int_ball (1 - r^2/h^2)^3 dV = 8 (h/dx)^3 * 64 pi / 315.
    2D (a one-cell slab, every particle on the mid-plane): 8 / dx^2 * pi h^2 / 4
    = 2 pi (h/dx)^2. h, dx : m.
    """
    ratio = float(h) / float(dx)
    if dim == 2:
        return 2.0 * math.pi * ratio ** 2
    return PARTICLES_PER_CELL * ratio ** 3 * 64.0 * math.pi / 315.0


def counts_by_type(foam_type):
    """{type name: count} of a (n,) int32 foam_type array."""
    counts = np.bincount(np.asarray(foam_type, dtype=np.int64), minlength=len(FOAM_TYPES))
    return {name: int(counts[code]) for name, code in FOAM_TYPES.items()}


def integrate(x, v, foam_type, sample, dt, ctx, h):
    """Move foam at ``x``, ``v`` (n, 3) by ``dt`` s with the kernel outputs ``sample``, in place.

    Sets foam_type (n,) int32 from the sample, then x and v (spray and bubbles
    integrate their own velocity, foam takes the water's; module doc).
    ``dt = 0`` only sets the types and the foam velocities. h : m, the kernel support.
    """
    p = ctx.params.motion
    foam_type[...] = sample.foam_type
    foam_integrate.integrate_types(
        x, v, foam_type, sample.u, sample.frac, sample.grad, float(dt),
        np.ascontiguousarray(ctx.gravity, dtype=np.float64), float(p.spray_drag),
        float(p.bubble_buoyancy), float(p.bubble_drag), float(p.surface_hold), float(p.surface_level),
        float(h), np.ascontiguousarray(ctx.lower, dtype=np.float64),
        np.ascontiguousarray(ctx.upper, dtype=np.float64), float(ctx.particle_radius), int(ctx.dim))


def keep_out_of_solids(foam, ctx, t):
    """Push foam out of the scene's colliders at time ``t`` s (SDF >= particle radius), in place."""
    if ctx.colliders is None or ctx.colliders.is_empty or len(foam) == 0:
        return
    ctx.colliders.push_out(foam.x, foam.v, float(ctx.particle_radius), float(t), int(ctx.dim))
