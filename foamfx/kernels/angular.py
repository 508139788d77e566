"""Per-water-particle angular momentum and angular velocity (paper §3.2.1, Eqs. 11-13).

Kernels, plus the thin driver :func:`torque_exact` that allocates and calls
them in order. Units: positions m, velocities m/s, forces N,
torque N m, angular momentum kg m^2/s, angular velocity rad/s.

Eq. (11), the torque on water particle p from the forces on its neighbours::

    tau_p = sum_n ((x_n - x_p) x f_n) W(p, n),    sum_n W(p, n) = 1

The lever arm runs from p to the neighbour where the force acts, the torque
*about p*. The paper prints it as (x_p - x_n); with that sign a neighbourhood
spun up counter-clockwise gives L pointing against its rotation, opposite to
the APIC source and to the swirl foam should follow, so foamfx uses the
torque-about-p sign (docs/angular_momentum.md, "Sign convention").

Forces are measured relative to their neighbourhood mean. What foamfx sums is

    tau_p = sum_n W(p, n) (x_n - x_p) x (f_n - fbar_p),   fbar_p = sum_n W(p, n) f_n
          = sum_n W (x_n - x_p) x f_n  -  rbar_p x fbar_p,  rbar_p = sum_n W (x_n - x_p)

For a full, symmetric neighbourhood rbar_p = 0 and this is Eq. (11) exactly.
Where the neighbourhood is one-sided (free surface, walls) Eq. (11) alone turns
any locally uniform force -- the pressure holding still water up, a sheet
accelerating as a whole -- into torque that grows without end; the second term
removes exactly that part, so only differences in force across a
neighbourhood (shear, swirl) spin it up.

W is Shepard-normalised over the neighbourhood, which includes p itself (it
adds weight but no torque). Two kernels W:

- ``exact``: w(r) = (1 - (r/h)^2)^3 for r < h, summed over neighbours found
  with :mod:`foamfx.kernels.hashgrid`.
- ``grid``: a product kernel of tent weights through a lattice of spacing
  h/2, factored through the lattice nodes: O(n), in
  :mod:`foamfx.kernels.angular_grid`.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange
from foamfx.core.errors import NumericalError
from foamfx.kernels import hashgrid
from foamfx.kernels.particles import scratch  # noqa: F401  (re-exported: angular.scratch)

#: Weight-sum floor below which a particle gets zero torque (cannot happen
#: with the particle itself in its neighbourhood; guards degenerate input).
_TINY = 1e-300


# -- force -------------------------------------------------------------------


@njit_parallel
def substep_force(v_before, v_after, dv_ext, mass, dt, f_out):
    """Force on each particle in one substep, body forces excluded.

    f = m (v_after - v_before - dv_ext) / dt.

    v_before, v_after : (n, 3) float64, m/s, velocity at the start / end of the substep;
    dv_ext : (n, 3) or (1, 3) float64, m/s, velocity change from body forces
    (gravity, force fields; one row = the same for every particle);
    mass : kg; dt : s; f_out : (n, 3) float64, N.
    """
    stride = 1 if dv_ext.shape[0] > 1 else 0
    scale = mass / dt
    for p in prange(v_before.shape[0]):
        e = p * stride
        for a in range(3):
            f_out[p, a] = scale * (v_after[p, a] - v_before[p, a] - dv_ext[e, a])


# -- exact kernel --------------------------------------------------------------


@njit_inline
def support_weight(r2, h2):
    """Unnormalised weight w = (1 - r^2/h^2)^3 for r < h, else 0 (dimensionless)."""
    if r2 >= h2:
        return 0.0
    u = 1.0 - r2 / h2
    return u * u * u


@njit_parallel
def torque_exact_kernel(x, f, h, rings, cell_start, order, points_sorted, origin, inv_cell,
                        dims, table_size, tau_out):
    """Eq. (11) by direct neighbour sum with the normalised ``support_weight``.

    x : (n, 3) float64, m (the points the grid was built from); f : (n, 3) float64, N; h : support radius, m;
    the grid arrays from ``hashgrid.build(x, h).kernel_args()``;
    tau_out : (n, 3) float64, N m.
    """
    n = x.shape[0]
    h2 = h * h
    side = 2 * rings + 1
    nblocks = (n + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for j in range(b * hashgrid.QUERY_BLOCK, min(n, (b + 1) * hashgrid.QUERY_BLOCK)):
            p = order[j]  # visit the particles in cell order: neighbours stay in cache
            px, py, pz = points_sorted[j, 0], points_sorted[j, 1], points_sorted[j, 2]
            nk = hashgrid.stencil_keys(px, py, pz, origin, inv_cell, dims, table_size, rings,
                                       keys)
            wsum = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
            crx = 0.0
            cry = 0.0
            crz = 0.0
            mfx = 0.0
            mfy = 0.0
            mfz = 0.0
            for m in range(nk):
                key = keys[m]
                for s in range(cell_start[key], cell_start[key + 1]):
                    rx = points_sorted[s, 0] - px  # lever arm x_n - x_p (module doc)
                    ry = points_sorted[s, 1] - py
                    rz = points_sorted[s, 2] - pz
                    w = support_weight(rx * rx + ry * ry + rz * rz, h2)
                    if w == 0.0:
                        continue
                    q = order[s]
                    fx, fy, fz = f[q, 0], f[q, 1], f[q, 2]
                    wsum += w
                    tx += w * (ry * fz - rz * fy)
                    ty += w * (rz * fx - rx * fz)
                    tz += w * (rx * fy - ry * fx)
                    crx += w * rx
                    cry += w * ry
                    crz += w * rz
                    mfx += w * fx
                    mfy += w * fy
                    mfz += w * fz
            inv = 1.0 / wsum if wsum > _TINY else 0.0
            # minus (mean lever arm) x (mean force): a locally uniform force adds no torque
            crx *= inv
            cry *= inv
            crz *= inv
            mfx *= inv
            mfy *= inv
            mfz *= inv
            tau_out[p, 0] = tx * inv - (cry * mfz - crz * mfy)
            tau_out[p, 1] = ty * inv - (crz * mfx - crx * mfz)
            tau_out[p, 2] = tz * inv - (crx * mfy - cry * mfx)


def torque_exact(x, f, h, out=None):
    """Eq. (11) with the smooth compact kernel; returns tau (n, 3) float64, N m.

    x : (n, 3) float64, m; f : (n, 3) float64, N; h : support radius, m.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.ascontiguousarray(f, dtype=np.float64)
    out = np.empty_like(x) if out is None else out
    if x.shape[0]:
        bad = x.shape[0] - int(np.isfinite(x).all(axis=1).sum())
        if bad:
            raise NumericalError(
                f"angular momentum: {bad} of {x.shape[0]} particle positions are NaN or Inf")
        grid = hashgrid.build(x, h)
        torque_exact_kernel(x, f, float(h), grid.rings(h), *grid.kernel_args(), out)
    return out


# -- Eqs. (12)-(13), APIC, feedback --------------------------------------------


@njit_parallel
def integrate(L, tau, dt, damping):
    """Eq. (12), then optional damping: L <- (L + tau dt) exp(-damping dt), in place.

    L : (n, 3) float64, kg m^2/s; tau : (n, 3) float64, N m; dt : s;
    damping : 1/s (0 = the paper). Returns the number of particles whose L is
    not finite afterwards.
    """
    decay = math.exp(-damping * dt)
    bad = 0
    for p in prange(L.shape[0]):
        ok = True
        for a in range(3):
            v = (L[p, a] + tau[p, a] * dt) * decay
            L[p, a] = v
            if not math.isfinite(v):
                ok = False
        if not ok:
            bad += 1
    return bad


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def angular_velocity(L, inertia, omega_out):
    """Eq. (13): omega = L / I (rad/s) with the scalar inertia I (kg m^2) of one particle."""
    inv = 1.0 / inertia
    for p in prange(L.shape[0]):
        for a in range(3):
            omega_out[p, a] = L[p, a] * inv


@njit_parallel
def omega_from_affine(C, omega_out):
    """Angular velocity of APIC's affine matrix: the axial vector of skew(C).

    C : (n, 3, 3) float32 or float64, 1/s, C[a, b] = d v_a / d x_b;
    omega_out : (n, 3) float64, rad/s = 1/2 (C21 - C12, C02 - C20, C10 - C01).
    A rigid rotation v = Omega x x has C = [Omega]_x and gives omega = Omega.
    """
    for p in prange(C.shape[0]):
        omega_out[p, 0] = 0.5 * (C[p, 2, 1] - C[p, 1, 2])
        omega_out[p, 1] = 0.5 * (C[p, 0, 2] - C[p, 2, 0])
        omega_out[p, 2] = 0.5 * (C[p, 1, 0] - C[p, 0, 1])
