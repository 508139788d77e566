"""Preconditioned conjugate gradient pieces for the compact pressure system.

The matrix is the one built by :func:`foamfx.kernels.pressure.build_fluid_system`:
``(A p)_c = diag_c p_c - sum over fluid neighbours m of p_m`` with ``nbr`` (n, 6)
int32 (-1 = no unknown) and ``diag`` (n,) float64. Vectors are (n,) float64.

Preconditioners:

- MIC(0), modified incomplete Cholesky with zero fill (Bridson, "Fluid
  Simulation for Computer Graphics", ch. 5): ``M = (F + E) E^-1 (F + E)^T``
  with E diagonal. We store ``inv_e = 1 / E`` (that is ``precon**2`` in the
  book's notation), which lets both triangular sweeps read one array:
  forward ``y_c = inv_e_c (r_c + sum_{lower m} y_m)``, backward
  ``z_c = y_c + inv_e_c sum_{upper m} z_m``. Serial (each cell needs its
  lower / upper neighbours' results).
- Jacobi: ``z = r / diag``, parallel, fused with the residual update.

Everything that is a reduction is deterministic: parallel loops reduce per
block of ``REDUCTION_BLOCK`` unknowns and the block results are added in order;
serial sweeps add in their (fixed) sweep order.
"""

import numpy as np

from foamfx.core.jit import REDUCTION_BLOCK, njit, njit_parallel, prange


@njit
def mic0_factor(nbr, diag, tuning, safety, inv_e_out):
    """MIC(0) factor ``inv_e_out`` (n,) float64 (serial, ascending compact index).

    tuning : modification weight tau (0.97), safety : sigma (0.25): when the
    modified pivot drops below ``safety * diag`` the plain diagonal is used.
    """
    n = diag.shape[0]
    for c in range(n):
        e = diag[c]
        for axis in range(3):
            m = nbr[c, 2 * axis]
            if m >= 0:
                im = inv_e_out[m]
                # Fill that IC(0) drops: m's upper neighbours along the other two axes.
                fill = 0.0
                for other in range(3):
                    if other != axis and nbr[m, 2 * other + 1] >= 0:
                        fill += 1.0
                e -= im * (1.0 + tuning * fill)
        if e < safety * diag[c]:
            e = diag[c]
        inv_e_out[c] = 1.0 / e if e > 0.0 else 0.0


@njit
def mic0_forward_update(nbr, inv_e, alpha, a_s, r, y):
    """``r -= alpha * a_s`` then the forward sweep ``y = (F + E)^-1 r`` scaled (serial).

    Returns max |r| after the update. y : (n,) float64, written.
    """
    rmax = 0.0
    for c in range(r.shape[0]):
        rc = r[c] - alpha * a_s[c]
        r[c] = rc
        if abs(rc) > rmax:
            rmax = abs(rc)
        t = rc
        m = nbr[c, 0]
        if m >= 0:
            t += y[m]
        m = nbr[c, 2]
        if m >= 0:
            t += y[m]
        m = nbr[c, 4]
        if m >= 0:
            t += y[m]
        y[c] = t * inv_e[c]
    return rmax


@njit
def mic0_backward_dot(nbr, inv_e, r, z):
    """Backward sweep in place (z holds y on entry, M^-1 r on exit); returns z . r (serial)."""
    dot = 0.0
    for c in range(r.shape[0] - 1, -1, -1):
        t = 0.0
        m = nbr[c, 1]
        if m >= 0:
            t += z[m]
        m = nbr[c, 3]
        if m >= 0:
            t += z[m]
        m = nbr[c, 5]
        if m >= 0:
            t += z[m]
        zc = z[c] + inv_e[c] * t
        z[c] = zc
        dot += zc * r[c]
    return dot


@njit_parallel
def jacobi_update(inv_diag, alpha, a_s, r, z):
    """``r -= alpha * a_s``, ``z = inv_diag * r``; returns (max |r|, z . r), blocked."""
    n = r.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    pmax = np.zeros(nblock)
    pdot = np.zeros(nblock)
    for b in prange(nblock):
        m = 0.0
        d = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            rc = r[c] - alpha * a_s[c]
            r[c] = rc
            zc = rc * inv_diag[c]
            z[c] = zc
            if abs(rc) > m:
                m = abs(rc)
            d += zc * rc
        pmax[b] = m
        pdot[b] = d
    rmax = 0.0
    dot = 0.0
    for b in range(nblock):
        if pmax[b] > rmax:
            rmax = pmax[b]
        dot += pdot[b]
    return rmax, dot


@njit_parallel
def matvec_dot(nbr, diag, s, a_s):
    """``a_s = A s``; returns s . a_s (blocked)."""
    n = s.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.zeros(nblock)
    for b in prange(nblock):
        acc = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            t = diag[c] * s[c]
            for d in range(6):
                m = nbr[c, d]
                if m >= 0:
                    t -= s[m]
            a_s[c] = t
            acc += s[c] * t
        partial[b] = acc
    total = 0.0
    for b in range(nblock):
        total += partial[b]
    return total


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def residual(nbr, diag, x, b, r):
    """``r = b - A x``; returns max |r|."""
    n = x.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    pmax = np.zeros(nblock)
    for blk in prange(nblock):
        m = 0.0
        for c in range(blk * REDUCTION_BLOCK, min(n, (blk + 1) * REDUCTION_BLOCK)):
            t = b[c] - diag[c] * x[c]
            for d in range(6):
                q = nbr[c, d]
                if q >= 0:
                    t += x[q]
            r[c] = t
            if abs(t) > m:
                m = abs(t)
        pmax[blk] = m
    rmax = 0.0
    for blk in range(nblock):
        if pmax[blk] > rmax:
            rmax = pmax[blk]
    return rmax


@njit_parallel
def jacobi_apply_dot(inv_diag, r, z):
    """``z = inv_diag * r``; returns z . r (blocked)."""
    n = r.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.zeros(nblock)
    for b in prange(nblock):
        d = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            zc = inv_diag[c] * r[c]
            z[c] = zc
            d += zc * r[c]
        partial[b] = d
    total = 0.0
    for b in range(nblock):
        total += partial[b]
    return total


@njit
def mic0_apply_dot(nbr, inv_e, r, z):
    """``z = M^-1 r`` with the MIC(0) factor (both sweeps, serial); returns z . r."""
    mic0_forward_update(nbr, inv_e, 0.0, r, r, z)
    return mic0_backward_dot(nbr, inv_e, r, z)


@njit_parallel
def step_and_update_search(alpha, beta, z, s, x):
    """``x += alpha * s`` then ``s = z + beta * s`` (fused, elementwise parallel)."""
    for c in prange(s.shape[0]):
        sc = s[c]
        x[c] += alpha * sc
        s[c] = z[c] + beta * sc


@njit_parallel
def axpy(alpha, s, x):
    """``x += alpha * s``."""
    for c in prange(s.shape[0]):
        x[c] += alpha * s[c]


# -- face-weighted system (solver.pressure.face_density = "particles") ---------------------------
# The same 7-point graph as above, each face with its own coefficient beta (coef[c, d], the
# diagonal their sum), so the unit-coefficient kernels above stay as fast as they are.

@njit_parallel
def weighted_matvec_dot(nbr, coef, diag, s, a_s):
    """``a_s = A s`` with off-diagonals ``-coef[c, d]``; returns s . a_s (blocked)."""
    n = s.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.zeros(nblock)
    for b in prange(nblock):
        acc = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            t = diag[c] * s[c]
            for d in range(6):
                m = nbr[c, d]
                if m >= 0:
                    t -= coef[c, d] * s[m]
            a_s[c] = t
            acc += s[c] * t
        partial[b] = acc
    total = 0.0
    for b in range(nblock):
        total += partial[b]
    return total


@njit_parallel
def weighted_residual(nbr, coef, diag, x, b, r):
    """``r = b - A x`` with off-diagonals ``-coef[c, d]``; returns max |r|."""
    n = x.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    pmax = np.zeros(nblock)
    for blk in prange(nblock):
        m = 0.0
        for c in range(blk * REDUCTION_BLOCK, min(n, (blk + 1) * REDUCTION_BLOCK)):
            t = b[c] - diag[c] * x[c]
            for d in range(6):
                q = nbr[c, d]
                if q >= 0:
                    t += coef[c, d] * x[q]
            r[c] = t
            if abs(t) > m:
                m = abs(t)
        pmax[blk] = m
    rmax = 0.0
    for blk in range(nblock):
        if pmax[blk] > rmax:
            rmax = pmax[blk]
    return rmax


# -- pieces for a preconditioner applied outside the update (multigrid) --------------------------

@njit_parallel
def residual_update(alpha, a_s, r):
    """``r -= alpha * a_s``; returns max |r| (blocked)."""
    n = r.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    pmax = np.zeros(nblock)
    for b in prange(nblock):
        m = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            rc = r[c] - alpha * a_s[c]
            r[c] = rc
            if abs(rc) > m:
                m = abs(rc)
        pmax[b] = m
    rmax = 0.0
    for b in range(nblock):
        if pmax[b] > rmax:
            rmax = pmax[b]
    return rmax


@njit_parallel
def dot(a, b):
    """a . b (blocked, deterministic)."""
    n = a.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.zeros(nblock)
    for blk in prange(nblock):
        acc = 0.0
        for c in range(blk * REDUCTION_BLOCK, min(n, (blk + 1) * REDUCTION_BLOCK)):
            acc += a[c] * b[c]
        partial[blk] = acc
    total = 0.0
    for blk in range(nblock):
        total += partial[blk]
    return total
