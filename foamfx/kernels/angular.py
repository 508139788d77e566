"""Per-water-particle angular momentum and angular velocity (paper §3.2.1, Eqs. 11-13).

Kernels, plus two thin drivers (:func:`torque_exact`, :func:`torque_grid`) that
allocate and call them in order. Units: positions m, velocities m/s, forces N,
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
- ``grid``: the product kernel K(p, n) = sum_i N_i(x_p) N_i(x_n) of tent
  (trilinear) weights N_i on an auxiliary lattice of spacing s = h/2 anchored
  at the world origin; its support is |dx|, |dy|, |dz| < h. The sum factors
  through the lattice nodes i, exactly::

      sum_n W (x_n - x_p) x f_n = sum_i N_i(x_p) [M_i - (x_p - x_i) x F_i] / D_p
      fbar_p = sum_i N_i(x_p) F_i / D_p,   rbar_p = sum_i N_i(x_p) [R_i - (x_p - x_i) rho_i] / D_p
      F_i = sum_n N_i(x_n) f_n,  M_i = sum_n N_i(x_n) (x_n - x_i) x f_n,
      R_i = sum_n N_i(x_n) (x_n - x_i),  rho_i = sum_n N_i(x_n),  D_p = sum_i N_i(x_p) rho_i

  Particles are counting-sorted by lattice cell; the node sums are taken in
  8 parallel passes over the cells by parity of (i, j, k) (cells of one
  parity share no node), and the per-particle gather writes each particle
  once, so the result is bit-identical for any thread count.
"""

import math
import time

import numpy as np

from foamfx._jit import njit_inline, njit_parallel, prange
from foamfx.errors import NumericalError
from foamfx.kernels import hashgrid

#: The grid method refuses a lattice larger than max(64 n, 2**27) cells
#: (memory: 64 bytes per cell).
MAX_CELLS_PER_PARTICLE = 64
MAX_CELLS = 1 << 27

#: Weight-sum floor below which a particle gets zero torque (cannot happen
#: with the particle itself in its neighbourhood; guards degenerate input).
_TINY = 1e-300

#: Values per lattice node of the grid method: F (3), M (3), rho (1), R (3).
NODE_VALUES = 10


def scratch(work, name, shape, dtype=np.float64):
    """A scratch array of ``shape``, a view into storage kept in ``work`` (a dict).

    The storage grows by 25 % when too small and is otherwise reused, so the
    bounding box or particle count changing between substeps does not
    reallocate (and page-fault) every time. ``work=None`` allocates.
    """
    size = int(np.prod(shape))
    if work is None:
        return np.empty(shape, dtype=dtype)
    store = work.get(name)
    if store is None or store.dtype != dtype or store.shape[0] < size:
        store = np.empty(size + size // 4, dtype=dtype)
        work[name] = store
    return store[:size].reshape(shape)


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


# -- grid (product kernel) ----------------------------------------------------


@njit_parallel
def lattice_bounds(x, inv_s):
    """Smallest and largest lattice cell coordinates ``floor(x / s)`` over all particles.

    x : (n >= 1, 3) float64, m; inv_s : 1/m. Returns (lo (3,) int64, hi (3,) int64,
    the number of particles with a NaN or Inf coordinate; lo, hi are only
    meaningful when that is 0).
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
    lo[0] = hashgrid.cell_coord(lx, 0.0, inv_s)
    lo[1] = hashgrid.cell_coord(ly, 0.0, inv_s)
    lo[2] = hashgrid.cell_coord(lz, 0.0, inv_s)
    hi[0] = hashgrid.cell_coord(hx, 0.0, inv_s)
    hi[1] = hashgrid.cell_coord(hy, 0.0, inv_s)
    hi[2] = hashgrid.cell_coord(hz, 0.0, inv_s)
    return lo, hi, bad


@njit_parallel
def lattice_keys(x, inv_s, lo, cdims, keys_out):
    """Linear index of each particle's lattice cell ``floor(x / s) - lo`` in ``cdims``.

    x : (n, 3) float64, m; lo, cdims : (3,) int64; keys_out : (n,) int64.
    """
    for p in prange(x.shape[0]):
        i = hashgrid.cell_coord(x[p, 0], 0.0, inv_s) - lo[0]
        j = hashgrid.cell_coord(x[p, 1], 0.0, inv_s) - lo[1]
        k = hashgrid.cell_coord(x[p, 2], 0.0, inv_s) - lo[2]
        keys_out[p] = (i * cdims[1] + j) * cdims[2] + k


@njit_parallel
def sort_local(order, x, f, inv_s, frac_out, f_out):
    """Particles in cell order, positions as fractions of their lattice cell.

    frac_out[j] = x[p] / s - floor(x[p] / s) in [0, 1] and f_out[j] = f[p] for
    p = order[j]. (n, 3) float64 arrays.
    """
    for j in prange(order.shape[0]):
        p = order[j]
        for a in range(3):
            u = x[p, a] * inv_s
            frac_out[j, a] = u - math.floor(u)
            f_out[j, a] = f[p, a]


@njit_parallel
def node_moments(cell_start, frac, f, s, cdims, nodes_out):
    """F_i, M_i, rho_i of every lattice node (scatter, deterministic).

    cell_start : (ncells + 1,) int64 runs of the cell-sorted particles;
    frac : (n, 3) float64, position in the cell, units of s; f : (n, 3) float64, N;
    s : lattice spacing, m; cdims : (3,) int64 cells per axis;
    nodes_out : ((cx+1)(cy+1)(cz+1), 10) float64 = (F [N], M [N m], rho [1],
    R [m], the first moment sum_n N_i(x_n) (x_n - x_i)), written.

    Cells are visited in 8 colours (parity of i, j, k); cells of one colour
    share no node, so each parallel iteration owns the nodes it adds to and a
    node's sum is always taken in the same order.
    """
    cx, cy, cz = cdims[0], cdims[1], cdims[2]
    ny, nz = cy + 1, cz + 1
    for node in prange(nodes_out.shape[0]):
        for a in range(NODE_VALUES):
            nodes_out[node, a] = 0.0
    for colour in range(8):
        px, py, pz = colour >> 2, (colour >> 1) & 1, colour & 1
        hx = (cx - px + 1) // 2
        hy = (cy - py + 1) // 2
        for row in prange(hx * hy):
            ci = 2 * (row // hy) + px
            cj = 2 * (row % hy) + py
            for ck in range(pz, cz, 2):
                cell = (ci * cy + cj) * cz + ck
                for q in range(cell_start[cell], cell_start[cell + 1]):
                    tx, ty, tz = frac[q, 0], frac[q, 1], frac[q, 2]
                    fx, fy, fz = f[q, 0], f[q, 1], f[q, 2]
                    # (x_q - x_i) x f = s (t - k) x f = s t x f - s k x f for corner k
                    ux = s * (ty * fz - tz * fy)
                    uy = s * (tz * fx - tx * fz)
                    uz = s * (tx * fy - ty * fx)
                    sfx, sfy, sfz = s * fx, s * fy, s * fz
                    for kx in range(2):
                        wx = tx if kx else 1.0 - tx
                        for ky in range(2):
                            wxy = wx * (ty if ky else 1.0 - ty)
                            for kz in range(2):
                                w = wxy * (tz if kz else 1.0 - tz)
                                mx = ux - (ky * sfz - kz * sfy)
                                my = uy - (kz * sfx - kx * sfz)
                                mz = uz - (kx * sfy - ky * sfx)
                                node = ((ci + kx) * ny + cj + ky) * nz + ck + kz
                                nodes_out[node, 0] += w * fx
                                nodes_out[node, 1] += w * fy
                                nodes_out[node, 2] += w * fz
                                nodes_out[node, 3] += w * mx
                                nodes_out[node, 4] += w * my
                                nodes_out[node, 5] += w * mz
                                nodes_out[node, 6] += w
                                nodes_out[node, 7] += w * s * (tx - kx)
                                nodes_out[node, 8] += w * s * (ty - ky)
                                nodes_out[node, 9] += w * s * (tz - kz)


@njit_parallel
def gather_torque(cell_start, order, frac, nodes, s, cdims, tau_out):
    """tau_p = sum_i N_i(x_p)[(x_p - x_i) x F_i - M_i] / sum_i N_i(x_p) rho_i (Eq. 11).

    Inputs as for :func:`node_moments` plus ``nodes`` from it;
    tau_out : (n, 3) float64, N m, in the particles' original order.
    With x_p - x_i = s (t - k) for corner k of the particle's cell, the
    numerator is s t x (sum w F) - sum w Q with Q = s k x F + M, which is
    computed once per cell.
    """
    cx, cy, cz = cdims[0], cdims[1], cdims[2]
    ny, nz = cy + 1, cz + 1
    for row in prange(cx * cy):
        ci = row // cy
        cj = row - ci * cy
        corner = np.empty((8, NODE_VALUES))  # F, Q, rho, R' of the cell's 8 corners
        for ck in range(cz):
            cell = (ci * cy + cj) * cz + ck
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
                        # first moment about the cell's origin corner: R_i + s k rho_i
                        corner[c, 7] = nodes[node, 7] + s * kx * nodes[node, 6]
                        corner[c, 8] = nodes[node, 8] + s * ky * nodes[node, 6]
                        corner[c, 9] = nodes[node, 9] + s * kz * nodes[node, 6]
            for q in range(q0, q1):
                tx, ty, tz = frac[q, 0], frac[q, 1], frac[q, 2]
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
                p = order[q]
                # mean lever arm sum W (x_n - x_p) and mean force sum W f_n
                crx, cry, crz = rx * inv - s * tx, ry * inv - s * ty, rz * inv - s * tz
                mfx, mfy, mfz = ax * inv, ay * inv, az * inv
                # sum W (x_n - x_p) x f_n = M - (x_p - x_i) x F  (lever arm x_n - x_p),
                # minus (mean lever arm) x (mean force): a locally uniform force adds no torque
                tau_out[p, 0] = (bx - s * (ty * az - tz * ay)) * inv - (cry * mfz - crz * mfy)
                tau_out[p, 1] = (by - s * (tz * ax - tx * az)) * inv - (crz * mfx - crx * mfz)
                tau_out[p, 2] = (bz - s * (tx * ay - ty * ax)) * inv - (crx * mfy - cry * mfx)


def torque_grid(x, f, h, out=None, work=None, timings=None):
    """Eq. (11) with the tent product kernel of support h; returns tau (n, 3) float64, N m.

    x : (n, 3) float64, m; f : (n, 3) float64, N; h : support, m (lattice s = h/2).
    work : optional dict the caller keeps to reuse scratch arrays between calls;
    timings : optional dict that receives seconds per phase.
    Scratch memory: 80 bytes per lattice node over the particles' bounding box
    plus 64 bytes per particle.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.ascontiguousarray(f, dtype=np.float64)
    n = x.shape[0]
    out = np.empty_like(x) if out is None else out
    if n == 0:
        return out
    t0 = time.perf_counter()
    s = 0.5 * float(h)
    inv_s = 1.0 / s
    lo, hi, bad = lattice_bounds(x, inv_s)
    if bad:
        raise NumericalError(f"angular momentum: {bad} of {n} particle positions are NaN or Inf")
    cdims = hi - lo + 1
    ncells = int(np.prod(cdims.astype(np.float64)))
    if ncells > max(MAX_CELLS_PER_PARTICLE * n, MAX_CELLS):
        extent = cdims * s
        raise NumericalError(
            f"angular momentum: the particles span {extent[0]:.4g} x {extent[1]:.4g} x "
            f"{extent[2]:.4g} m, {ncells} lattice cells of {s:.4g} m: too large for the grid "
            "method (particles far outside the domain?)")
    keys = scratch(work, "keys", (n,), np.int64)
    lattice_keys(x, inv_s, lo, cdims, keys)
    cell_start = scratch(work, "cell_start", (ncells + 1,), np.int64)
    order = scratch(work, "order", (n,), np.int64)
    hashgrid.counting_sort(keys, ncells, cell_start, order)
    frac = scratch(work, "frac", (n, 3), np.float64)
    fs = scratch(work, "f_sorted", (n, 3), np.float64)
    sort_local(order, x, f, inv_s, frac, fs)
    t1 = time.perf_counter()
    nodes = scratch(work, "nodes", (int(np.prod(cdims + 1)), NODE_VALUES), np.float64)
    node_moments(cell_start, frac, fs, s, cdims, nodes)
    t2 = time.perf_counter()
    gather_torque(cell_start, order, frac, nodes, s, cdims, out)
    t3 = time.perf_counter()
    if timings is not None:
        timings["sort"] = t1 - t0
        timings["scatter"] = t2 - t1
        timings["gather"] = t3 - t2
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


@njit_parallel
def angular_velocity(L, inertia, omega_out):
    """Eq. (13): omega = L / I with the scalar inertia I = k m (kg m^2), rad/s."""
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
