"""The water between two cached frames, by id, for the foam pass (kernels).

A merged water particle (one row per id over both frames) is addressed by
its rows in the two frames: ``r0[p]`` in the first (-1: born during the
frame), ``r1[p]`` in the second (-1: removed during the frame); the frames'
arrays (or a frame's copy in merged order, foamfx.foam.advection) are read
through them. Rows are
evaluated at frame fraction s in [0, 1] (foamfx.foam.advection explains the
rule); ``rows`` picks which merged particles a kernel evaluates.
"""

import math

from foamfx._jit import REDUCTION_BLOCK, njit_parallel, prange
from foamfx.kernels.particles import box_add, box_init


@njit_parallel
def gather_water(order, x, rows, r0, r1, v0, v1, o0, o1, s, h, water_out):
    """The packed water rows the foam-water pass reads, at frame fraction ``s``, in grid order.

    Row j is merged water particle ``rows[order[j]]`` (``order``: the grid's
    sort of ``rows``) at ``x[order[j]]`` (m; x : (k, 3), the positions of
    ``rows``). r0, r1 : (m,) int64 rows in the two frames (-1: not there);
    v0, o0 / v1, o1 : the frames' velocities (m/s) and omega (rad/s);
    s in [0, 1]; h : m. In both frames: velocity and
    omega linear in s, presence 1; first frame only: held, presence 1 - s;
    second only: held, presence s. water_out : (len(order),
    foam_sample.WATER_COLS) float64, written: x (3), v (3), omega (3),
    presence, |v| + h |omega| (m/s, the local speed scale), 0 -- one
    contiguous row per particle, so the pass copies candidates row by row.
    """
    for j in prange(order.shape[0]):
        i = order[j]
        p = rows[i]
        a = r0[p]
        b = r1[p]
        # weights of the two frames' velocity and omega; a row in one frame only holds its own
        if a >= 0 and b >= 0:
            wa = 1.0 - s
            water_out[j, 9] = 1.0
        elif a >= 0:
            wa = 1.0
            water_out[j, 9] = 1.0 - s
        else:
            wa = 0.0
            water_out[j, 9] = s
        vv = 0.0
        oo = 0.0
        for c in range(3):
            if wa == 1.0:
                vc = v0[a, c]
                oc = o0[a, c]
            elif wa == 0.0:
                vc = v1[b, c]
                oc = o1[b, c]
            else:
                vc = wa * v0[a, c] + s * v1[b, c]
                oc = wa * o0[a, c] + s * o1[b, c]
            water_out[j, c] = x[i, c]
            water_out[j, 3 + c] = vc
            water_out[j, 6 + c] = oc
            vv += vc * vc
            oo += oc * oc
        water_out[j, 10] = math.sqrt(vv) + h * math.sqrt(oo)
        water_out[j, 11] = 0.0


@njit_parallel
def interpolate_rows(rows, r0, r1, x0, x1, v0, v1, s, duration, x_out, partial):
    """Positions (m) at frame fraction ``s`` of the merged water particles ``rows``, and their bounds.

    In both frames: (1 - s) x0 + s x1. First frame only (removed during the
    frame): x0 + v0 s duration. Second only (born during it): x1 - v1 (1 - s)
    duration. rows : (k,) int64; r0, r1 : (m,) int64 (-1: not there);
    x0, v0 / x1, v1 : the frames' positions (m) and velocities (m/s);
    duration : s; x_out : (k, 3) float64. partial : (ceil(k / REDUCTION_BLOCK), 7)
    float64, written per block of rows: lower corner (3), upper corner (3) and
    the count of non-finite rows (left out of the corners).
    """
    k = rows.shape[0]
    for blk in prange(partial.shape[0]):
        box_init(partial, blk)
        for j in range(blk * REDUCTION_BLOCK, min((blk + 1) * REDUCTION_BLOCK, k)):
            p = rows[j]
            a = r0[p]
            b = r1[p]
            for c in range(3):
                if a >= 0 and b >= 0:
                    x_out[j, c] = (1.0 - s) * x0[a, c] + s * x1[b, c]
                elif a >= 0:
                    x_out[j, c] = x0[a, c] + v0[a, c] * (s * duration)
                else:
                    x_out[j, c] = x1[b, c] - v1[b, c] * ((1.0 - s) * duration)
            box_add(partial, blk, x_out[j, 0], x_out[j, 1], x_out[j, 2])
