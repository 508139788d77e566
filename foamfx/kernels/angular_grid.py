"""The ``grid`` method of the water torque (paper Eq. 11): O(n) through a lattice.

The product kernel K(p, n) = sum_i N_i(x_p) N_i(x_n) of tent
(trilinear) weights N_i on an auxiliary lattice of spacing s = h/2 anchored
at a fixed point (the world origin, or the solver grid's lower corner); its
support is |dx|, |dy|, |dz| < h. The sum factors through the lattice nodes
i, exactly::

    sum_n W (x_n - x_p) x f_n = sum_i N_i(x_p) [M_i - (x_p - x_i) x F_i] / D_p
    fbar_p = sum_i N_i(x_p) F_i / D_p,   rbar_p = sum_i N_i(x_p) [R_i - (x_p - x_i) rho_i] / D_p
    F_i = sum_n N_i(x_n) f_n,  M_i = sum_n N_i(x_n) (x_n - x_i) x f_n,
    R_i = sum_n N_i(x_n) (x_n - x_i),  rho_i = sum_n N_i(x_n),  D_p = sum_i N_i(x_p) rho_i

Particles are taken in lattice-cell order: the FLIP solver keeps them
sorted by grid cell, and at the default support h = 2 dx its grid is the
lattice, so the stage reuses that order (:class:`CellSort`); otherwise
they are counting-sorted here. The node sums are taken over two-cell x
slabs in two parallel passes (even, odd slabs: slabs of one parity share
no node), and the per-particle gather writes each particle once, so the
result is bit-identical for any thread count. The force is formed inside
the node pass and L advanced inside the gather (:func:`integrate_presorted`).

Units as in :mod:`foamfx.kernels.angular`: positions m, velocities m/s,
forces N, torque N m, angular momentum kg m^2/s.
"""

import math
import time

import numba
import numpy as np

from foamfx.core.jit import njit, njit_parallel, prange
from foamfx.core.errors import NumericalError
from foamfx.kernels import hashgrid
from foamfx.kernels.angular import _TINY, scratch
from foamfx.kernels.particles import gather_rows

#: The grid method refuses a lattice larger than max(64 n, 2**27) cells
#: (memory: 64 bytes per cell).
MAX_CELLS_PER_PARTICLE = 64
MAX_CELLS = 1 << 27

#: Values per lattice node: F (3), M (3), rho (1), R (3).
NODE_VALUES = 10

#: Parallel loop iterations handed to a thread at a time (x slabs of the node
#: sums, (x, y) rows of the gather). Without it each thread gets one equal
#: share of the box, and the thread with the most water sets the time: 62 % of
#: the particles sit in one half of the 128^3 dam break after 10 frames. Which
#: thread takes an iteration does not change any result.
SCATTER_CHUNK = 1
GATHER_CHUNK = 16

#: The two passes are chains of multiply-adds; letting LLVM fuse them (one
#: rounding instead of two, nothing reordered) made them 10-15 % faster.
#: Results stay bit-identical across thread counts on one machine.
CONTRACT = {"contract"}


@njit_parallel
def lattice_bounds(x, origin, inv_s):
    """Smallest and largest lattice cell coordinates ``floor((x - origin) / s)`` of the particles.

    x : (n >= 1, 3) float64, m; origin : (3,) float64, m, the lattice anchor;
    inv_s : 1/m. Returns (lo (3,) int64, hi (3,) int64, the number of
    particles with a NaN or Inf coordinate; lo, hi are only meaningful when
    that is 0).
    """
    n = x.shape[0]
    lx, ly, lz = x[0, 0], x[0, 1], x[0, 2]
    hx, hy, hz = lx, ly, lz
    bad = 0
    for p in prange(n):
        if not (math.isfinite(x[p, 0]) and math.isfinite(x[p, 1]) and math.isfinite(x[p, 2])):
            bad += 1
        lx = min(lx, x[p, 0])
        ly = min(ly, x[p, 1])
        lz = min(lz, x[p, 2])
        hx = max(hx, x[p, 0])
        hy = max(hy, x[p, 1])
        hz = max(hz, x[p, 2])
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    lo[0] = hashgrid.cell_coord(lx, origin[0], inv_s)
    lo[1] = hashgrid.cell_coord(ly, origin[1], inv_s)
    lo[2] = hashgrid.cell_coord(lz, origin[2], inv_s)
    hi[0] = hashgrid.cell_coord(hx, origin[0], inv_s)
    hi[1] = hashgrid.cell_coord(hy, origin[1], inv_s)
    hi[2] = hashgrid.cell_coord(hz, origin[2], inv_s)
    return lo, hi, bad


@njit_parallel
def lattice_keys(x, origin, inv_s, lo, cdims, keys_out):
    """Linear index of each particle's lattice cell ``floor((x - origin) / s) - lo`` in ``cdims``.

    x : (n, 3) float64, m; origin : (3,) float64, m; lo, cdims : (3,) int64;
    keys_out : (n,) int64.
    """
    for p in prange(x.shape[0]):
        i = hashgrid.cell_coord(x[p, 0], origin[0], inv_s) - lo[0]
        j = hashgrid.cell_coord(x[p, 1], origin[1], inv_s) - lo[1]
        k = hashgrid.cell_coord(x[p, 2], origin[2], inv_s) - lo[2]
        keys_out[p] = (i * cdims[1] + j) * cdims[2] + k


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def occupied_box(cell_start, dims):
    """First and last occupied cell per axis of a cell-sorted lattice.

    cell_start : (nx ny nz + 1,) int64 runs, flat index (i * ny + j) * nz + k;
    dims : (3,) int64. Returns (lo (3,) int64, hi (3,) int64); hi < lo when
    every cell is empty.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    li, lj, lk = nx, ny, nz
    hi_i, hj, hk = -1, -1, -1
    for row in prange(nx * ny):
        i = row // ny
        j = row - i * ny
        base = row * nz
        if cell_start[base] == cell_start[base + nz]:
            continue
        k0 = 0
        while cell_start[base + k0] == cell_start[base + k0 + 1]:
            k0 += 1
        k1 = nz - 1
        while cell_start[base + k1] == cell_start[base + k1 + 1]:
            k1 -= 1
        li = min(li, i)
        hi_i = max(hi_i, i)
        lj = min(lj, j)
        hj = max(hj, j)
        lk = min(lk, k0)
        hk = max(hk, k1)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    lo[0], lo[1], lo[2] = li, lj, lk
    hi[0], hi[1], hi[2] = hi_i, hj, hk
    return lo, hi


@njit_parallel(fastmath=CONTRACT)
def node_moments(x, v_after, v_before, dv_ext, scale, cell_start, sorted_dims, offset, lo, cdims,
                 origin, inv_s, s, nodes_out):
    """F_i, M_i, rho_i, R_i of every lattice node of a box of cells (scatter, deterministic).

    x : (n, 3) float64, m, in cell order; the force on particle q is
    f_q = scale (v_after[q] - v_before[q] - dv_ext[q]), N, where v_before and
    dv_ext may be one row (the same for every particle): the substep force of
    :func:`substep_force` with scale = m / dt, or a given force f as
    (f, 0, 0, 1).
    cell_start : runs of the particles of each cell of a lattice of
    ``sorted_dims`` cells, flat index (i * dy + j) * dz + k;
    offset : (3,) int64, where the box starts in that lattice;
    lo : (3,) int64, lattice coordinates floor((x - origin) / s) of the box's
    first cell; cdims : (3,) int64, cells of the box per axis;
    origin : (3,) float64, m, lattice anchor; inv_s = 1 / s, s : spacing, m;
    nodes_out : ((cx+1)(cy+1)(cz+1), 10) float64 = (F [N], M [N m], rho [1],
    R [m], the first moment sum_n N_i(x_n) (x_n - x_i)), written.

    The box is cut into slabs two cells thick in x, taken in two colours
    (even, odd slabs): slabs of one colour share no node plane, so each
    parallel iteration owns the nodes it adds to, a node's sum is always
    taken in the same order, and a slab's nodes stay in cache while it
    works. Per cell, its particles' sums for each of the 8 corners are taken
    in registers and added to the node once.
    """
    cx, cy, cz = cdims[0], cdims[1], cdims[2]
    dy, dz = sorted_dims[1], sorted_dims[2]
    # scalars, not array reads, inside the loops: the compiler cannot prove
    # the writes to nodes_out leave these arrays alone and would reload them
    o0, o1, o2 = offset[0], offset[1], offset[2]
    l0, l1, l2 = lo[0], lo[1], lo[2]
    a0, a1, a2 = origin[0], origin[1], origin[2]
    before_stride = 1 if v_before.shape[0] > 1 else 0
    ext_stride = 1 if dv_ext.shape[0] > 1 else 0
    ny, nz = cy + 1, cz + 1
    nslabs = (cx + 1) // 2
    for colour in range(2):
        for half in prange((nslabs - colour + 1) // 2):
            slab = 2 * half + colour
            end = min(2 * slab + 2, cx)  # cells [2 slab, end), node planes [2 slab, end]
            # zero the node planes first touched here, just before the slab adds to them (they
            # stay in cache): an even slab all of its planes, an odd one its middle plane and,
            # at the end of the box, its last
            first_plane = 2 * slab + colour
            last_plane = end if (colour == 0 or slab + 1 >= nslabs) else 2 * slab + 1
            for node in range(first_plane * ny * nz, (last_plane + 1) * ny * nz):
                for a in range(NODE_VALUES):
                    nodes_out[node, a] = 0.0
            # per particle of a cell: t (position in the cell, units of s), f, t x f
            buf = np.empty((64, 9))
            for ci in range(2 * slab, end):
                for cj in range(cy):
                    for ck in range(cz):
                        cell = ((o0 + ci) * dy + o1 + cj) * dz + o2 + ck
                        q0 = cell_start[cell]
                        m = cell_start[cell + 1] - q0
                        if m == 0:
                            continue
                        if m > buf.shape[0]:
                            buf = np.empty((2 * m, 9))
                        for j in range(m):
                            q = q0 + j
                            # in [0, 1] unless the particle was clamped into the box
                            tx = (x[q, 0] - a0) * inv_s - (l0 + ci)
                            ty = (x[q, 1] - a1) * inv_s - (l1 + cj)
                            tz = (x[q, 2] - a2) * inv_s - (l2 + ck)
                            b = q * before_stride
                            e = q * ext_stride
                            fx = scale * (v_after[q, 0] - v_before[b, 0] - dv_ext[e, 0])
                            fy = scale * (v_after[q, 1] - v_before[b, 1] - dv_ext[e, 1])
                            fz = scale * (v_after[q, 2] - v_before[b, 2] - dv_ext[e, 2])
                            buf[j, 0] = tx
                            buf[j, 1] = ty
                            buf[j, 2] = tz
                            buf[j, 3] = fx
                            buf[j, 4] = fy
                            buf[j, 5] = fz
                            buf[j, 6] = ty * fz - tz * fy
                            buf[j, 7] = tz * fx - tx * fz
                            buf[j, 8] = tx * fy - ty * fx
                        for c in range(8):
                            kx, ky, kz = c >> 2, (c >> 1) & 1, c & 1
                            # tent weight of corner k: (1 - k) + (2k - 1) t per axis, exact
                            bx, by, bz = 1.0 - kx, 1.0 - ky, 1.0 - kz
                            sx, sy, sz = 2.0 * kx - 1.0, 2.0 * ky - 1.0, 2.0 * kz - 1.0
                            sum_fx = 0.0
                            sum_fy = 0.0
                            sum_fz = 0.0
                            sum_ux = 0.0
                            sum_uy = 0.0
                            sum_uz = 0.0
                            sum_w = 0.0
                            sum_tx = 0.0
                            sum_ty = 0.0
                            sum_tz = 0.0
                            for j in range(m):
                                w = ((bx + sx * buf[j, 0]) * (by + sy * buf[j, 1])
                                     * (bz + sz * buf[j, 2]))
                                sum_fx += w * buf[j, 3]
                                sum_fy += w * buf[j, 4]
                                sum_fz += w * buf[j, 5]
                                sum_ux += w * buf[j, 6]
                                sum_uy += w * buf[j, 7]
                                sum_uz += w * buf[j, 8]
                                sum_w += w
                                sum_tx += w * buf[j, 0]
                                sum_ty += w * buf[j, 1]
                                sum_tz += w * buf[j, 2]
                            # about the node: (x_q - x_i) = s (t - k), so
                            # M = s (sum w t x f - k x sum w f) and R = s (sum w t - k sum w)
                            node = ((ci + kx) * ny + cj + ky) * nz + ck + kz
                            nodes_out[node, 0] += sum_fx
                            nodes_out[node, 1] += sum_fy
                            nodes_out[node, 2] += sum_fz
                            nodes_out[node, 3] += s * (sum_ux - (ky * sum_fz - kz * sum_fy))
                            nodes_out[node, 4] += s * (sum_uy - (kz * sum_fx - kx * sum_fz))
                            nodes_out[node, 5] += s * (sum_uz - (kx * sum_fy - ky * sum_fx))
                            nodes_out[node, 6] += sum_w
                            nodes_out[node, 7] += s * (sum_tx - kx * sum_w)
                            nodes_out[node, 8] += s * (sum_ty - ky * sum_w)
                            nodes_out[node, 9] += s * (sum_tz - kz * sum_w)


@njit_parallel(fastmath=CONTRACT)
def accumulate_torque(x, cell_start, sorted_dims, offset, lo, cdims, origin, inv_s, nodes, s, dt,
                      decay, L_out):
    """Eqs. (11)-(12): L <- (L + tau dt) decay for every particle, in place; returns the non-finite count.

    Inputs as for :func:`node_moments` plus ``nodes`` from it; dt : s;
    decay : exp(-damping dt) (1 = the paper); L_out : (n, 3) float64,
    kg m^2/s, in cell order like x (with L = 0, dt = 1, decay = 1 it
    receives tau itself, N m). Returns the number of particles whose L is
    not finite afterwards.

    With mean-force subtraction the torque does not depend on the point it is
    taken about (sum_n W (f_n - fbar) = 0), so it is taken about the mean
    position xbar of the neighbourhood:

        tau_p = sum_n W (x_n - xbar) x f_n = B / D - (R / D) x (A / D)

    with A = sum_i N_i(x_p) F_i, B = sum_i N_i(x_p) Q_i (Q: node moments about
    the cell's lower corner c, Q_i = s k x F_i + M_i for corner k),
    R = sum_i N_i(x_p) (R_i + s k rho_i) and D = sum_i N_i(x_p) rho_i; the
    per-corner terms are computed once per cell.
    """
    cx, cy, cz = cdims[0], cdims[1], cdims[2]
    dy, dz = sorted_dims[1], sorted_dims[2]
    o0, o1, o2 = offset[0], offset[1], offset[2]  # scalars: see node_moments
    l0, l1, l2 = lo[0], lo[1], lo[2]
    a0, a1, a2 = origin[0], origin[1], origin[2]
    ny, nz = cy + 1, cz + 1
    bad = 0
    for row in prange(cx * cy):
        ci = row // cy
        cj = row - ci * cy
        corner = np.empty((8, NODE_VALUES))  # F, Q, rho, R' of the cell's 8 corners
        for ck in range(cz):
            cell = ((o0 + ci) * dy + o1 + cj) * dz + o2 + ck
            q0, q1 = cell_start[cell], cell_start[cell + 1]
            if q0 == q1:
                continue
            for kx in range(2):
                for ky in range(2):
                    for kz in range(2):
                        c = 4 * kx + 2 * ky + kz
                        node = ((ci + kx) * ny + cj + ky) * nz + ck + kz
                        fx, fy, fz = nodes[node, 0], nodes[node, 1], nodes[node, 2]
                        corner[c, 0] = fx
                        corner[c, 1] = fy
                        corner[c, 2] = fz
                        corner[c, 3] = s * (ky * fz - kz * fy) + nodes[node, 3]
                        corner[c, 4] = s * (kz * fx - kx * fz) + nodes[node, 4]
                        corner[c, 5] = s * (kx * fy - ky * fx) + nodes[node, 5]
                        corner[c, 6] = nodes[node, 6]
                        # first moment about the cell's lower corner: R_i + s k rho_i
                        corner[c, 7] = nodes[node, 7] + s * kx * nodes[node, 6]
                        corner[c, 8] = nodes[node, 8] + s * ky * nodes[node, 6]
                        corner[c, 9] = nodes[node, 9] + s * kz * nodes[node, 6]
            for q in range(q0, q1):
                tx = (x[q, 0] - a0) * inv_s - (l0 + ci)
                ty = (x[q, 1] - a1) * inv_s - (l1 + cj)
                tz = (x[q, 2] - a2) * inv_s - (l2 + ck)
                ax = 0.0
                ay = 0.0
                az = 0.0
                bx = 0.0
                by = 0.0
                bz = 0.0
                den = 0.0
                rx = 0.0
                ry = 0.0
                rz = 0.0
                for kx in range(2):
                    wx = tx if kx else 1.0 - tx
                    for ky in range(2):
                        wxy = wx * (ty if ky else 1.0 - ty)
                        for kz in range(2):
                            w = wxy * (tz if kz else 1.0 - tz)
                            c = 4 * kx + 2 * ky + kz
                            ax += w * corner[c, 0]
                            ay += w * corner[c, 1]
                            az += w * corner[c, 2]
                            bx += w * corner[c, 3]
                            by += w * corner[c, 4]
                            bz += w * corner[c, 5]
                            den += w * corner[c, 6]
                            rx += w * corner[c, 7]
                            ry += w * corner[c, 8]
                            rz += w * corner[c, 9]
                inv = 1.0 / den if den > _TINY else 0.0
                # mean position (from the cell corner) and mean force of the neighbourhood
                mx, my, mz = rx * inv, ry * inv, rz * inv
                fx, fy, fz = ax * inv, ay * inv, az * inv
                tau_x = bx * inv - (my * fz - mz * fy)
                tau_y = by * inv - (mz * fx - mx * fz)
                tau_z = bz * inv - (mx * fy - my * fx)
                lx = (L_out[q, 0] + tau_x * dt) * decay
                ly = (L_out[q, 1] + tau_y * dt) * decay
                lz = (L_out[q, 2] + tau_z * dt) * decay
                L_out[q, 0] = lx
                L_out[q, 1] = ly
                L_out[q, 2] = lz
                if not (math.isfinite(lx) and math.isfinite(ly) and math.isfinite(lz)):
                    bad += 1
    return bad


class CellSort:
    """Particles already sorted by the cells of a regular lattice (the solver's grid).

    cell_start : (nx ny nz + 1,) int64 runs, flat index (i * ny + j) * nz + k;
    origin : (3,) float64, m, the lattice's lower corner; spacing : m;
    dims : (nx, ny, nz) cells. Particles outside are counted in the nearest
    cell (the solver's clamped cell index); positions must be in cell order.
    """

    def __init__(self, cell_start, origin, spacing, dims):
        self.cell_start = np.ascontiguousarray(cell_start, dtype=np.int64)
        self.origin = np.asarray(origin, dtype=np.float64)
        self.spacing = float(spacing)
        self.dims = np.asarray(dims, dtype=np.int64)
        if self.cell_start.shape != (int(np.prod(self.dims)) + 1,):
            raise ValueError(f"angular: cell_start must have {int(np.prod(self.dims)) + 1} "
                             f"entries for {tuple(self.dims)} cells, got {self.cell_start.shape}")

    def matches(self, s):
        """Whether a grid-method lattice of spacing ``s`` (m) is this lattice."""
        return abs(self.spacing - s) <= 1e-12 * s


_NO_ROW = np.zeros((1, 3))


class _Box:
    """The cells the grid method walks: a box of a cell-sorted lattice."""

    def __init__(self, cell_start, sorted_dims, offset, lo, cdims, origin, s):
        self.cell_start, self.sorted_dims, self.offset = cell_start, sorted_dims, offset
        self.lo, self.cdims, self.origin, self.s = lo, cdims, origin, s

    def node_count(self):
        return int(np.prod(self.cdims + 1))

    def scatter(self, x, v_after, v_before, dv_ext, scale, nodes):
        # slabs handed out one at a time: the water is rarely spread evenly along x
        with numba.parallel_chunksize(SCATTER_CHUNK):
            node_moments(x, v_after, v_before, dv_ext, scale, self.cell_start, self.sorted_dims,
                         self.offset, self.lo, self.cdims, self.origin, 1.0 / self.s, self.s, nodes)

    def gather(self, x, nodes, dt, decay, L):
        with numba.parallel_chunksize(GATHER_CHUNK):
            return accumulate_torque(x, self.cell_start, self.sorted_dims, self.offset, self.lo,
                                     self.cdims, self.origin, 1.0 / self.s, nodes, self.s, dt, decay, L)


def _check_lattice_size(cdims, s, n):
    ncells = int(np.prod(cdims.astype(np.float64)))
    if ncells > max(MAX_CELLS_PER_PARTICLE * n, MAX_CELLS):
        extent = cdims * s
        raise NumericalError(
            f"angular momentum: the particles span {extent[0]:.4g} x {extent[1]:.4g} x "
            f"{extent[2]:.4g} m, {ncells} lattice cells of {s:.4g} m: too large for the grid "
            "method (particles far outside the domain?)")
    return ncells


def presorted_box(cells, s):
    """The :class:`_Box` of the occupied part of ``cells`` for lattice spacing s, or None.

    None when the lattice of spacing ``s`` is not the cells' lattice (or no
    cell holds a particle).
    """
    if cells is None or not cells.matches(s):
        return None
    lo, hi = occupied_box(cells.cell_start, cells.dims)
    if (hi < lo).any():
        return None
    return _Box(cells.cell_start, cells.dims, lo, lo, hi - lo + 1, cells.origin, s)


def _sorted_box(x, s, origin, work):
    """Counting-sort x by the cells of the lattice (spacing s, anchored at origin) over its box.

    Returns (box, order) with order[j] the input index of the j-th sorted particle.
    """
    n = x.shape[0]
    lo, hi, bad = lattice_bounds(x, origin, 1.0 / s)
    if bad:
        raise NumericalError(f"angular momentum: {bad} of {n} particle positions are NaN or Inf")
    cdims = hi - lo + 1
    ncells = _check_lattice_size(cdims, s, n)
    keys = scratch(work, "keys", (n,), np.int64)
    lattice_keys(x, origin, 1.0 / s, lo, cdims, keys)
    cell_start = scratch(work, "cell_start", (ncells + 1,), np.int64)
    order = scratch(work, "order", (n,), np.int64)
    hashgrid.counting_sort(keys, ncells, cell_start, order)
    return _Box(cell_start, cdims, np.zeros(3, dtype=np.int64), lo, cdims, origin, s), order


def torque_grid(x, f, h, out=None, work=None, timings=None, origin=(0.0, 0.0, 0.0),
                cells=None):
    """Eq. (11) with the tent product kernel of support h; returns tau (n, 3) float64, N m.

    x : (n, 3) float64, m; f : (n, 3) float64, N; h : support, m (lattice
    s = h/2, anchored at ``origin``, m).
    cells : optional :class:`CellSort` of x; when its spacing is s the
    particles' own cell order is used and no sort or copy is made (the
    solver's grid at support 2 dx; its origin then anchors the lattice).
    work : optional dict the caller keeps to reuse scratch arrays between calls;
    timings : optional dict that receives seconds per phase.
    Scratch memory: 80 bytes per lattice node over the particles' bounding box,
    plus 88 bytes per particle when the particles have to be sorted.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.ascontiguousarray(f, dtype=np.float64)
    n = x.shape[0]
    out = np.empty_like(x) if out is None else out
    if n == 0:
        return out
    t0 = time.perf_counter()
    s = 0.5 * float(h)
    box = presorted_box(cells, s)
    if box is not None:
        xs, fs, tau = x, f, out
    else:
        box, order = _sorted_box(x, s, np.asarray(origin, dtype=np.float64), work)
        xs = scratch(work, "x_sorted", (n, 3))
        fs = scratch(work, "f_sorted", (n, 3))
        gather_rows(x, order, xs)
        gather_rows(f, order, fs)
        tau = scratch(work, "tau_sorted", (n, 3))
    t1 = time.perf_counter()
    nodes = scratch(work, "nodes", (box.node_count(), NODE_VALUES))
    box.scatter(xs, fs, _NO_ROW, _NO_ROW, 1.0, nodes)  # f = 1 (f - 0 - 0), exactly
    t2 = time.perf_counter()
    tau[...] = 0.0
    box.gather(xs, nodes, 1.0, 1.0, tau)  # L = 0 + tau * 1: the torque itself
    if tau is not out:
        out[order] = tau  # back to input order
    t3 = time.perf_counter()
    if timings is not None:
        timings["sort"] = t1 - t0
        timings["scatter"] = t2 - t1
        timings["gather"] = t3 - t2
    return out


def integrate_presorted(x, v_before, v_after, dv_ext, mass, dt, h, damping, cells, L, work=None,
                        timings=None):
    """Eqs. (11)-(12) in two passes for cell-sorted particles; returns the non-finite L count, or None.

    The FLIP solver's fast path: the substep force f = m (v_after - v_before -
    dv_ext) / dt is formed inside the scatter and L is advanced inside the
    gather, so no force, torque or sorted copy is stored. Returns None (and
    does nothing) when ``cells`` is not the lattice of spacing h/2; the
    caller then uses :func:`foamfx.kernels.angular.substep_force`,
    :func:`torque_grid` and :func:`foamfx.kernels.angular.integrate`.
    Arguments as for those; damping : 1/s; L : (n, 3) float64, kg m^2/s, in
    the same (cell) order as x.
    """
    t0 = time.perf_counter()
    box = presorted_box(cells, 0.5 * float(h))
    if box is None:
        return None
    t1 = time.perf_counter()
    nodes = scratch(work, "nodes", (box.node_count(), NODE_VALUES))
    box.scatter(x, v_after, v_before, dv_ext, mass / dt, nodes)
    t2 = time.perf_counter()
    bad = box.gather(x, nodes, dt, math.exp(-damping * dt), L)
    t3 = time.perf_counter()
    if timings is not None:
        timings["sort"] = t1 - t0
        timings["scatter"] = t2 - t1
        timings["gather"] = t3 - t2
    return bad
