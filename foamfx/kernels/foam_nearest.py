"""Nearest-neighbour distances through the shared hash grid (clumping diagnostics).

Written here rather than taken from a k-d tree library: the project has no
scipy dependency, and the hash grid it already has answers the question in
O(n) for the near-uniform densities foam has. A query searches the block of
cells within ``rings`` of its own cell, growing the block until the nearest
point found is closer than ``rings`` cell edges (then nothing outside can be
closer); past ``max_rings`` it scans every point.
"""

import math

import numpy as np

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels import hashgrid


@njit_parallel
def nearest_distance(queries, self_index, max_rings, cell_start, order, points_sorted, origin,
                     inv_cell, dims, table_size, dist_out):
    """Distance from each query to the nearest grid point other than itself.

    queries : (m, 3) float64, m; self_index : (m,) int64, the point index of
    each query in the grid's points (-1 if none: nothing is skipped);
    max_rings : int; the grid arrays from :meth:`HashGrid.kernel_args`;
    dist_out : (m,) float64, m (inf when the grid has no other point).
    """
    nq = queries.shape[0]
    n = points_sorted.shape[0]
    cell = 1.0 / inv_cell
    side = 2 * max_rings + 1
    nblocks = (nq + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for q in range(b * hashgrid.QUERY_BLOCK, min(nq, (b + 1) * hashgrid.QUERY_BLOCK)):
            qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
            me = self_index[q]
            best = math.inf
            done = False
            for rings in range(1, max_rings + 1):
                nk = hashgrid.stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys)
                for m in range(nk):
                    key = keys[m]
                    for s in range(cell_start[key], cell_start[key + 1]):
                        if order[s] == me:
                            continue
                        dx = qx - points_sorted[s, 0]
                        dy = qy - points_sorted[s, 1]
                        dz = qz - points_sorted[s, 2]
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < best:
                            best = d2
                if best <= (rings * cell) * (rings * cell):
                    done = True
                    break
            if not done:
                for s in range(n):
                    if order[s] == me:
                        continue
                    dx = qx - points_sorted[s, 0]
                    dy = qy - points_sorted[s, 1]
                    dz = qz - points_sorted[s, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < best:
                        best = d2
            dist_out[q] = math.sqrt(best)
