"""Kernels of ``foamfx import``: matching particles between frames, local spacing.

Written on the shared hash grid (:mod:`foamfx.kernels.hashgrid`) rather than a
k-d tree library: scipy is not a foamfx dependency, and for the near-uniform
density of a liquid a uniform grid answers "nearest within r" in O(n).
"""

import math

import numpy as np

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels import hashgrid


@njit_parallel
def best_candidates(prev_x, prev_v, dt, use_target_v, targets_v, taken, radius, query_order, rings,
                    cell_start, order, points_sorted, origin, inv_cell, dims, table_size,
                    best_out, cost_out):
    """For every particle of the previous frame, the best untaken particle of this frame.

    The grid is built over this frame's positions. A candidate t is scored by
    how far it lies from where the previous particle p should be now::

        cost = |x_t - x_p - dt (v_p + v_t) / 2|^2     (use_target_v: trapezoid, O(dt^3))
        cost = |x_t - x_p - dt v_p|^2                  (otherwise: O(dt^2))

    Only candidates within ``radius`` of the prediction x_p + dt v_p count.

    prev_x, prev_v : (m, 3) float64, m and m/s; dt : s; use_target_v : bool;
    targets_v : (n, 3) float64, m/s (read only with use_target_v);
    taken : (n,) bool, candidates already matched (skipped); radius : m;
    query_order : (m,) int64, the order to visit the queries in (by cell: neighbours stay in cache);
    rings, grid arrays: from ``hashgrid.build(x, cell)`` with a cell of at least ``radius``;
    best_out : (m,) int64, index into this frame's particles or -1;
    cost_out : (m,) float64, m^2 (inf when none).
    """
    m = prev_x.shape[0]
    r2 = radius * radius
    side = 2 * rings + 1
    nblocks = (m + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for j in range(b * hashgrid.QUERY_BLOCK, min(m, (b + 1) * hashgrid.QUERY_BLOCK)):
            p = query_order[j]
            qx = prev_x[p, 0] + dt * prev_v[p, 0]
            qy = prev_x[p, 1] + dt * prev_v[p, 1]
            qz = prev_x[p, 2] + dt * prev_v[p, 2]
            nk = hashgrid.stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys)
            best = -1
            best_cost = math.inf
            for k in range(nk):
                key = keys[k]
                for s in range(cell_start[key], cell_start[key + 1]):
                    dx = points_sorted[s, 0] - qx  # sequential reads first, the scattered ones after
                    dy = points_sorted[s, 1] - qy
                    dz = points_sorted[s, 2] - qz
                    if dx * dx + dy * dy + dz * dz >= r2:
                        continue
                    t = order[s]
                    if taken[t]:
                        continue
                    if use_target_v:
                        # the trapezoid prediction moves the query by dt (v_t - v_p) / 2
                        dx -= 0.5 * dt * (targets_v[t, 0] - prev_v[p, 0])
                        dy -= 0.5 * dt * (targets_v[t, 1] - prev_v[p, 1])
                        dz -= 0.5 * dt * (targets_v[t, 2] - prev_v[p, 2])
                    c = dx * dx + dy * dy + dz * dz
                    if c < best_cost or (c == best_cost and t < best):
                        best_cost = c
                        best = t
            best_out[p] = best
            cost_out[p] = best_cost


@njit_parallel
def neighbour_counts(x, radius, rings, cell_start, order, points_sorted, origin, inv_cell, dims,
                     table_size, count_out):
    """Number of other points within ``radius`` of each point (number density).

    x : (n, 3) float64, m, the points the grid was built from; radius : m;
    count_out : (n,) int64.
    """
    n = x.shape[0]
    r2 = radius * radius
    side = 2 * rings + 1
    nblocks = (n + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for p in range(b * hashgrid.QUERY_BLOCK, min(n, (b + 1) * hashgrid.QUERY_BLOCK)):
            qx, qy, qz = x[p, 0], x[p, 1], x[p, 2]
            nk = hashgrid.stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys)
            c = 0
            for k in range(nk):
                key = keys[k]
                for s in range(cell_start[key], cell_start[key + 1]):
                    dx = points_sorted[s, 0] - qx
                    dy = points_sorted[s, 1] - qy
                    dz = points_sorted[s, 2] - qz
                    if dx * dx + dy * dy + dz * dz < r2:
                        c += 1
            count_out[p] = c - 1


@njit_parallel
def neighbour_mean(x, values, valid, fallback, h, rings, cell_start, order, points_sorted, origin,
                   inv_cell, dims, table_size, out):
    """Weighted mean of ``values`` over each point's valid neighbours within h, itself excluded.

    Weights (1 - r^2/h^2)^3. x : (n, 3) float64, m, the points the grid was built from;
    values : (n, 3) float64; valid : (n,) bool, which values count; fallback : (n, 3)
    float64, the result where no valid neighbour is within h; out : (n, 3) float64.
    """
    n = x.shape[0]
    h2 = h * h
    side = 2 * rings + 1
    nblocks = (n + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for j in range(b * hashgrid.QUERY_BLOCK, min(n, (b + 1) * hashgrid.QUERY_BLOCK)):
            p = order[j]
            px, py, pz = points_sorted[j, 0], points_sorted[j, 1], points_sorted[j, 2]
            nk = hashgrid.stencil_keys(px, py, pz, origin, inv_cell, dims, table_size, rings, keys)
            wsum = 0.0
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for k in range(nk):
                key = keys[k]
                for s in range(cell_start[key], cell_start[key + 1]):
                    q = order[s]
                    if q == p or not valid[q]:
                        continue
                    rx = points_sorted[s, 0] - px
                    ry = points_sorted[s, 1] - py
                    rz = points_sorted[s, 2] - pz
                    r2 = rx * rx + ry * ry + rz * rz
                    if r2 >= h2:
                        continue
                    u = 1.0 - r2 / h2
                    w = u * u * u
                    wsum += w
                    sx += w * values[q, 0]
                    sy += w * values[q, 1]
                    sz += w * values[q, 2]
            if wsum > 0.0:
                out[p, 0] = sx / wsum
                out[p, 1] = sy / wsum
                out[p, 2] = sz / wsum
            else:
                out[p, 0] = fallback[p, 0]
                out[p, 1] = fallback[p, 1]
                out[p, 2] = fallback[p, 2]


@njit_parallel
def frame_change(v, rows, v_prev, L_prev, dv_ext, fps, v_before_out, L_before_out, accel_out, d_out):
    """Each particle's previous velocity and L by id, and its frame acceleration (paper §3.1.1).

    v : (n, 3) float64, m/s, this frame; rows : (n,) int64, each particle's row in the
    previous frame or -1 (new); v_prev : (m, 3) float64, m/s; L_prev : (m, 3) float64,
    kg m^2/s; dv_ext : (3,) float64, m/s, gravity times the frame dt; fps : 1/s.
    Out: v_before (n, 3) (v - dv_ext for a new particle: no force on it), L_before (n, 3)
    (0 for a new one), accel (n, 3) = (v - v_prev) fps and d (n,) = |accel| (0 for a new one).
    """
    for p in prange(v.shape[0]):
        r = rows[p]
        s = 0.0
        for a in range(3):
            if r >= 0:
                vb = v_prev[r, a]
                L_before_out[p, a] = L_prev[r, a]
                acc = (v[p, a] - vb) * fps
            else:
                vb = v[p, a] - dv_ext[a]
                L_before_out[p, a] = 0.0
                acc = 0.0
            v_before_out[p, a] = vb
            accel_out[p, a] = acc
            s += acc * acc
        d_out[p] = math.sqrt(s)
