"""Geometric multigrid V-cycle used as the pressure CG's preconditioner.

The fine level is the compact system of :mod:`foamfx.kernels.pressure` (FLUID
unknowns in C order, ``nbr`` (n, 6) int32, ``diag`` (n,) float64 with the
ghost-fluid ``1/theta`` terms). Every coarser level is a dense cell grid, each
axis halved (an axis of one cell, a 2D slab's z, is kept), with its own cell
types: a coarse cell is FLUID when any of its children is FLUID, else AIR when
any child is AIR (the free surface: Dirichlet, value 0), else SOLID (Neumann,
as are the domain walls). The coarse matrix is the plain 7-point Laplacian
rediscretised there: ``diag`` = FLUID + AIR neighbours, off-diagonals -1.

Transfers (cell-centred, as McAdams et al. 2010): prolongation ``P`` is
trilinear along each coarsened axis (weights 3/4 and 1/4 from the two nearest
coarse centres; at the domain edge all weight goes to the nearest), reading 0
from coarse cells that are not FLUID. Restriction is ``R = P^T / 2``: with
unscaled Laplacians on both levels (``h^2 L`` fine, ``H^2 L = 4 h^2 L``
coarse) that makes the coarse correction the Galerkin one's size.

Smoother: damped Jacobi (weight ``omega``), the same number of sweeps before
and after the coarse correction, from a zero start; the coarsest level gets a
fixed number of Jacobi sweeps. Every piece is a fixed linear map and the
cycle is symmetric, so it is a symmetric positive definite preconditioner for
CG. Every kernel writes one element per iteration (no reductions), so the
result does not depend on the thread count.

Dense vectors of every level hold 0 in non-FLUID cells; the kernels rely on
it (a neighbour's value is read without looking at its type).
"""

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange
from foamfx.core.grid import AIR, FLUID

#: Coarsen while the largest coarsened axis has more cells than this.
COARSEST_CELLS = 4
#: Levels with at most this many cells run serial kernels (thread wake-up costs more there).
SERIAL_CELLS = 20_000


def axis_tables(n_fine, n_coarse):
    """One axis of P and R as tables (numpy, built once per hierarchy).

    Prolongation: fine index f reads coarse ``p_index[f, 0:2]`` with weights
    ``p_weight[f, 0:2]`` (3/4 and 1/4; 1 and 0 at the domain edge or along an axis
    that is not coarsened). Restriction, its transpose: coarse c gathers fine
    ``r_start[c] + q`` with weight ``r_weight[c, q]``, q < 4 (0 past the grid).
    """
    p_index = np.zeros((n_fine, 2), dtype=np.int64)
    p_weight = np.zeros((n_fine, 2))
    for f in range(n_fine):
        if n_coarse == n_fine:  # axis of one cell: identity
            p_index[f] = f
            p_weight[f] = (1.0, 0.0)
            continue
        c0 = f >> 1
        c1 = c0 - 1 if f % 2 == 0 else c0 + 1
        if 0 <= c1 < n_coarse:
            p_index[f] = (c0, c1)
            p_weight[f] = (0.75, 0.25)
        else:
            p_index[f] = (c0, c0)
            p_weight[f] = (1.0, 0.0)
    r_start = np.zeros(n_coarse, dtype=np.int64)
    r_weight = np.zeros((n_coarse, 4))
    for c in range(n_coarse):
        start = c if n_coarse == n_fine else 2 * c - 1
        r_start[c] = max(start, 0)
    for f in range(n_fine):
        for q in range(2):
            c = p_index[f, q]
            r_weight[c, f - r_start[c]] += p_weight[f, q]
    return p_index, p_weight, r_start, r_weight


@njit_parallel
def coarsen_types(fine_type, coarse_type):
    """Cell types of the next level: FLUID if any child is, else AIR if any child is, else SOLID.

    fine_type : (nx, ny, nz) int8; coarse_type : (cx, cy, cz) int8, written,
    cx = (nx + 1) // 2 where nx > 1 (an axis of one cell is kept).
    """
    nx, ny, nz = fine_type.shape
    cx, cy, cz = coarse_type.shape
    sx = 2 if nx > 1 else 1
    sy = 2 if ny > 1 else 1
    sz = 2 if nz > 1 else 1
    for I in prange(cx):
        for J in range(cy):
            for K in range(cz):
                fluid = False
                air = False
                for i in range(sx * I, min(sx * I + sx, nx)):
                    for j in range(sy * J, min(sy * J + sy, ny)):
                        for k in range(sz * K, min(sz * K + sz, nz)):
                            t = fine_type[i, j, k]
                            if t == FLUID:
                                fluid = True
                            elif t == AIR:
                                air = True
                coarse_type[I, J, K] = FLUID if fluid else (AIR if air else 2)


@njit_parallel
def coarse_inverse_diagonal(cell_type, inv_diag):
    """1 / (FLUID + AIR neighbours) of every FLUID cell of a coarse level, 0 elsewhere."""
    nx, ny, nz = cell_type.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if cell_type[i, j, k] != FLUID:
                    inv_diag[i, j, k] = 0.0
                    continue
                d = 0
                if i > 0 and cell_type[i - 1, j, k] != 2:
                    d += 1
                if i < nx - 1 and cell_type[i + 1, j, k] != 2:
                    d += 1
                if j > 0 and cell_type[i, j - 1, k] != 2:
                    d += 1
                if j < ny - 1 and cell_type[i, j + 1, k] != 2:
                    d += 1
                if k > 0 and cell_type[i, j, k - 1] != 2:
                    d += 1
                if k < nz - 1 and cell_type[i, j, k + 1] != 2:
                    d += 1
                inv_diag[i, j, k] = 1.0 / d if d > 0 else 0.0


# -- fine (compact) level -----------------------------------------------------------------------

@njit_parallel
def compact_jacobi_first(inv_diag, omega, r, x):
    """First sweep from x = 0: ``x = omega r / diag``; all (n,) float64."""
    for c in prange(r.shape[0]):
        x[c] = omega * inv_diag[c] * r[c]


@njit_parallel
def compact_jacobi(nbr, diag, inv_diag, omega, r, x, x_out):
    """One damped Jacobi sweep ``x_out = x + omega (r - A x) / diag`` on the compact system."""
    for c in prange(r.shape[0]):
        xc = x[c]
        t = r[c] - diag[c] * xc
        for d in range(6):
            m = nbr[c, d]
            if m >= 0:
                t += x[m]
        x_out[c] = xc + omega * inv_diag[c] * t


@njit_parallel
def scatter_residual(nbr, diag, x, r, cells, out):
    """``out.flat[cells[c]] = (r - A x)[c]`` on the compact system; out : (nx, ny, nz)
    float64 holding 0 in every other cell (set once per solve)."""
    flat = out.ravel()
    for c in prange(r.shape[0]):
        t = r[c] - diag[c] * x[c]
        for d in range(6):
            m = nbr[c, d]
            if m >= 0:
                t += x[m]
        flat[cells[c]] = t


@njit_parallel
def prolong_add_compact(coarse_x, tx, ty, tz, wx, wy, wz, cells, offsets, x):
    """``x += P coarse_x`` on the compact fine level; t*, w* : :func:`axis_tables`'
    p_index, p_weight per axis; cells : (n,) int32 flat indices; offsets : (nx + 1,)
    int64, first unknown of every x-slab (:func:`foamfx.kernels.pressure.fluid_offsets`)."""
    ny = ty.shape[0]
    nz = tz.shape[0]
    for i in prange(offsets.shape[0] - 1):
        base = i * ny * nz
        for c in range(offsets[i], offsets[i + 1]):
            rest = cells[c] - base
            j = rest // nz
            k = rest - j * nz
            x[c] += _prolong_value(coarse_x, tx, ty, tz, wx, wy, wz, i, j, k)


# -- coarse (dense) levels ----------------------------------------------------------------------

@njit_inline
def _dense_ax(x, i, j, k, nx, ny, nz):
    """Sum of the six neighbours' values (0 outside the grid and outside FLUID)."""
    s = 0.0
    if i > 0:
        s += x[i - 1, j, k]
    if i < nx - 1:
        s += x[i + 1, j, k]
    if j > 0:
        s += x[i, j - 1, k]
    if j < ny - 1:
        s += x[i, j + 1, k]
    if k > 0:
        s += x[i, j, k - 1]
    if k < nz - 1:
        s += x[i, j, k + 1]
    return s


# Each dense kernel is one x-slab body (inlined) and two loops over it: a parallel one and,
# for the small levels where waking the threads costs more than the work, a serial one.

@njit_inline
def _jacobi_first_slab(i, inv_diag, omega, r, x):
    ny, nz = r.shape[1], r.shape[2]
    for j in range(ny):
        for k in range(nz):
            x[i, j, k] = omega * inv_diag[i, j, k] * r[i, j, k]


@njit_inline
def _jacobi_slab(i, inv_diag, omega, r, x, x_out):
    nx, ny, nz = r.shape
    for j in range(ny):
        for k in range(nz):
            inv = inv_diag[i, j, k]
            if inv == 0.0:
                x_out[i, j, k] = 0.0
                continue
            xc = x[i, j, k]
            t = r[i, j, k] - xc / inv + _dense_ax(x, i, j, k, nx, ny, nz)
            x_out[i, j, k] = xc + omega * inv * t


@njit_inline
def _restrict_slab(I, fine, rsx, rsy, rsz, rwx, rwy, rwz, coarse_type, coarse_r):
    nx, ny, nz = fine.shape
    cy, cz = coarse_r.shape[1], coarse_r.shape[2]
    i_start = rsx[I]
    for J in range(cy):
        j_start = rsy[J]
        for K in range(cz):
            if coarse_type[I, J, K] != FLUID:
                coarse_r[I, J, K] = 0.0
                continue
            k_start = rsz[K]
            acc = 0.0
            for qi in range(min(4, nx - i_start)):
                wi = rwx[I, qi]
                if wi == 0.0:
                    continue
                for qj in range(min(4, ny - j_start)):
                    wj = rwy[J, qj]
                    if wj == 0.0:
                        continue
                    row = 0.0
                    for qk in range(min(4, nz - k_start)):
                        row += rwz[K, qk] * fine[i_start + qi, j_start + qj, k_start + qk]
                    acc += wi * wj * row
            coarse_r[I, J, K] = 0.5 * acc


@njit_inline
def _prolong_value(coarse_x, tx, ty, tz, wx, wy, wz, i, j, k):
    i0, i1, j0, j1, k0, k1 = tx[i, 0], tx[i, 1], ty[j, 0], ty[j, 1], tz[k, 0], tz[k, 1]
    wi0, wi1, wj0, wj1, wk0, wk1 = wx[i, 0], wx[i, 1], wy[j, 0], wy[j, 1], wz[k, 0], wz[k, 1]
    return (wi0 * (wj0 * (wk0 * coarse_x[i0, j0, k0] + wk1 * coarse_x[i0, j0, k1])
                   + wj1 * (wk0 * coarse_x[i0, j1, k0] + wk1 * coarse_x[i0, j1, k1]))
            + wi1 * (wj0 * (wk0 * coarse_x[i1, j0, k0] + wk1 * coarse_x[i1, j0, k1])
                     + wj1 * (wk0 * coarse_x[i1, j1, k0] + wk1 * coarse_x[i1, j1, k1])))


@njit_inline
def _prolong_slab(i, coarse_x, tx, ty, tz, wx, wy, wz, inv_diag, x):
    ny, nz = x.shape[1], x.shape[2]
    for j in range(ny):
        for k in range(nz):
            if inv_diag[i, j, k] != 0.0:
                x[i, j, k] += _prolong_value(coarse_x, tx, ty, tz, wx, wy, wz, i, j, k)


@njit_inline
def _residual_slab(i, inv_diag, r, x, out):
    nx, ny, nz = r.shape
    for j in range(ny):
        for k in range(nz):
            inv = inv_diag[i, j, k]
            if inv == 0.0:
                out[i, j, k] = 0.0
            else:
                out[i, j, k] = r[i, j, k] - x[i, j, k] / inv + _dense_ax(x, i, j, k, nx, ny, nz)


@njit_parallel
def dense_jacobi_first(inv_diag, omega, r, x):
    """x = omega r / diag on a coarse level (0 outside FLUID, where inv_diag is 0)."""
    for i in prange(r.shape[0]):
        _jacobi_first_slab(i, inv_diag, omega, r, x)


@njit
def dense_jacobi_first_serial(inv_diag, omega, r, x):
    """:func:`dense_jacobi_first`, serial."""
    for i in range(r.shape[0]):
        _jacobi_first_slab(i, inv_diag, omega, r, x)


@njit_parallel
def dense_jacobi(inv_diag, omega, r, x, x_out):
    """One damped Jacobi sweep on a coarse level: ``x_out = x + omega (r - A x) / diag``."""
    for i in prange(r.shape[0]):
        _jacobi_slab(i, inv_diag, omega, r, x, x_out)


@njit
def dense_jacobi_serial(inv_diag, omega, r, x, x_out, sweeps):
    """``sweeps`` (even) sweeps of :func:`dense_jacobi`, serial, x -> x_out -> x ...; the
    result is in x."""
    for s in range(sweeps):
        if s % 2 == 0:
            for i in range(r.shape[0]):
                _jacobi_slab(i, inv_diag, omega, r, x, x_out)
        else:
            for i in range(r.shape[0]):
                _jacobi_slab(i, inv_diag, omega, r, x_out, x)


@njit_parallel
def restrict(fine, rsx, rsy, rsz, rwx, rwy, rwz, coarse_type, coarse_r):
    """``coarse_r = P^T fine / 2`` (0 outside FLUID); fine : a level's dense residual (0
    outside FLUID); rs*, rw* : :func:`axis_tables`' r_start, r_weight per axis."""
    for I in prange(coarse_r.shape[0]):
        _restrict_slab(I, fine, rsx, rsy, rsz, rwx, rwy, rwz, coarse_type, coarse_r)


@njit
def restrict_serial(fine, rsx, rsy, rsz, rwx, rwy, rwz, coarse_type, coarse_r):
    """:func:`restrict`, serial."""
    for I in range(coarse_r.shape[0]):
        _restrict_slab(I, fine, rsx, rsy, rsz, rwx, rwy, rwz, coarse_type, coarse_r)


@njit_parallel
def dense_residual(inv_diag, r, x, out):
    """``out = r - A x`` on a coarse level (0 outside FLUID)."""
    for i in prange(r.shape[0]):
        _residual_slab(i, inv_diag, r, x, out)


@njit
def dense_residual_serial(inv_diag, r, x, out):
    """:func:`dense_residual`, serial."""
    for i in range(r.shape[0]):
        _residual_slab(i, inv_diag, r, x, out)


@njit_parallel
def prolong_add_dense(coarse_x, tx, ty, tz, wx, wy, wz, inv_diag, x):
    """``x += P coarse_x`` on a coarse level (FLUID cells only, where inv_diag > 0)."""
    for i in prange(x.shape[0]):
        _prolong_slab(i, coarse_x, tx, ty, tz, wx, wy, wz, inv_diag, x)


@njit
def prolong_add_dense_serial(coarse_x, tx, ty, tz, wx, wy, wz, inv_diag, x):
    """:func:`prolong_add_dense`, serial."""
    for i in range(x.shape[0]):
        _prolong_slab(i, coarse_x, tx, ty, tz, wx, wy, wz, inv_diag, x)


def coarse_shape(shape):
    """The next level's shape: each axis of more than one cell halved (rounded up)."""
    return tuple((n + 1) // 2 if n > 1 else 1 for n in shape)


class Hierarchy:
    """The coarse levels' arrays for one fine grid shape, reused between solves.

    ``setup(cell_type)`` builds the levels' cell types and diagonals for this
    solve's cells; ``apply(...)`` runs one V-cycle ``z = M^-1 r``. Memory: one
    dense float64 residual of the fine grid plus about 1/7 of that per level
    below (four arrays at 1/8, 1/64, ...): 8 + 4.6 bytes per grid cell.
    """

    def __init__(self, shape, pre_sweeps=2, post_sweeps=2, coarsest_sweeps=30, omega=0.8):
        self.pre_sweeps = int(pre_sweeps)
        self.post_sweeps = int(post_sweeps)
        self.coarsest_sweeps = int(coarsest_sweeps)
        self.omega = float(omega)
        self.fine_residual = np.zeros(tuple(shape))

        self.levels = []
        s = tuple(shape)
        while max(s) > COARSEST_CELLS and any(n > 1 for n in s):
            c = coarse_shape(s)
            tables = [axis_tables(nf, nc) for nf, nc in zip(s, c)]
            self.levels.append({
                "type": np.empty(c, dtype=np.int8), "inv_diag": np.empty(c),
                "r": np.zeros(c), "x": np.zeros(c), "t": np.zeros(c),
                # prolongation from this level to the one above, and its transpose
                "prolong": tuple(t[0] for t in tables) + tuple(t[1] for t in tables),
                "restrict": tuple(t[2] for t in tables) + tuple(t[3] for t in tables),
            })
            s = c

    @property
    def nbytes(self):
        total = self.fine_residual.nbytes
        for lv in self.levels:
            total += sum(a.nbytes for k, a in lv.items() if k in ("type", "inv_diag", "r", "x", "t"))
        return total

    def setup(self, cell_type):
        """This solve's coarse cell types and diagonals (cell_type : the fine (nx, ny, nz) int8)."""
        self.fine_residual[...] = 0.0  # the fine residual is written in FLUID cells only
        fine = cell_type
        for lv in self.levels:
            coarsen_types(fine, lv["type"])
            coarse_inverse_diagonal(lv["type"], lv["inv_diag"])
            fine = lv["type"]

    def apply(self, nbr, diag, inv_diag, cells, offsets, r, z, tmp):
        """z = M^-1 r (one V-cycle from zero) on the compact system; all (n,) float64, tmp scratch.

        inv_diag : 1 / diag (0 where diag is 0); cells : (n,) int32 flat cell indices;
        offsets : (nx + 1,) int64 first unknown of every x-slab.
        """
        w = self.omega
        compact_jacobi_first(inv_diag, w, r, z)
        x, y = z, tmp
        for _ in range(self.pre_sweeps - 1):
            compact_jacobi(nbr, diag, inv_diag, w, r, x, y)
            x, y = y, x
        if self.levels:
            first = self.levels[0]
            scatter_residual(nbr, diag, x, r, cells, self.fine_residual)
            restrict(self.fine_residual, *first["restrict"], first["type"], first["r"])
            self._cycle(0)
            prolong_add_compact(first["x"], *first["prolong"], cells, offsets, x)
        for _ in range(self.post_sweeps):
            compact_jacobi(nbr, diag, inv_diag, w, r, x, y)
            x, y = y, x
        if x is not z:
            z[:] = x

    def _cycle(self, level):
        lv = self.levels[level]
        w = self.omega
        inv, r, x, t = lv["inv_diag"], lv["r"], lv["x"], lv["t"]
        small = r.size <= SERIAL_CELLS
        last = level == len(self.levels) - 1
        (dense_jacobi_first_serial if small else dense_jacobi_first)(inv, w, r, x)
        self._smooth(inv, r, x, t, (self.coarsest_sweeps if last else self.pre_sweeps) - 1, small)
        if last:
            return
        nxt = self.levels[level + 1]
        (dense_residual_serial if small else dense_residual)(inv, r, x, t)
        (restrict_serial if small else restrict)(t, *nxt["restrict"], nxt["type"], nxt["r"])
        self._cycle(level + 1)
        (prolong_add_dense_serial if small else prolong_add_dense)(nxt["x"], *nxt["prolong"], inv, x)
        self._smooth(inv, r, x, t, self.post_sweeps, small)

    def _smooth(self, inv, r, x, t, sweeps, small):
        """``sweeps`` Jacobi sweeps on a coarse level, x in and out, t scratch."""
        w = self.omega
        if small:
            dense_jacobi_serial(inv, w, r, x, t, 2 * (sweeps // 2))
            if sweeps % 2:
                dense_jacobi_serial(inv, w, r, x, t, 1)
                x[...] = t
            return
        for s in range(sweeps):
            if s % 2 == 0:
                dense_jacobi(inv, w, r, x, t)
            else:
                dense_jacobi(inv, w, r, t, x)
        if sweeps % 2:
            x[...] = t
