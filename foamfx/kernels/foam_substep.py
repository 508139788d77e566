"""Per-particle bookkeeping of one foam substep (foamfx.foam.motion), one pass each.

Each kernel replaces a few numpy expressions over every foam row (masks,
fancy-indexed copies, temporaries of 2-3 M rows) with one loop that writes in
place; the arithmetic is the same, so the results are bit for bit those of
the expressions they replace.
"""

import math

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels.foam_sample import FAST_SURFACE, SURFACE


@njit_parallel
def heun_mean(u, local_speed, u_ahead, local_ahead, frac_ahead):
    """Heun's corrector: where the predicted point saw water (frac_ahead > 0), in place

        u = 0.5 (u + u_ahead),  local_speed = max(local_speed, local_ahead);

    elsewhere the start's values stay (Euler). u, u_ahead : (n, 3) m/s;
    local_speed, local_ahead : (n,) m/s; frac_ahead : (n,) neighbour fraction.
    """
    for i in prange(u.shape[0]):
        if frac_ahead[i] > 0.0:
            for a in range(3):
                u[i, a] = 0.5 * (u[i, a] + u_ahead[i, a])
            if local_ahead[i] > local_speed[i]:
                local_speed[i] = local_ahead[i]


@njit_parallel
def moved_from(x, x_pred, limit2, out):
    """out[i] = |x_i - x_pred_i|^2 > limit2 (x, x_pred (n, 3) m; limit2 m^2; out (n,) bool); the count."""
    count = 0
    for i in prange(x.shape[0]):
        dx = x[i, 0] - x_pred[i, 0]
        dy = x[i, 1] - x_pred[i, 1]
        dz = x[i, 2] - x_pred[i, 2]
        off = dx * dx + dy * dy + dz * dz > limit2
        out[i] = off
        count += off
    return count


@njit_parallel
def max_speed_ratio(v, foam_type, local_speed, floor):
    """The largest |v_f| / U_loc of surface and fast-surface foam where U_loc > floor (0 if none).

    v : (n, 3) m/s; foam_type : (n,) int32; local_speed : (n,) m/s, U_loc; floor : m/s.
    """
    best = 0.0
    for i in prange(v.shape[0]):
        t = foam_type[i]
        if (t == SURFACE or t == FAST_SURFACE) and local_speed[i] > floor:
            ratio = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]) / local_speed[i]
            best = max(best, ratio)
    return best
