"""The water seen from each foam particle: one fused neighbour pass (paper Eqs. 14-15).

For every foam particle f the water particles p within the support h (found
through :mod:`foamfx.kernels.hashgrid`) are visited once, with the weight

    w_pf = presence_p (1 - |r|^2 / h^2)^3,   r = x_f - x_p,   W_pf = w_pf / sum_q w_qf

(Shepard-normalised, so sum_p W_pf = 1 whatever the resolution; ``presence``
fades water particles that exist in only one of the two cached frames). The
pass returns

- the base advection velocity (Kim and Lee; Ihmsen et al. 2012): the
  Shepard average  v~ = sum_p W_pf v_p;
- the neighbour fraction phi = sum_p w_pf / w_full and its gradient (types,
  surface hold);
- the angular-momentum transfer of Eq. (15), solved implicitly (below);
- with ``attributes``: the water's weighted omega and Eq. (14)'s weighted
  omega_pf at the particle.

Eq. (15) with Eq. (14) inserted. Since (r x u) x r / |r|^2 = P_r u with the
projector P_r = I - r r^T / |r|^2, the paper's update reads

    v_f = v* + alpha sum_p W_pf [omega_p x r - P_r (v* - v_p)] = v* + alpha (b - P v*)

with P = sum_p W_pf P_r (symmetric, eigenvalues in [0, 1]) and
b = sum_p W_pf P_r (v_p + omega_p x r). foamfx solves it backward in alpha:

    (I + alpha P) v_f = v* + alpha b

v_f minimises |v - v*|^2 + alpha sum_p W_pf |P_r (v - v_p - omega_p x r)|^2: it
moves v* towards the velocity at which the foam orbits every water particle
at that particle's omega (omega_pf = omega_p), never past it. For small alpha
it equals the paper's explicit form to O(alpha^2); alpha = 0 gives v_f = v*
exactly; foam already co-rotating (omega_pf = omega_p for every p) has
b = P v* and is unchanged; for every alpha >= 0

    |v_f - v*| <= sqrt(alpha) / 2 * D,   D^2 = sum_p W_pf |P_r (v* - v_p - omega_p x r)|^2

(docs/foam_motion.md derives it), so no choice of alpha can make it diverge.
v* is the base velocity v~ for every type (bubbles are then dragged towards
v_f, see :mod:`foamfx.kernels.foam_integrate`).

How the pass is laid out (measured step by step in docs/foam_motion.md,
"Performance"): foam is taken in runs of one half-cell of the water grid (edge cell / 2,
the visit order of :func:`hashgrid.half_cell_keys`). The water rows that can lie
within h of the half-cell's box -- about 10.5 h^3 of water, against the 27 h^3
of the 3 x 3 x 3 block of cells -- are copied once per run into a small
column-major candidate buffer; every foam particle of the run then sums over
all candidates in one branch-free pass, where a candidate at |r| >= h has
weight exactly 0 and adds exact zeros. That loop is vectorised: the kernel is
compiled with floating-point reassociation only (fastmath ``reassoc``, no
other relaxation), which lets the sums be split into vector lanes added
together at the end. The lane split is fixed by the compiled code and the
candidate count, so a given input gives the same result on every run, at any
thread count and in any visit order (a particle's candidates depend on its
half-cell only); it differs from a strictly sequential sum by round-off. The
grid must be built on a fixed lattice (``hashgrid.build(..., snap=True)``)
for a frame's half-cell order to stay valid as the water moves.
Foam more than one cell outside the water grid's dense box has no water within h
and is written as such without a search.
"""

import numpy as np

from foamfx.core.jit import njit_inline, njit_parallel, prange
from foamfx.kernels import hashgrid

#: foamfx.io.cache.FOAM_TYPES, repeated as constants the kernels can fold.
SPRAY, SURFACE, FAST_SURFACE, BUBBLE = 0, 1, 2, 3
#: birth_criterion of wave foam, born in the wave region C* (Eq. 10)
WAVE_BORN = 1

#: |r|^2 below this fraction of h^2 counts as coincident: the particle adds
#: weight and velocity but no lever arm (Eq. 14 is undefined at r = 0).
_COINCIDENT = 1e-20

#: Columns of the packed water rows (foamfx.kernels.foam_water.gather_water) and of the
#: candidate buffer: x (3) m, v (3) m/s, omega (3) rad/s, presence, |v| + h |omega| m/s, unused.
WATER_COLS = 12
_PRESENCE, _SPEED = 9, 10
#: The candidate count is padded to a multiple of this (whole vectors, no scalar tail).
_PAD = 8
#: Initial candidate capacity (grown when a half-cell needs more).
_CAPACITY = 264


@njit_inline
def solve_spd3(a00, a01, a02, a11, a12, a22, r0, r1, r2):
    """x with A x = r for a symmetric 3 x 3 A given by its upper triangle (Cramer's rule).

    Used on A = I + alpha P, whose eigenvalues lie in [1, 1 + alpha]: det(A) >= 1.
    """
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    inv = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    return ((c00 * r0 + c01 * r1 + c02 * r2) * inv,
            (c01 * r0 + c11 * r1 + c12 * r2) * inv,
            (c02 * r0 + c12 * r1 + c22 * r2) * inv)


@njit_inline
def _gather_candidates(hi, hj, hk, origin, cell, reach2, dims, table_size, keys, rows,
                       cell_start, water, cand):
    """Copy the water rows that can lie within h of half-cell (hi, hj, hk) into ``cand``.

    The half-cell is the box [c, c + cell / 2)^3, c = origin + (hi, hj, hk) cell / 2;
    since h < cell, its rows lie in the 3 x 3 x 3 block of cells from
    ((hi - 2) >> 1, ...) to ((hi + 2) >> 1, ...). A row is kept when its
    distance to the box is below sqrt(reach2) (reach2 = cell^2: h plus the
    grid's round-off margin) and its presence is positive.
    water : (nw, WATER_COLS) float64, packed rows in grid order;
    keys : (27,) int64, rows : (capacity,) int64 scratch;
    cand : (WATER_COLS, capacity) float64, written column-major: cand[c, n] is
    column c of candidate n; padded with rows of presence 0 beyond h to a
    multiple of _PAD.
    Returns the padded count, or -(rows needed) when ``cand`` is too small.
    """
    nk = hashgrid.block_keys((hi - 2) >> 1, (hj - 2) >> 1, (hk - 2) >> 1, (hi + 2) >> 1,
                             (hj + 2) >> 1, (hk + 2) >> 1, dims, table_size, keys)
    total = 0
    for m in range(nk):
        total += cell_start[keys[m] + 1] - cell_start[keys[m]]
    if total + _PAD > cand.shape[1]:
        return -(total + _PAD)
    half = 0.5 * cell
    cx = origin[0] + hi * half
    cy = origin[1] + hj * half
    cz = origin[2] + hk * half
    count = 0
    for m in range(nk):
        key = keys[m]
        for s in range(cell_start[key], cell_start[key + 1]):
            px = water[s, 0] - cx
            py = water[s, 1] - cy
            pz = water[s, 2] - cz
            # squared distance from the point to the box; branch-free compaction
            ex = max(-px, 0.0, px - half)
            ey = max(-py, 0.0, py - half)
            ez = max(-pz, 0.0, pz - half)
            rows[count] = s
            count += (ex * ex + ey * ey + ez * ez < reach2) & (water[s, _PRESENCE] > 0.0)
    for n in range(count):
        s = rows[n]
        for c in range(WATER_COLS):
            cand[c, n] = water[s, c]
    while count % _PAD:  # padding: presence 0, 8 cells away
        cand[0, count] = cx + 8.0 * cell
        cand[1, count] = cy
        cand[2, count] = cz
        for c in range(3, WATER_COLS):
            cand[c, count] = 0.0
        count += 1
    return count


@njit_inline
def _no_water(f, attributes, u_out, type_out, frac_out, grad_out, local_out, omega_out, omega_pf_out):
    """The outputs of foam particle f with no water within h: spray, nothing to follow."""
    local_out[f] = 0.0
    type_out[f] = SPRAY
    frac_out[f] = 0.0
    for a in range(3):
        u_out[f, a] = 0.0
        grad_out[f, a] = 0.0
        if attributes:
            omega_out[f, a] = 0.0
            omega_pf_out[f, a] = 0.0


@njit_inline
def _one_foam(f, xf, vf, criterion, cand, cand_bits, nb, scalar_bits, scalar_float, h2, tiny, w_full, alpha,
              wave_only, tangential_surface, spray_fraction, bubble_fraction, fast_speed, eps2, attributes,
              u_out, type_out, frac_out, grad_out, local_out, omega_out, omega_pf_out):
    """Sums over the candidates and the outputs of foam particle f (see sample_water).

    cand_bits : cand viewed as int64 (the largest speed is taken on the bit
    patterns: for non-negative floats their order is the integers' order, and
    an integer maximum vectorises); scalar_bits : (1,) int64 scratch and
    scalar_float its float64 view. No array is created or sliced here: every
    view costs two atomic reference-count updates, which in a per-particle
    helper took 40 % of the pass.
    """
    fx, fy, fz = xf[f, 0], xf[f, 1], xf[f, 2]
    inv_h2 = 1.0 / h2
    sw = 0.0
    svx = 0.0
    svy = 0.0
    svz = 0.0
    # S = sum w r r^T / |r|^2 (P = sum w I - S), b = sum w P_r (v_p + omega_p x r)
    s00 = 0.0
    s01 = 0.0
    s02 = 0.0
    s11 = 0.0
    s12 = 0.0
    s22 = 0.0
    bx = 0.0
    by = 0.0
    bz = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    local = 0  # bits of the largest speed within h
    for i in range(nb):  # one branch-free, vectorised pass; |r| >= h adds exact zeros
        rx = fx - cand[0, i]
        ry = fy - cand[1, i]
        rz = fz - cand[2, i]
        r2 = rx * rx + ry * ry + rz * rz
        inside = r2 < h2
        q = 1.0 - r2 * inv_h2 if inside else 0.0
        gq = cand[_PRESENCE, i] * q * q  # d w / d x_f = -6 pres q^2 r / h^2
        w = gq * q
        vx, vy, vz = cand[3, i], cand[4, i], cand[5, i]
        ox, oy, oz = cand[6, i], cand[7, i], cand[8, i]
        sw += w
        svx += w * vx
        svy += w * vy
        svz += w * vz
        gx += gq * rx
        gy += gq * ry
        gz += gq * rz
        local = max(local, cand_bits[_SPEED, i] if inside else 0)
        # coincident particles (r2 <= tiny) add no lever arm: their r r^T / tiny is ~ 0
        wr = w / max(r2, tiny)
        rv = rx * vx + ry * vy + rz * vz
        s00 += wr * rx * rx
        s01 += wr * rx * ry
        s02 += wr * rx * rz
        s11 += wr * ry * ry
        s12 += wr * ry * rz
        s22 += wr * rz * rz
        # P_r v_p = v_p - r (r . v_p) / |r|^2; omega_p x r is already normal to r
        bx += w * vx - wr * rv * rx + w * (oy * rz - oz * ry)
        by += w * vy - wr * rv * ry + w * (oz * rx - ox * rz)
        bz += w * vz - wr * rv * rz + w * (ox * ry - oy * rx)
    scalar_bits[0] = local
    local_out[f] = scalar_float[0]
    if sw <= 0.0:
        _no_water(f, attributes, u_out, type_out, frac_out, grad_out, local_out, omega_out,
                  omega_pf_out)
        return
    sox = 0.0
    soy = 0.0
    soz = 0.0
    ax = 0.0  # sum w r / max(|r|^2, eps2)
    ay = 0.0
    az = 0.0
    cx = 0.0  # sum w (r x v_p) / max(|r|^2, eps2)
    cy = 0.0
    cz = 0.0
    if attributes:
        for i in range(nb):
            rx = fx - cand[0, i]
            ry = fy - cand[1, i]
            rz = fz - cand[2, i]
            r2 = rx * rx + ry * ry + rz * rz
            q = 1.0 - r2 * inv_h2 if r2 < h2 else 0.0
            w = cand[_PRESENCE, i] * q * q * q
            vx, vy, vz = cand[3, i], cand[4, i], cand[5, i]
            sox += w * cand[6, i]
            soy += w * cand[7, i]
            soz += w * cand[8, i]
            we = w / max(r2, eps2)
            ax += we * rx
            ay += we * ry
            az += we * rz
            cx += we * (ry * vz - rz * vy)
            cy += we * (rz * vx - rx * vz)
            cz += we * (rx * vy - ry * vx)
    inv = 1.0 / sw
    ux, uy, uz = svx * inv, svy * inv, svz * inv  # base advection v~
    phi = sw / w_full
    ggx = -6.0 / (h2 * w_full) * gx
    ggy = -6.0 / (h2 * w_full) * gy
    ggz = -6.0 / (h2 * w_full) * gz
    if phi < spray_fraction:
        t = SPRAY
    elif phi > bubble_fraction:
        t = BUBBLE
    elif ux * ux + uy * uy + uz * uz >= fast_speed * fast_speed:
        t = FAST_SURFACE
    else:
        t = SURFACE
    transfer = alpha > 0.0 and t != SPRAY and (not wave_only or criterion[f] == WAVE_BORN)
    if transfer:
        # P = sum W P_r = I - S / sw (sum W = 1); c = b - P v~; (I + alpha P) d = alpha c
        p00 = 1.0 - s00 * inv
        p01 = -s01 * inv
        p02 = -s02 * inv
        p11 = 1.0 - s11 * inv
        p12 = -s12 * inv
        p22 = 1.0 - s22 * inv
        c0 = bx * inv - (p00 * ux + p01 * uy + p02 * uz)
        c1 = by * inv - (p01 * ux + p11 * uy + p12 * uz)
        c2 = bz * inv - (p02 * ux + p12 * uy + p22 * uz)
        d0, d1, d2 = solve_spd3(1.0 + alpha * p00, alpha * p01, alpha * p02,
                                1.0 + alpha * p11, alpha * p12, 1.0 + alpha * p22,
                                alpha * c0, alpha * c1, alpha * c2)
        if t == SURFACE and tangential_surface:
            gn = ggx * ggx + ggy * ggy + ggz * ggz
            if gn > 0.0:
                dn = (d0 * ggx + d1 * ggy + d2 * ggz) / gn
                d0 -= dn * ggx
                d1 -= dn * ggy
                d2 -= dn * ggz
        ux += d0
        uy += d1
        uz += d2
    u_out[f, 0] = ux
    u_out[f, 1] = uy
    u_out[f, 2] = uz
    type_out[f] = t
    frac_out[f] = phi
    grad_out[f, 0] = ggx
    grad_out[f, 1] = ggy
    grad_out[f, 2] = ggz
    if attributes:
        omega_out[f, 0] = sox * inv
        omega_out[f, 1] = soy * inv
        omega_out[f, 2] = soz * inv
        # Eq. (14) weighted: sum W r x (v_f - v_p) / |r|^2 = (A x v_f - C) / sw
        if t == SURFACE or t == FAST_SURFACE:
            wx, wy, wz = ux, uy, uz
        else:
            wx, wy, wz = vf[f, 0], vf[f, 1], vf[f, 2]
        omega_pf_out[f, 0] = (ay * wz - az * wy - cx) * inv
        omega_pf_out[f, 1] = (az * wx - ax * wz - cy) * inv
        omega_pf_out[f, 2] = (ax * wy - ay * wx - cz) * inv


@njit_parallel(fastmath={"reassoc"})
def sample_water(xf, vf, criterion, visit, h, cell_start, origin, inv_cell, dims, table_size, water, w_full,
                 alpha, wave_only, tangential_surface, spray_fraction, bubble_fraction, fast_speed,
                 eps2, attributes, u_out, type_out, frac_out, grad_out, local_out, omega_out,
                 omega_pf_out):
    """The fused foam-water pass (module doc).

    Foam (nf rows): xf (nf, 3) float64 m; vf (nf, 3) float64 m/s, the particles'
    own velocity (Eq. 14 of spray and bubbles); criterion (nf,) int32, why each
    was born (foamfx.io.cache.BIRTH_CRITERIA; WAVE_BORN: in C*, Eq. 10); visit (m,) int64, the rows to
    process, in this order (best in half-cell order, :func:`hashgrid.half_cell_keys`:
    consecutive foam in one half-cell share one gathered candidate list); other
    rows are not written. A row's result depends neither on the order nor on
    which other rows are visited.
    Water: ``water`` (nw, WATER_COLS) float64, the packed rows of
    :func:`foamfx.kernels.foam_water.gather_water` in the grid's sorted order
    (x m, v m/s, omega rad/s, presence in [0, 1], |v_p| + h |omega_p| m/s).
    The grid (cell_start, origin, inv_cell, dims, table_size) is
    ``hashgrid.build(x_water, h)``'s: cells of edge h (1 + 1e-6), so h < cell.
    h : m, kernel support; w_full : sum of w of a full neighbourhood;
    alpha : Eq. (15); wave_only : bool, Eq. (15) on wave foam (criterion WAVE_BORN) only;
    tangential_surface : bool;
    spray_fraction, bubble_fraction : phi thresholds; fast_speed : m/s;
    eps2 : m^2, floor of |r|^2 in Eq. (14); attributes : bool, also write omega, omega_pf.

    Writes u_out (nf, 3) m/s, the base velocity plus the transfer; type_out (nf,)
    int32; frac_out (nf,) phi; grad_out (nf, 3) 1/m, grad phi; local_out (nf,)
    m/s, the largest wspeed among the neighbours; with ``attributes``:
    omega_out, omega_pf_out (nf, 3) rad/s.
    """
    nf = visit.shape[0]  # the particles to process (rows not in visit are left as they are)
    h2 = h * h
    tiny = _COINCIDENT * h2
    cell = 1.0 / inv_cell
    reach2 = cell * cell
    dense = table_size == 0
    nblocks = (nf + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for blk in prange(nblocks):
        keys = np.empty(27, dtype=np.int64)
        cand = np.empty((WATER_COLS, _CAPACITY))
        rows = np.empty(_CAPACITY, dtype=np.int64)
        cand_bits = cand.view(np.int64)
        scalar_bits = np.empty(1, dtype=np.int64)
        scalar_float = scalar_bits.view(np.float64)
        end = min(nf, (blk + 1) * hashgrid.QUERY_BLOCK)
        j = blk * hashgrid.QUERY_BLOCK
        while j < end:
            f0 = visit[j]
            hi = hashgrid.half_cell_coord(xf[f0, 0], origin[0], inv_cell)
            hj = hashgrid.half_cell_coord(xf[f0, 1], origin[1], inv_cell)
            hk = hashgrid.half_cell_coord(xf[f0, 2], origin[2], inv_cell)
            if dense and (hi < -2 or hj < -2 or hk < -2 or hi >= 2 * dims[0] + 2
                          or hj >= 2 * dims[1] + 2 or hk >= 2 * dims[2] + 2):
                # more than one cell (> h) outside the box of the water: no water within h
                _no_water(f0, attributes, u_out, type_out, frac_out, grad_out, local_out,
                          omega_out, omega_pf_out)
                j += 1
                continue
            # the run of foam in this half-cell
            stop = j + 1
            while stop < end:
                g = visit[stop]
                if (hashgrid.half_cell_coord(xf[g, 0], origin[0], inv_cell) != hi
                        or hashgrid.half_cell_coord(xf[g, 1], origin[1], inv_cell) != hj
                        or hashgrid.half_cell_coord(xf[g, 2], origin[2], inv_cell) != hk):
                    break
                stop += 1
            nb = _gather_candidates(hi, hj, hk, origin, cell, reach2, dims, table_size, keys,
                                    rows, cell_start, water, cand)
            if nb < 0:
                cand = np.empty((WATER_COLS, -nb + -nb // 2))
                rows = np.empty(cand.shape[1], dtype=np.int64)
                cand_bits = cand.view(np.int64)
                nb = _gather_candidates(hi, hj, hk, origin, cell, reach2, dims, table_size, keys,
                                        rows, cell_start, water, cand)
            for jj in range(j, stop):
                _one_foam(visit[jj], xf, vf, criterion, cand, cand_bits, nb, scalar_bits, scalar_float, h2, tiny,
                          w_full, alpha, wave_only, tangential_surface, spray_fraction, bubble_fraction,
                          fast_speed, eps2, attributes, u_out, type_out, frac_out, grad_out,
                          local_out, omega_out, omega_pf_out)
            j = stop
