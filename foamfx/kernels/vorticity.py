"""Angular velocity of a particle velocity field: omega = 1/2 curl v (``foamfx import``).

The velocity gradient at particle i is the weighted least-squares fit over its
neighbours j within h (weights w = (1 - r^2/h^2)^3)::

    M = sum_j w r r^T,   B = sum_j w r (v_j - v_i)^T,   G = M^-1 B,   G[a, b] = d v_b / d x_a
    omega = 1/2 (G[1,2] - G[2,1], G[2,0] - G[0,2], G[0,1] - G[1,0])

with r = x_j - x_i. Least squares rather than an SPH gradient: it is exact for
a linear field even where the neighbourhood is one-sided (free surface, walls),
where an SPH sum is biased. M is regularised by ``eps`` times its trace so a
flat or nearly empty neighbourhood gives a small, finite omega. A rigid
rotation v = Omega x x gives omega = Omega.
"""

import numpy as np

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels import hashgrid
from foamfx.kernels.angular import support_weight


@njit_parallel
def half_curl_lsq(x, v, h, eps, rings, cell_start, order, points_sorted, origin, inv_cell, dims,
                  table_size, omega_out):
    """omega = 1/2 curl v by a least-squares velocity gradient (module doc).

    x : (n, 3) float64, m (the points the grid was built from); v : (n, 3) float64, m/s;
    h : support radius, m; eps : regularisation, fraction of trace(M);
    omega_out : (n, 3) float64, rad/s.
    """
    n = x.shape[0]
    h2 = h * h
    side = 2 * rings + 1
    nblocks = (n + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        M = np.empty((3, 3))
        B = np.empty((3, 3))
        for j in range(b * hashgrid.QUERY_BLOCK, min(n, (b + 1) * hashgrid.QUERY_BLOCK)):
            p = order[j]
            px, py, pz = points_sorted[j, 0], points_sorted[j, 1], points_sorted[j, 2]
            vx, vy, vz = v[p, 0], v[p, 1], v[p, 2]
            M[:, :] = 0.0
            B[:, :] = 0.0
            nk = hashgrid.stencil_keys(px, py, pz, origin, inv_cell, dims, table_size, rings, keys)
            for k in range(nk):
                key = keys[k]
                for s in range(cell_start[key], cell_start[key + 1]):
                    rx = points_sorted[s, 0] - px
                    ry = points_sorted[s, 1] - py
                    rz = points_sorted[s, 2] - pz
                    w = support_weight(rx * rx + ry * ry + rz * rz, h2)
                    if w == 0.0:
                        continue
                    q = order[s]
                    dvx = v[q, 0] - vx
                    dvy = v[q, 1] - vy
                    dvz = v[q, 2] - vz
                    M[0, 0] += w * rx * rx
                    M[0, 1] += w * rx * ry
                    M[0, 2] += w * rx * rz
                    M[1, 1] += w * ry * ry
                    M[1, 2] += w * ry * rz
                    M[2, 2] += w * rz * rz
                    B[0, 0] += w * rx * dvx
                    B[0, 1] += w * rx * dvy
                    B[0, 2] += w * rx * dvz
                    B[1, 0] += w * ry * dvx
                    B[1, 1] += w * ry * dvy
                    B[1, 2] += w * ry * dvz
                    B[2, 0] += w * rz * dvx
                    B[2, 1] += w * rz * dvy
                    B[2, 2] += w * rz * dvz
            reg = eps * (M[0, 0] + M[1, 1] + M[2, 2]) + 1e-300
            a, bb, c = M[0, 0] + reg, M[0, 1], M[0, 2]
            d, e, f = M[1, 1] + reg, M[1, 2], M[2, 2] + reg
            # inverse of the symmetric [[a, bb, c], [bb, d, e], [c, e, f]] by cofactors
            i00 = d * f - e * e
            i01 = c * e - bb * f
            i02 = bb * e - c * d
            i11 = a * f - c * c
            i12 = bb * c - a * e
            i22 = a * d - bb * bb
            det = a * i00 + bb * i01 + c * i02
            inv = 1.0 / det
            # G = M^-1 B; only the off-diagonal entries the curl needs
            g12 = (i01 * B[0, 2] + i11 * B[1, 2] + i12 * B[2, 2]) * inv
            g21 = (i02 * B[0, 1] + i12 * B[1, 1] + i22 * B[2, 1]) * inv
            g20 = (i02 * B[0, 0] + i12 * B[1, 0] + i22 * B[2, 0]) * inv
            g02 = (i00 * B[0, 2] + i01 * B[1, 2] + i02 * B[2, 2]) * inv
            g01 = (i00 * B[0, 1] + i01 * B[1, 1] + i02 * B[2, 1]) * inv
            g10 = (i01 * B[0, 0] + i11 * B[1, 0] + i12 * B[2, 0]) * inv
            omega_out[p, 0] = 0.5 * (g12 - g21)
            omega_out[p, 1] = 0.5 * (g20 - g02)
            omega_out[p, 2] = 0.5 * (g01 - g10)
