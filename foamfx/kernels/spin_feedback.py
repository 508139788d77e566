"""Spin acting back on the water as an exchange (the ``feedback`` option, paper Fig. 5a).

The paper's 2D validation lets "all particles move with angular velocity
omega_p". foamfx does that as a *transfer*: the spin L of the particles and
the orbital angular momentum of the flow, sum_p m x_p x v_p, trade through
equal and opposite pair impulses, so what the flow gains the spins lose.

For a pair (p, n) within the support h, with r = x_p - x_n, u = v_p - v_n:

    Omega_pn = (r x u) / |r|^2                       the pair's orbital rotation (Eq. 14)
    wbar     = (omega_p + omega_n) / 2, its part perpendicular to r
    I_pair   = m |r|^2 / 2                           the pair's orbital moment (reduced mass m/2)

An exchange dL (perpendicular to r) moves the impulse J = dL x r / |r|^2 onto
p and -J onto n, and takes dL / 2 from each spin:

    v_p += J / m,  v_n -= J / m,  L_p -= dL / 2,  L_n -= dL / 2

Momentum: m dv_p + m dv_n = 0. Angular momentum about any point: the orbital
part changes by x_p x J - x_n x J = r x J = dL, the spins by -dL: the sum is
unchanged exactly (and to round-off in floating point: each pair's terms are
formed bit-identically, with opposite signs, from both ends). Energy: with
E = sum (1/2 m |v|^2 + 1/2 |L|^2 / I) the exchange changes the pair's energy by

    dE(dL) = -dL . (wbar - Omega_pn) + |dL|^2 (1 / (2 I_pair) + 1 / (4 I))

a convex quadratic, lowest at dL* = (wbar - Omega_pn) / (1/I_pair + 1/(2 I))
(the pair then turns with its spin: Omega_pn = wbar), where dE = -1/2 dL* .
(wbar - Omega_pn) <= 0. Pair beta_pn dL* with beta_pn = gain w_pn / max(W_p,
W_n), w the (1 - r^2/h^2)^3 weight and W_p = sum_n w_pn: every particle's
betas then sum to at most gain <= 1, and because each particle's energy is
convex in its (v, L), Jensen's inequality bounds the simultaneous update of
all pairs by the betas' weighted sum of single-pair relaxations, each <= 0:

    E_after <= E_before + sum_pairs beta_pn dE(dL*_pn) <= E_before

for every gain in [0, 1], every inertia I > 0 and every dt. A flow turning
with its particles' own omega exchanges nothing.

The kernels write each particle's own row (the pair terms seen from p), so
they run in parallel and give the same result for any thread count.
"""

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels.angular import support_weight

#: Pairs closer than this (m^2) are skipped: their lever arm is zero.
_MIN_R2 = 1e-24


@njit_parallel
def weight_sums(x, offsets, neighbours, h, w_out):
    """W_p = sum over the neighbours n != p within h of (1 - r^2/h^2)^3 (dimensionless).

    x : (n, 3) float64, m; offsets (n+1,), neighbours (nnz,) int64: CSR
    neighbour lists within h (self included or not); h : m; w_out : (n,) float64.
    """
    h2 = h * h
    for p in prange(x.shape[0]):
        total = 0.0
        for k in range(offsets[p], offsets[p + 1]):
            q = neighbours[k]
            rx = x[p, 0] - x[q, 0]
            ry = x[p, 1] - x[q, 1]
            rz = x[p, 2] - x[q, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if q == p or r2 <= _MIN_R2:
                continue
            total += support_weight(r2, h2)
        w_out[p] = total


@njit_parallel
def spin_orbit_exchange(x, v, L, mass, inertia, offsets, neighbours, h, gain, wsum, planar,
                        dv_out, dL_out):
    """Velocity and spin changes of the pair exchange of the module docstring.

    x, v : (n, 3) float64, m and m/s; L : (n, 3) float64, kg m^2/s; mass : kg
    (one particle); inertia : kg m^2 (I of one particle, omega = L / I);
    offsets, neighbours : CSR neighbour lists within h, symmetric; h : m;
    gain : in [0, 1], the fraction of each pair's full relaxation taken this
    substep (before the 1 / max(W_p, W_n) share); wsum : (n,) float64 from
    :func:`weight_sums`; planar : exchange about z only (a 2D slab, where v_z = 0);
    dv_out : (n, 3) float64, m/s; dL_out : (n, 3) float64, kg m^2/s.
    """
    h2 = h * h
    for p in prange(x.shape[0]):
        ax = 0.0
        ay = 0.0
        az = 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for k in range(offsets[p], offsets[p + 1]):
            q = neighbours[k]
            rx = x[p, 0] - x[q, 0]
            ry = x[p, 1] - x[q, 1]
            rz = x[p, 2] - x[q, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if q == p or r2 <= _MIN_R2 or r2 >= h2:
                continue
            share = max(wsum[p], wsum[q])
            beta = gain * support_weight(r2, h2) / share
            ux = v[p, 0] - v[q, 0]
            uy = v[p, 1] - v[q, 1]
            uz = v[p, 2] - v[q, 2]
            # Eq. (14): the pair's orbital rotation r x u / |r|^2
            ox = (ry * uz - rz * uy) / r2
            oy = (rz * ux - rx * uz) / r2
            oz = (rx * uy - ry * ux) / r2
            # mean spin angular momentum of the pair (L_p + L_n) / 2 = I wbar, its part
            # perpendicular to r (a pair force cannot change the spin about r)
            bx = 0.5 * (L[p, 0] + L[q, 0])
            by = 0.5 * (L[p, 1] + L[q, 1])
            bz = 0.5 * (L[p, 2] + L[q, 2])
            if planar:
                bx = 0.0
                by = 0.0
            along = (bx * rx + by * ry + bz * rz) / r2
            bx -= along * rx
            by -= along * ry
            bz -= along * rz
            # dL* = (wbar - Omega) c, c = 2 I I_pair / (2 I + I_pair); c wbar written with
            # I wbar so that a small I loses no precision
            pair = 0.5 * mass * r2
            c = 2.0 * inertia * pair / (2.0 * inertia + pair)
            spin = 2.0 * pair / (2.0 * inertia + pair)
            dlx = beta * (spin * bx - c * ox)
            dly = beta * (spin * by - c * oy)
            dlz = beta * (spin * bz - c * oz)
            # the impulse on p, J = dL x r / |r|^2 (on n: -J)
            ax += (dly * rz - dlz * ry) / r2
            ay += (dlz * rx - dlx * rz) / r2
            az += (dlx * ry - dly * rx) / r2
            sx += dlx
            sy += dly
            sz += dlz
        inv_m = 1.0 / mass
        dv_out[p, 0] = ax * inv_m
        dv_out[p, 1] = ay * inv_m
        dv_out[p, 2] = az * inv_m
        dL_out[p, 0] = -0.5 * sx
        dL_out[p, 1] = -0.5 * sy
        dL_out[p, 2] = -0.5 * sz
