"""Curvature flow on the depth map (paper Eq. 9, after van der Laan, Green and Sainz 2009).

The depth map Z of splatted particles is bumpy at the particle scale. The flow
``dz/dt = H`` of Eq. (9) moves every water node along its view ray by the mean
curvature of the surface the map describes, which irons the bumps out while
leaving silhouettes alone; the curvature map F of Eq. (10) is the mean
curvature of the flowed map.

Surface and sign. Node ``(i, j)`` at distance ``d`` sees the eye-space point
``d (s_x(i), s_y(j), -1)``, ``s_x = (2 (i + 1/2) / N_x - 1) / P_11``, ``s_y``
alike (one node spans ``c d`` metres, ``c = 2 / (N_y P_22)``). foamfx takes
the mean curvature ``H = (E N - 2 F M + G L) / (2 (E G - F^2))`` of that
perspective surface from central differences of d, with the sign chosen so
that **F > 0 where the water bulges toward the camera** (a sphere seen from
outside has F = +1/R, a crest is positive, a trough negative). F is in 1/m:
a physical curvature, the same for any node count and camera distance.
van der Laan et al. use the same finite differences but a normal that drops
the perspective terms (exact on the view axis only; on a tilted plane it
reads up to ~0.1 1/m at 400 x 300); evaluating the perspective surface exactly
reads a plane as flat to 1e-5 1/m at the same cost.

Edges (van der Laan et al.): a derivative along an axis is zero where a
neighbour on that axis is background, off the map, or differs in depth by more
than ``jump`` metres, so there is no smoothing across depth discontinuities
or into the background, and background nodes are never moved.

Step. One iteration is ``d <- d + tau (c d)^2 F``: for gentle slopes this is
``d <- d + tau/2 * (discrete Laplacian of d)``, explicit diffusion, stable for
``tau <= 0.5``; after ``n`` iterations bumps narrower than ~``sqrt(tau n)``
nodes are gone. :func:`flow_schedule` picks ``n`` and ``tau`` for a smoothing
length given in nodes; the birth stage gives it as a fixed part of the picture
height, so the flow irons out the same features at any node count.
"""

import math

import numpy as np

from foamfx.core.jit import njit_inline, njit_parallel, prange


@njit_inline
def _usable(d, j, i, dc, jump):
    ny, nx = d.shape
    if i < 0 or j < 0 or i >= nx or j >= ny:
        return False
    dn = d[j, i]
    return math.isfinite(dn) and abs(dn - dc) <= jump


@njit_inline
def _mean_curvature(d, j, i, c, sx, sy, jump):
    """F at node (j, i) of distance map ``d`` (1/m, convex toward the camera > 0); 0 on background."""
    dc = d[j, i]
    if not math.isfinite(dc):
        return 0.0
    ok_x = _usable(d, j, i - 1, dc, jump) and _usable(d, j, i + 1, dc, jump)
    ok_y = _usable(d, j - 1, i, dc, jump) and _usable(d, j + 1, i, dc, jump)
    di = dii = dj = djj = dij = 0.0
    if ok_x:
        di = 0.5 * (d[j, i + 1] - d[j, i - 1])
        dii = d[j, i + 1] + d[j, i - 1] - 2.0 * dc
    if ok_y:
        dj = 0.5 * (d[j + 1, i] - d[j - 1, i])
        djj = d[j + 1, i] + d[j - 1, i] - 2.0 * dc
    if (ok_x and ok_y and _usable(d, j + 1, i + 1, dc, jump) and _usable(d, j - 1, i - 1, dc, jump)
            and _usable(d, j + 1, i - 1, dc, jump) and _usable(d, j - 1, i + 1, dc, jump)):
        dij = 0.25 * (d[j + 1, i + 1] + d[j - 1, i - 1] - d[j - 1, i + 1] - d[j + 1, i - 1])
    rx, ry = sx[i], sy[j]
    # P = d r with r = (rx, ry, -1); dr/di = (c, 0, 0), dr/dj = (0, c, 0)
    pix, piy, piz = di * rx + dc * c, di * ry, -di
    pjx, pjy, pjz = dj * rx, dj * ry + dc * c, -dj
    piix, piiy, piiz = dii * rx + 2.0 * di * c, dii * ry, -dii
    pjjx, pjjy, pjjz = djj * rx, djj * ry + 2.0 * dj * c, -djj
    pijx, pijy, pijz = dij * rx + dj * c, dij * ry + di * c, -dij
    nx_, ny_, nz_ = piy * pjz - piz * pjy, piz * pjx - pix * pjz, pix * pjy - piy * pjx
    norm = math.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
    if norm == 0.0:
        return 0.0
    nx_, ny_, nz_ = nx_ / norm, ny_ / norm, nz_ / norm
    e = pix * pix + piy * piy + piz * piz
    f = pix * pjx + piy * pjy + piz * pjz
    g = pjx * pjx + pjy * pjy + pjz * pjz
    l_ = piix * nx_ + piiy * ny_ + piiz * nz_
    m = pijx * nx_ + pijy * ny_ + pijz * nz_
    n = pjjx * nx_ + pjjy * ny_ + pjjz * nz_
    # n = P_i x P_j points toward the camera, for which a sphere's H is -1/R: flip to convex-positive
    return -(e * n - 2.0 * f * m + g * l_) / (2.0 * (e * g - f * f))


@njit_parallel
def curvature_map(d, c, sx, sy, jump, out):
    """Mean curvature F (1/m) of distance map ``d`` (ny, nx) m (+inf = background) into ``out``.

    c : metres per node per metre of distance; sx (nx,), sy (ny,) : node ray
    slopes; jump : m, the depth difference that counts as a discontinuity.
    """
    ny, nx = d.shape
    for j in prange(ny):
        for i in range(nx):
            out[j, i] = _mean_curvature(d, j, i, c, sx, sy, jump)


@njit_parallel
def flow_step(d, c, sx, sy, jump, tau, out):
    """One explicit step of Eq. (9): ``out = d + tau (c d)^2 F(d)`` on water nodes, background kept."""
    ny, nx = d.shape
    for j in prange(ny):
        for i in range(nx):
            dc = d[j, i]
            if math.isfinite(dc):
                s = c * dc
                out[j, i] = dc + tau * s * s * _mean_curvature(d, j, i, c, sx, sy, jump)
            else:
                out[j, i] = dc


def flow_schedule(length, tau_max):
    """(iterations, tau) of a flow that smooths over ``length`` nodes: ``iterations * tau = length^2``.

    For gentle slopes a step is diffusion with coefficient tau / 2, so after n
    steps a bump of width sigma is damped like a Gaussian of variance
    ``n tau`` nodes^2: n = ceil(length^2 / tau_max) steps of tau = length^2 / n
    smooth over ``length`` nodes with the stable step ``tau <= tau_max``. The
    birth stage gives ``length`` as a fixed fraction of the picture height times
    the node rows, so the flow smooths over the same part of the picture (and F
    measures the same features) for any node count.
    """
    length2 = float(length) ** 2
    if length2 <= 0.0:
        return 0, float(tau_max)
    iterations = int(math.ceil(length2 / float(tau_max) - 1e-9))
    return iterations, length2 / iterations


def curvature_flow(distance, space, iterations, tau, jump):
    """(smoothed distance, F): ``iterations`` flow steps of Eq. (9), then the mean curvature (1/m).

    distance : (ny, nx) float64, m, +inf on background (not modified);
    space : :class:`foamfx.foam.projection.ProjectiveSpace`; tau : step (<= 0.5);
    jump : m, depth discontinuity threshold.
    """
    c = space.node_scale
    sx, sy = space.node_slopes()
    a = np.array(distance, dtype=np.float64, copy=True)
    b = np.empty_like(a)
    for _ in range(int(iterations)):
        flow_step(a, c, sx, sy, float(jump), float(tau), b)
        a, b = b, a
    F = np.empty_like(a)
    curvature_map(a, c, sx, sy, float(jump), F)
    return a, F
