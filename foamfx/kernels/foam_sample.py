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
"""

import numpy as np

from foamfx._jit import njit_inline, njit_parallel, prange
from foamfx.kernels import hashgrid

#: foamfx.cache.FOAM_TYPES, repeated as constants the kernels can fold.
SPRAY, SURFACE, WAVE, BUBBLE = 0, 1, 2, 3

#: |r|^2 below this fraction of h^2 counts as coincident: the particle adds
#: weight and velocity but no lever arm (Eq. 14 is undefined at r = 0).
_COINCIDENT = 1e-20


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


#: Columns of the candidate buffer: x, y, z, v (3), omega (3), presence, |v| + h |omega|.
_BUF_COLS = 11


@njit_inline
def _gather_candidates(cx, cy, cz, cell, h2, keys, nk, cell_start, points_sorted, wv, womega,
                       wpresence, wspeed, buf):
    """Copy the water rows that can lie within h of the cell [c, c + cell)^3 into ``buf``.

    buf : (_BUF_COLS, capacity) float64, one row per quantity (contiguous candidates).

    Returns the row count, or -(needed rows) when ``buf`` is too small.
    Rows with zero presence or farther than h from the cell box are skipped.
    """
    total = 0
    for m in range(nk):
        total += cell_start[keys[m] + 1] - cell_start[keys[m]]
    if total > buf.shape[1]:
        return -total
    count = 0
    for m in range(nk):
        key = keys[m]
        for s in range(cell_start[key], cell_start[key + 1]):
            if wpresence[s] <= 0.0:
                continue
            px, py, pz = points_sorted[s, 0], points_sorted[s, 1], points_sorted[s, 2]
            # squared distance from the point to the cell box
            ex = max(cx - px, 0.0, px - cx - cell)
            ey = max(cy - py, 0.0, py - cy - cell)
            ez = max(cz - pz, 0.0, pz - cz - cell)
            if ex * ex + ey * ey + ez * ez >= h2:
                continue
            buf[0, count] = px
            buf[1, count] = py
            buf[2, count] = pz
            for a in range(3):
                buf[3 + a, count] = wv[s, a]
                buf[6 + a, count] = womega[s, a]
            buf[9, count] = wpresence[s]
            buf[10, count] = wspeed[s]
            count += 1
    return count


@njit_inline
def _one_foam(f, xf, vf, buf, rel, corner, nb, near, dist2, h2, tiny, w_full, alpha, wave_only, tangential_surface,
              spray_fraction, bubble_fraction, wave_speed, eps2, attributes, u_out, type_out,
              frac_out, grad_out, local_out, omega_out, omega_pf_out):
    """Sums over the candidate buffer and the outputs of foam particle f (see sample_water)."""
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
    sox = 0.0
    soy = 0.0
    soz = 0.0
    ax = 0.0  # sum w r / max(|r|^2, eps2)
    ay = 0.0
    az = 0.0
    cx = 0.0  # sum w (r x v_p) / max(|r|^2, eps2)
    cy = 0.0
    cz = 0.0
    local = 0.0
    # pass 1: the candidates within h (a tight, branch-light loop)
    # in float32, relative to the cell corner: 8 lanes per vector (a point this close to h
    # that float32 misjudges it has weight ~1e-7 either way; pass 2 clamps q at 0)
    qx = np.float32(fx - corner[0])
    qy = np.float32(fy - corner[1])
    qz = np.float32(fz - corner[2])
    px = rel[0]
    py = rel[1]
    pz = rel[2]
    for i in range(nb):  # vectorises: no branch
        rx = qx - px[i]
        ry = qy - py[i]
        rz = qz - pz[i]
        dist2[i] = rx * rx + ry * ry + rz * rz
    nn = 0
    h2f = np.float32(h2)
    for i in range(nb):  # branch-free compaction: always store, advance when inside
        near[nn] = i
        nn += dist2[i] < h2f
    # pass 2: the sums over the neighbours
    for k in range(nn):
        i = near[k]
        rx = fx - buf[0, i]
        ry = fy - buf[1, i]
        rz = fz - buf[2, i]
        r2 = rx * rx + ry * ry + rz * rz
        pres = buf[9, i]
        q = max(1.0 - r2 * inv_h2, 0.0)
        gq = pres * q * q  # d w / d x_f = -6 pres q^2 r / h^2
        w = gq * q
        vx, vy, vz = buf[3, i], buf[4, i], buf[5, i]
        ox, oy, oz = buf[6, i], buf[7, i], buf[8, i]
        sw += w
        svx += w * vx
        svy += w * vy
        svz += w * vz
        gx += gq * rx
        gy += gq * ry
        gz += gq * rz
        local = max(local, buf[10, i])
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
    if attributes:
        for k in range(nn):
            i = near[k]
            rx = fx - buf[0, i]
            ry = fy - buf[1, i]
            rz = fz - buf[2, i]
            r2 = rx * rx + ry * ry + rz * rz
            q = max(1.0 - r2 * inv_h2, 0.0)
            w = buf[9, i] * q * q * q
            vx, vy, vz = buf[3, i], buf[4, i], buf[5, i]
            sox += w * buf[6, i]
            soy += w * buf[7, i]
            soz += w * buf[8, i]
            we = w / max(r2, eps2)
            ax += we * rx
            ay += we * ry
            az += we * rz
            cx += we * (ry * vz - rz * vy)
            cy += we * (rz * vx - rx * vz)
            cz += we * (rx * vy - ry * vx)
    local_out[f] = local
    if sw <= 0.0:
        # no water within h: spray, nothing to follow
        type_out[f] = SPRAY
        frac_out[f] = 0.0
        for a in range(3):
            u_out[f, a] = 0.0
            grad_out[f, a] = 0.0
            if attributes:
                omega_out[f, a] = 0.0
                omega_pf_out[f, a] = 0.0
        return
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
    elif ux * ux + uy * uy + uz * uz >= wave_speed * wave_speed:
        t = WAVE
    else:
        t = SURFACE
    transfer = alpha > 0.0 and t != SPRAY and (t == WAVE or not wave_only)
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
        if t == SURFACE or t == WAVE:
            wx, wy, wz = ux, uy, uz
        else:
            wx, wy, wz = vf[f, 0], vf[f, 1], vf[f, 2]
        omega_pf_out[f, 0] = (ay * wz - az * wy - cx) * inv
        omega_pf_out[f, 1] = (az * wx - ax * wz - cy) * inv
        omega_pf_out[f, 2] = (ax * wy - ay * wx - cz) * inv


@njit_parallel
def sample_water(xf, vf, visit, h, rings, cell_start, order, points_sorted, origin, inv_cell, dims,
                 table_size, wv, womega, wpresence, wspeed, w_full, alpha, wave_only,
                 tangential_surface, spray_fraction, bubble_fraction, wave_speed, eps2, attributes,
                 u_out, type_out, frac_out, grad_out, local_out, omega_out, omega_pf_out):
    """The fused foam-water pass (module doc).

    Foam (nf rows): xf (nf, 3) float64 m; vf (nf, 3) float64 m/s, the particles'
    own velocity (Eq. 14 of spray and bubbles); visit (m,) int64, the rows to
    process, in this order (sorted by grid cell: consecutive foam in one cell
    share one gathered list of water candidates); other rows are not written.
    Water (nw rows, in the grid's sorted order, i.e. row s is point
    ``points_sorted[s]``): wv (nw, 3) m/s; womega (nw, 3) rad/s; wpresence (nw,)
    in [0, 1]; wspeed (nw,) m/s = |v_p| + h |omega_p|.
    The grid arrays are ``hashgrid.build(x_water, h).kernel_args()`` (``order``
    unused: the water rows are already sorted); rings = grid.rings(h).
    h : m, kernel support; w_full : sum of w of a full neighbourhood;
    alpha : Eq. (15); wave_only, tangential_surface : bool;
    spray_fraction, bubble_fraction : phi thresholds; wave_speed : m/s;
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
    side = 2 * rings + 1
    nblocks = (nf + hashgrid.QUERY_BLOCK - 1) // hashgrid.QUERY_BLOCK
    for blk in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        buf = np.empty((_BUF_COLS, 1024))
        near = np.empty(1024, dtype=np.int64)
        dist2 = np.empty(1024, dtype=np.float32)
        rel = np.empty((3, 1024), dtype=np.float32)
        corner = np.empty(3)
        end = min(nf, (blk + 1) * hashgrid.QUERY_BLOCK)
        j = blk * hashgrid.QUERY_BLOCK
        while j < end:
            f0 = visit[j]
            ci = hashgrid.cell_coord(xf[f0, 0], origin[0], inv_cell)
            cj = hashgrid.cell_coord(xf[f0, 1], origin[1], inv_cell)
            ck = hashgrid.cell_coord(xf[f0, 2], origin[2], inv_cell)
            # the run of foam in this cell
            stop = j + 1
            while stop < end:
                g = visit[stop]
                if (hashgrid.cell_coord(xf[g, 0], origin[0], inv_cell) != ci
                        or hashgrid.cell_coord(xf[g, 1], origin[1], inv_cell) != cj
                        or hashgrid.cell_coord(xf[g, 2], origin[2], inv_cell) != ck):
                    break
                stop += 1
            nk = hashgrid.stencil_keys(xf[f0, 0], xf[f0, 1], xf[f0, 2], origin, inv_cell, dims,
                                       table_size, rings, keys)
            bx0 = origin[0] + ci * cell
            by0 = origin[1] + cj * cell
            bz0 = origin[2] + ck * cell
            nb = _gather_candidates(bx0, by0, bz0, cell, h2, keys, nk, cell_start, points_sorted,
                                    wv, womega, wpresence, wspeed, buf)
            if nb < 0:
                buf = np.empty((_BUF_COLS, -nb + -nb // 2))
                near = np.empty(buf.shape[1], dtype=np.int64)
                dist2 = np.empty(buf.shape[1], dtype=np.float32)
                rel = np.empty((3, buf.shape[1]), dtype=np.float32)
                nb = _gather_candidates(bx0, by0, bz0, cell, h2, keys, nk, cell_start,
                                        points_sorted, wv, womega, wpresence, wspeed, buf)
            corner[0] = bx0
            corner[1] = by0
            corner[2] = bz0
            for i in range(nb):
                rel[0, i] = buf[0, i] - bx0
                rel[1, i] = buf[1, i] - by0
                rel[2, i] = buf[2, i] - bz0
            for jj in range(j, stop):
                _one_foam(visit[jj], xf, vf, buf, rel, corner, nb, near, dist2, h2, tiny, w_full, alpha, wave_only,
                          tangential_surface, spray_fraction, bubble_fraction, wave_speed, eps2,
                          attributes, u_out, type_out, frac_out, grad_out, local_out, omega_out,
                          omega_pf_out)
            j = stop
