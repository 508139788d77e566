"""Per-frame numbers about the foam an artist can tune against (beyond the paper).

- **Clumping index**: the Clark–Evans ratio R = (mean nearest-neighbour
  distance) / (that of a uniform random pattern of the same density):
  R = 1 for complete spatial randomness, R < 1 clumped ("viscous, clumped
  foam"), R > 1 more regular than random (2 for a square lattice). Computed
  in screen space (the foam in view, pixel units) and in 3D (2D for a 2D
  scene), in the window of the points' bounding box. Points near the window
  edge have their nearest neighbour cut off, which biases the plain ratio
  upwards; foamfx uses Hanisch's (1984) edge-corrected estimate: only points
  closer to their neighbour than to the window boundary count, each weighted
  by 1 / |W eroded by its distance|.
  Expected distances: 1 / (2 lambda) in 1D, 0.5 / sqrt(lambda) in 2D,
  Gamma(4/3) (3 / (4 pi lambda))^(1/3) = 0.5540 lambda^(-1/3) in 3D
  (lambda = n / |W|). The index compares settings on one shot: foam on a
  surface fills only part of any box, which reads as R < 1 by itself.
- **Rotational energy**: sum_f 1/2 I_f |omega_pf|^2 (J), the foam's own
  rotation about the water particles (Eq. 14), I_f = k m as L = I_f omega;
  and sum_f 1/2 I_f |omega|^2, the water's rotation where the foam is.
- **Speed ratio**: |v_f| / U_loc of the surface and fast-surface foam that
  moved this frame (not the newborn),
  U_loc = max over the water neighbours of |v_p| + h |omega_p|; Eq. (15)
  keeps it below 1 + sqrt(alpha).
"""

import math

import numpy as np

from foamfx.foam import spin_transfer as transfer, types
from foamfx.foam.water_field import WaterBetween
from foamfx.foam.dissolution import screen_positions
from foamfx.foam.motion import LAST_FIELD, RATIO_FLOOR, foam_inertia, kernel_support, sample_over
from foamfx.kernels import foam_nearest, hashgrid

#: Nearest-neighbour queries per clumping index at most (a seeded random subset beyond).
MAX_QUERIES = 200_000
_EXPECTED_3D = math.gamma(4.0 / 3.0) * (3.0 / (4.0 * math.pi)) ** (1.0 / 3.0)


def nearest_distances(points, queries=None):
    """Distance from each of ``points[queries]`` to its nearest other point (m or px).

    points : (n, d), d = 1, 2 or 3; queries : (m,) int64 indices (default: all).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[1] < 3:
        pts = np.concatenate([pts, np.zeros((pts.shape[0], 3 - pts.shape[1]))], axis=1)
    pts = np.ascontiguousarray(pts)
    n = pts.shape[0]
    queries = np.arange(n, dtype=np.int64) if queries is None else np.asarray(queries, dtype=np.int64)
    out = np.full(queries.shape[0], math.inf)
    if n < 2:
        return out
    extent = pts.max(axis=0) - pts.min(axis=0)
    dims = int((extent > 0).sum())
    volume = float(np.prod(extent[extent > 0])) if dims else 0.0
    cell = 2.0 * (volume / n) ** (1.0 / dims) if dims and volume > 0 else 1.0
    grid = hashgrid.build(pts, cell)
    foam_nearest.nearest_distance(pts[queries], queries, 4, *grid.kernel_args(), out)
    return out


def expected_nearest(density, dim):
    """Mean nearest-neighbour distance of a Poisson pattern of ``density`` (per m^dim) in 1, 2 or 3 D."""
    if dim == 1:
        return 0.5 / density
    if dim == 2:
        return 0.5 / math.sqrt(density)
    return _EXPECTED_3D * density ** (-1.0 / 3.0)


def clark_evans(points, max_queries=MAX_QUERIES, seed=0):
    """Edge-corrected Clark–Evans ratio of ``points`` (n, d), d = 1, 2 or 3, in their bounding box.

    Returns {"ratio", "mean_nn", "expected_nn", "n", "used", "density", "dim"}:
    points spread along fewer axes (all in a plane, say) are measured in that
    lower dimension (``dim``); ratio is None with fewer than 3 points or all
    points in one place.
    """
    pts = np.asarray(points, dtype=np.float64)
    n, d = pts.shape[0], pts.shape[1] if pts.ndim == 2 else 0
    result = {"ratio": None, "mean_nn": None, "expected_nn": None, "n": int(n), "used": 0, "density": None,
              "dim": d}
    if n < 3 or d not in (1, 2, 3):
        return result
    flat = pts.max(axis=0) - pts.min(axis=0) <= 0.0
    if flat.all():
        return result
    if flat.any():  # points in a plane (or on a line): the ratio in that lower dimension
        pts = np.ascontiguousarray(pts[:, ~flat])
        d = pts.shape[1]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = hi - lo
    density = n / float(np.prod(extent))
    queries = np.arange(n, dtype=np.int64)
    if n > max_queries:
        queries = np.sort(np.random.default_rng(seed).choice(n, max_queries, replace=False))
    dist = nearest_distances(pts, queries)
    q = pts[queries]
    border = np.minimum(q - lo, hi - q).min(axis=1)
    eroded = np.prod(np.maximum(extent[None, :] - 2.0 * dist[:, None], 0.0), axis=1)
    use = (dist <= border) & (eroded > 0) & np.isfinite(dist)
    if not use.any():
        return result
    weight = 1.0 / eroded[use]
    mean = float((dist[use] * weight).sum() / weight.sum())
    expected = expected_nearest(density, d)
    result.update(ratio=mean / expected, mean_nn=mean, expected_nn=expected, used=int(use.sum()),
                  density=density, dim=d)
    return result


def clumping_screen(foam, ctx):
    """Clark–Evans ratio of the foam in view, in pixels (dict of :func:`clark_evans`)."""
    pix, inside = screen_positions(foam.x, ctx.camera, ctx.width, ctx.height)
    return clark_evans(pix[inside])


def clumping_space(foam, ctx):
    """Clark–Evans ratio of the foam in 3D (in the xy plane for a 2D scene)."""
    return clark_evans(foam.x[:, :2] if ctx.dim == 2 else foam.x)


def rotational_energy(foam, ctx):
    """(sum 1/2 I_f |omega_pf|^2, sum 1/2 I_f |omega|^2) in J."""
    inertia = foam_inertia(ctx)
    own = 0.5 * inertia * float((foam.omega_pf ** 2).sum())
    water = 0.5 * inertia * float((foam.omega ** 2).sum())
    return own, water


def speed_ratios(foam, water, ctx):
    """|v_f| / U_loc (n_carried,) of moved (age > 0) surface and fast-surface foam against ``water``.

    U_loc is a maximum over the water within h, so any field holding that water
    gives the same bits: the motion stage's last field when it ended on ``water``
    (ctx.scratch), else one built over the water near the foam.
    """
    if len(foam) == 0:
        return np.zeros(0)
    h = kernel_support(ctx)
    held = ctx.scratch.get(LAST_FIELD)
    if held is not None and held[0] is water:
        between, field = held[1], held[2]
    else:  # the water near the foam only, in the motion stage's reused buffers (the held field's)
        ctx.scratch.pop(LAST_FIELD, None)
        between = WaterBetween(water, water, h, scratch=ctx.scratch)
        field = between.field(0.0, near=foam.x, scratch=True)
    sample = transfer.Sample.empty(len(foam))
    sample_over(between, field, foam.x, foam.v, ctx.params.motion, types.full_weight(h, ctx.dx, ctx.dim),
                np.asarray(field.visit_order(foam.x)), False, sample, criterion=foam.birth_criterion)
    carried = (foam.foam_type == types.FOAM_TYPES["surface"]) | (foam.foam_type == types.FOAM_TYPES["fast_surface"])
    # moved foam only: a newborn (age 0) has the velocity of its birth triangle's vertices, which
    # Eq. (15) never acted on, so its ratio says nothing about the motion stage's bound
    keep = carried & (foam.age > 0.0) & (sample.local_speed > RATIO_FLOOR)
    speed = np.sqrt((foam.v[keep] ** 2).sum(axis=1))
    return speed / sample.local_speed[keep]


def frame_counts(foam):
    """The cheap part of :func:`frame_diagnostics` (count, types, mean opacity): the frames between
    two full diagnostics (``[foam] diagnostics_every``)."""
    return {"count": len(foam), "types": types.counts_by_type(foam.foam_type),
            "mean_opacity": float(foam.opacity.mean()) if len(foam) else 0.0}


def frame_diagnostics(foam, water, ctx):
    """The foam frame's diagnostics as a JSON-ready dict (for frame meta and the manifest).

    foam : FoamParticles after the frame's stages; water : WaterFrame of the
    same frame (None skips the speed ratios); ctx : FoamContext.
    """
    screen = clumping_screen(foam, ctx)
    space = clumping_space(foam, ctx)
    own, at_water = rotational_energy(foam, ctx)
    out = {**frame_counts(foam),
           "clumping_screen": screen["ratio"], "clumping_3d": space["ratio"],
           "clumping_screen_detail": screen, "clumping_3d_detail": space,
           "rotational_energy_J": own, "water_rotational_energy_J": at_water}
    if water is not None:
        ratios = speed_ratios(foam, water, ctx)
        stats = {f"p{q}": float(np.percentile(ratios, q)) for q in (50, 90, 99)} if ratios.size else {}
        stats["max"] = float(ratios.max()) if ratios.size else 0.0
        stats["bound"] = transfer.speed_ratio_bound(ctx.params.motion.alpha)
        out["speed_ratio"] = stats
    return out
