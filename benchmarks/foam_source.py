"""Where base advection takes the water velocity from: water particles or a grid (measurement).

``python -m benchmarks foam_source``. The water block of
:mod:`benchmarks.foam_motion` carries the analytic velocity ``swirl(x)``
exactly (no noise), and the velocity at foam points is estimated two ways:

- ``particles``: foamfx's way, the Shepard average of the water particles
  within h = dx through the shared hash grid (the fused foam-water pass, with
  alpha = 0 and, separately, with Eq. 15 at alpha = 10);
- ``grid``: a velocity grid of spacing dx made from the particles by a
  trilinear splat (sum w v / sum w per node; the water cache has no grid, so
  the foam pass would have to build it), then trilinear interpolation at the
  foam; nodes no particle reaches count as empty, and their weight is left
  out of the interpolation (as a FLIP solver's extrapolation would fill them).

Foam points lie in the bulk (2 dx below the surface) and on the surface (within
+-0.5 dx of the top particles' height), where foam lives. The error is the rms
of |estimate - swirl| over the rms of |swirl|.
"""

import time

import numpy as np

from benchmarks.foam_motion import scene, swirl
from foamfx.core.jit import njit


DESCRIPTION = "advection source: water particles vs a velocity grid at the foam (error, seconds)"


def add_arguments(parser):
    parser.add_argument("--water", type=float, default=0.25e6, help="water particle count (default 0.25 M)")


def run(args):
    return compare_sources(int(args.water))


@njit
def splat_trilinear(x, v, origin, dx, dims, momentum, weight):
    """Trilinear particle-to-node splat: momentum (nx, ny, nz, 3) += w v, weight += w (serial scatter)."""
    for p in range(x.shape[0]):
        gx = (x[p, 0] - origin[0]) / dx
        gy = (x[p, 1] - origin[1]) / dx
        gz = (x[p, 2] - origin[2]) / dx
        i0, j0, k0 = int(np.floor(gx)), int(np.floor(gy)), int(np.floor(gz))
        fx, fy, fz = gx - i0, gy - j0, gz - k0
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    i, j, k = i0 + a, j0 + b, k0 + c
                    if i < 0 or j < 0 or k < 0 or i >= dims[0] or j >= dims[1] or k >= dims[2]:
                        continue
                    w = (fx if a else 1 - fx) * (fy if b else 1 - fy) * (fz if c else 1 - fz)
                    weight[i, j, k] += w
                    for d in range(3):
                        momentum[i, j, k, d] += w * v[p, d]


@njit
def interpolate_trilinear(q, origin, dx, dims, velocity, filled, out):
    """Trilinear interpolation of node velocities at q (m, 3), over filled nodes only."""
    for p in range(q.shape[0]):
        gx = (q[p, 0] - origin[0]) / dx
        gy = (q[p, 1] - origin[1]) / dx
        gz = (q[p, 2] - origin[2]) / dx
        i0, j0, k0 = int(np.floor(gx)), int(np.floor(gy)), int(np.floor(gz))
        fx, fy, fz = gx - i0, gy - j0, gz - k0
        total = 0.0
        acc = np.zeros(3)
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    i, j, k = i0 + a, j0 + b, k0 + c
                    if i < 0 or j < 0 or k < 0 or i >= dims[0] or j >= dims[1] or k >= dims[2]:
                        continue
                    if not filled[i, j, k]:
                        continue
                    w = (fx if a else 1 - fx) * (fy if b else 1 - fy) * (fz if c else 1 - fz)
                    total += w
                    for d in range(3):
                        acc[d] += w * velocity[i, j, k, d]
        for d in range(3):
            out[p, d] = acc[d] / total if total > 0 else 0.0


def _error(estimate, exact):
    return float(np.sqrt(((estimate - exact) ** 2).sum(axis=1).mean() / (exact ** 2).sum(axis=1).mean()))


def compare_sources(count, repeat=3, seed=0):
    """Rows: source, where, relative rms error, median seconds (for the whole foam set)."""
    from foamfx.foam import spin_transfer as transfer, types
    from foamfx.foam.water_field import WaterBetween
    from foamfx.foam.motion import kernel_support

    ctx, prev, _, foam = scene(count, 1.4, 0.0, 1, seed=seed)
    dx = ctx.dx
    x = prev.x
    v = swirl(x)
    top = float(x[:, 1].max())
    rng = np.random.default_rng(seed + 5)
    nf = len(foam)
    sets = {
        "bulk": np.stack([rng.random(nf), np.full(nf, top - 2.0 * dx), rng.random(nf)], axis=1),
        "surface": np.stack([rng.random(nf), top + rng.uniform(-0.5, 0.5, nf) * dx, rng.random(nf)], axis=1),
    }
    for q in sets.values():
        q[:, [0, 2]] = 0.05 + 0.9 * q[:, [0, 2]]  # away from the block's sides
    water = prev.__class__(prev.frame, prev.time, prev.id, x, v, prev.omega, prev.acceleration)
    h = kernel_support(ctx)
    w_full = types.full_weight(h, dx, 3)
    rows = []
    for where, q in sets.items():
        exact = swirl(q)
        zero_v = np.zeros_like(q)
        for alpha in (0.0, 10.0):
            params = ctx.params.motion.model_copy(update={"alpha": alpha})
            seconds = []
            for _ in range(repeat + 1):
                t0 = time.perf_counter()
                field = WaterBetween(water, water, h).field(0.0)
                s = transfer.sample(q, zero_v, field, params, w_full)
                seconds.append(time.perf_counter() - t0)
            row = {"source": "particles" if alpha == 0 else "particles+Eq15", "where": where,
                   "foam": nf, "seconds": float(np.median(seconds[1:]))}
            if alpha == 0:
                row["rel_rms_error"] = _error(s.u, exact)
            rows.append(row)
        origin = x.min(axis=0) - dx
        dims = np.ceil((x.max(axis=0) - origin) / dx).astype(np.int64) + 2
        seconds = []
        for _ in range(repeat + 1):
            t0 = time.perf_counter()
            momentum = np.zeros((*dims, 3))
            weight = np.zeros(tuple(dims))
            splat_trilinear(x, v, origin, dx, dims, momentum, weight)
            filled = weight > 1e-3
            node_v = np.where(filled[..., None], momentum / np.maximum(weight, 1e-300)[..., None], 0.0)
            est = np.empty_like(q)
            interpolate_trilinear(q, origin, dx, dims, node_v, filled, est)
            seconds.append(time.perf_counter() - t0)
        rows.append({"source": "grid", "where": where, "foam": nf, "seconds": float(np.median(seconds[1:])),
                     "rel_rms_error": _error(est, exact)})
    return rows
