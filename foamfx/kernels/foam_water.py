"""The water between two cached frames, by id, for the foam pass (kernels).

Merged water particles (one row per id over both frames) are evaluated at
frame fraction s in [0, 1]; ``mode`` says which frames a row exists in (0:
both, 1: the first only, 2: the second only; foamfx.foam.advection explains
the rule).
"""

import math

from foamfx._jit import njit_parallel, prange


@njit_parallel
def gather_water(order, points_sorted, v0, v1, o0, o1, mode, s, h, water_out):
    """The packed water rows the foam-water pass reads, at frame fraction ``s``, in grid order.

    Row j is merged water particle ``order[j]`` (the grid's sort), at
    ``points_sorted[j]`` (m). v0, v1, o0, o1 : (m, 3) float64, the two frames'
    velocities (m/s) and omega (rad/s) of the merged particles; mode : (m,) int8,
    0 in both frames, 1 in the first only (presence 1 - s), 2 in the second only
    (presence s); s in [0, 1]; h : m. Velocity and omega are linear in s (mode 0)
    or held. water_out : (m, foam_sample.WATER_COLS) float64, written: x (3),
    v (3), omega (3), presence, |v| + h |omega| (m/s, the local speed scale), 0
    -- one contiguous row per particle, so the pass copies candidates row by row.
    """
    for j in prange(order.shape[0]):
        p = order[j]
        md = mode[p]
        if md == 0:
            a = 1.0 - s
            b = s
            water_out[j, 9] = 1.0
        elif md == 1:
            a = 1.0
            b = 0.0
            water_out[j, 9] = 1.0 - s
        else:
            a = 0.0
            b = 1.0
            water_out[j, 9] = s
        vv = 0.0
        oo = 0.0
        for c in range(3):
            vc = a * v0[p, c] + b * v1[p, c]
            oc = a * o0[p, c] + b * o1[p, c]
            water_out[j, c] = points_sorted[j, c]
            water_out[j, 3 + c] = vc
            water_out[j, 6 + c] = oc
            vv += vc * vc
            oo += oc * oc
        water_out[j, 10] = math.sqrt(vv) + h * math.sqrt(oo)
        water_out[j, 11] = 0.0


@njit_parallel
def interpolate_positions(x0, x1, v0, v1, mode, s, duration, x_out):
    """Water positions at frame fraction ``s`` (m), merged particles by id.

    mode 0 (in both frames): (1 - s) x0 + s x1. mode 1 (first frame only,
    removed during the frame): x0 + v0 s duration. mode 2 (second frame only,
    born during the frame): x1 - v1 (1 - s) duration. x0, x1, v0, v1 : (m, 3)
    float64; mode : (m,) int8; duration : s; x_out : (m, 3) float64.
    """
    for p in prange(x0.shape[0]):
        md = mode[p]
        for c in range(3):
            if md == 0:
                x_out[p, c] = (1.0 - s) * x0[p, c] + s * x1[p, c]
            elif md == 1:
                x_out[p, c] = x0[p, c] + v0[p, c] * (s * duration)
            else:
                x_out[p, c] = x1[p, c] - v1[p, c] * ((1.0 - s) * duration)
