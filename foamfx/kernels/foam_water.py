"""The water between two cached frames, by id, for the foam pass (kernels).

Merged water particles (one row per id over both frames) are held in merged
order: row p of ``x0, v0, o0`` (the first frame) and of ``x1, v1, o1`` (the
second) is the same particle, and ``mode[p]`` says which frames it is in (0:
both, 1: the first only, removed during the frame; 2: the second only, born
during it; the missing side's row is not read). Rows are evaluated at frame
fraction s in [0, 1] (foamfx.foam.water_field explains the rule); ``rows``
picks which merged particles a kernel evaluates (``whole``: all of them, in
order, so row j is particle j).
"""

import math

from foamfx.core.jit import REDUCTION_BLOCK, njit_parallel, prange
from foamfx.kernels.particles import box_add, box_init


@njit_parallel
def gather_water(order, x, rows, whole, mode, v0, v1, o0, o1, s, h, water_out):
    """The packed water rows the foam-water pass reads, at frame fraction ``s``, in grid order.

    Row j is merged water particle ``rows[order[j]]`` (``order``: the grid's
    sort of ``rows``; with ``whole``, rows[i] = i) at ``x[order[j]]`` (m; x :
    (k, 3), the positions of ``rows``). mode : (m,) int8; v0, o0 / v1, o1 :
    (m, 3) float64, the two frames' velocities (m/s) and omega (rad/s) in
    merged order; s in [0, 1]; h : m. In both frames: velocity and omega
    linear in s, presence 1; first frame only: held, presence 1 - s; second
    only: held, presence s. water_out : (len(order), foam_sample.WATER_COLS)
    float64, written: x (3), v (3), omega (3), presence, |v| + h |omega| (m/s,
    the local speed scale), 0 -- one contiguous row per particle, so the pass
    copies candidates row by row.
    """
    for j in prange(order.shape[0]):
        i = order[j]
        p = i if whole else rows[i]
        md = mode[p]
        # weights of the two frames' velocity and omega; a row in one frame only holds its own
        if md == 0:
            wa = 1.0 - s
            water_out[j, 9] = 1.0
        elif md == 1:
            wa = 1.0
            water_out[j, 9] = 1.0 - s
        else:
            wa = 0.0
            water_out[j, 9] = s
        vv = 0.0
        oo = 0.0
        for c in range(3):
            if wa == 1.0:
                vc = v0[p, c]
                oc = o0[p, c]
            elif wa == 0.0:
                vc = v1[p, c]
                oc = o1[p, c]
            else:
                vc = wa * v0[p, c] + s * v1[p, c]
                oc = wa * o0[p, c] + s * o1[p, c]
            water_out[j, c] = x[i, c]
            water_out[j, 3 + c] = vc
            water_out[j, 6 + c] = oc
            vv += vc * vc
            oo += oc * oc
        water_out[j, 10] = math.sqrt(vv) + h * math.sqrt(oo)
        water_out[j, 11] = 0.0


@njit_parallel
def interpolate_rows(rows, mode, x0, x1, v0, v1, s, duration, x_out, partial):
    """Positions (m) at frame fraction ``s`` of the merged water particles ``rows``, and their bounds.

    In both frames: (1 - s) x0 + s x1. First frame only (removed during the
    frame): x0 + v0 s duration. Second only (born during it): x1 - v1 (1 - s)
    duration. rows : (k,) int64; mode : (m,) int8; x0, v0 / x1, v1 : (m, 3)
    float64, the frames' positions (m) and velocities (m/s) in merged order;
    duration : s; x_out : (k, 3) float64. partial : (ceil(k / REDUCTION_BLOCK), 7)
    float64, written per block of rows: lower corner (3), upper corner (3) and
    the count of non-finite rows (left out of the corners).
    """
    k = rows.shape[0]
    for blk in prange(partial.shape[0]):
        box_init(partial, blk)
        for j in range(blk * REDUCTION_BLOCK, min((blk + 1) * REDUCTION_BLOCK, k)):
            p = rows[j]
            md = mode[p]
            for c in range(3):
                if md == 0:
                    x_out[j, c] = (1.0 - s) * x0[p, c] + s * x1[p, c]
                elif md == 1:
                    x_out[j, c] = x0[p, c] + v0[p, c] * (s * duration)
                else:
                    x_out[j, c] = x1[p, c] - v1[p, c] * ((1.0 - s) * duration)
            box_add(partial, blk, x_out[j, 0], x_out[j, 1], x_out[j, 2])
