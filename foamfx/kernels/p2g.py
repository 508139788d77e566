"""P2G: particle momentum onto the MAC faces, a gather over runs of face x-planes (issue #26).

Each face of component a gets ``sum_p w_pa (v_pa + c_pa . (x_face - x_p))`` and
``sum_p w_pa``, with the trilinear weights of :func:`foamfx.kernels.apic.component_stencil`
(APIC, Jiang et al. 2015; the affine term only with ``affine``).

Particles are sorted by cell with x slowest, so the particles of one cell
x-column are contiguous. A particle in column c reaches the x-planes c and
c + 1 of u (the faces normal to x) and c - 1 .. c + 1 of v and w (clamped at
the walls). One parallel iteration owns a run of face x-planes ``[lo, hi)`` of
all three components: it walks the columns lo - 1 .. hi and adds the corners
that land in its run. No two iterations write the same face, so there is no
colouring and no race; the runs hold equal shares of the particles
(:func:`plane_blocks`), so the threads stay busy wherever the water is, and
only the two columns at a run's ends are read twice.

Every face is summed by one iteration in a fixed order: the order of the
two-colour slab scatter this replaced (2-cell slabs ``[2s, 2s + 2)``, the
columns of even s first, each column in particle order, each particle's
corners in (di, dj, dk) order). The sums are therefore bit-identical to it,
whatever the runs and the thread count (tests/test_p2g.py keeps the scatter
as the reference).
"""


import numba
import numpy as np

from foamfx.core.jit import njit, njit_parallel, prange
from foamfx.kernels.apic import axis_stencil


@njit(inline="always")
def _add_corners(num, den, lo, hi, i0, i1, fx, j0, j1, fy, k0, k1, fz, vel_a, c0, c1, c2, affine,
                 offx, offy, offz, px, py, pz, ox, oy, oz, dx):
    """Add the corners with x-index in ``[lo, hi)`` of one particle's stencil of one component.

    Indices and fractions per axis from :func:`foamfx.kernels.apic.axis_stencil`; ``off*`` is the component's face
    offset in cells (0 along its normal, 0.5 across), so ``x_face - x_p`` is
    ``o + (index + off) dx - x_p`` per axis. Corners are taken in (di, dj, dk) order
    (twice where a clamp made ``i0 == i1``), as the scatter took them.
    """
    for di in range(2):
        i = i1 if di else i0
        if i < lo or i >= hi:
            continue
        wx = fx if di else 1.0 - fx
        for dj in range(2):
            j = j1 if dj else j0
            wy = fy if dj else 1.0 - fy
            for dk in range(2):
                k = k1 if dk else k0
                wz = fz if dk else 1.0 - fz
                wgt = wx * wy * wz
                if wgt == 0.0:
                    continue
                val = vel_a
                if affine:
                    val += (c0 * (ox + (i + offx) * dx - px) + c1 * (oy + (j + offy) * dx - py)
                            + c2 * (oz + (k + offz) * dx - pz))
                num[i, j, k] += wgt * val
                den[i, j, k] += wgt


def plane_blocks(cell_start, column, nplanes, nblocks=None):
    """Bounds (int64, strictly increasing, 0 .. nplanes) of at most ``nblocks`` runs of face x-planes.

    cell_start : (ncx * column + 1,) int64, the cell sort's first particle per cell;
    column : cells per x-column (ny nz); nplanes : ncx + 1, the u faces' x-planes.
    The runs hold about equal numbers of particles, so a ``prange`` over them
    keeps every thread busy however the water lies; the faces P2G computes do
    not depend on the bounds. ``nblocks`` defaults to numba's thread count.
    Plain numpy, O(ncx).
    """
    if nblocks is None:
        nblocks = numba.get_num_threads()
    ncx = nplanes - 1
    first = cell_start[np.arange(ncx + 1) * column]  # first particle of each column, then n
    targets = first[-1] * np.arange(1, nblocks) / max(nblocks, 1)
    inner = np.searchsorted(first, targets, side="right")
    return np.unique(np.concatenate([[0], np.clip(inner, 1, nplanes - 1), [nplanes]])).astype(np.int64)


@njit_parallel
def p2g(x, v, C, cell_start, bounds, affine, origin, dx,
        u_num, u_den, v_num, v_den, w_num, w_den):
    """Particle momentum and weights onto the faces, one run of face x-planes per iteration.

    x : (n, 3) float64, m, sorted by cell (flat index ``(i ny + j) nz + k``)
    v : (n, 3) float64, m/s
    C : (n, 3, 3) float32, 1/s, affine velocity gradient (read only when ``affine``;
        a zero broadcast view where it is dropped)
    cell_start : (nx ny nz + 1,) int64, first particle of each cell
    bounds : (nblocks + 1,) int64, iteration b owns the x-planes ``bounds[b] : bounds[b + 1]``
        (:func:`plane_blocks`; any strictly increasing 0 .. nx + 1 gives the same faces)
    origin : (3,) float64, m; dx : m
    u_*, v_*, w_* : (nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1) float64,
        overwritten: ``*_num`` momentum-weighted sums (m/s), ``*_den`` weight sums
        (velocity = num / den where den > 0, :func:`foamfx.kernels.apic.normalise_faces`)
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    ncx, ny, nz = v_num.shape[0], u_num.shape[1], u_num.shape[2]
    column = ny * nz
    for b in prange(bounds.shape[0] - 1):
        lo, hi = bounds[b], bounds[b + 1]
        for i in range(lo, hi):
            u_num[i, :, :] = 0.0
            u_den[i, :, :] = 0.0
            if i < ncx:
                v_num[i, :, :] = 0.0
                v_den[i, :, :] = 0.0
                w_num[i, :, :] = 0.0
                w_den[i, :, :] = 0.0
        # the planes' columns lo - 1 .. hi, in the scatter's order: even 2-cell slabs first
        for colour in range(2):
            for c in range(max(lo - 1, 0), min(hi + 1, ncx)):
                if (c // 2) % 2 != colour:
                    continue
                for p in range(cell_start[c * column], cell_start[(c + 1) * column]):
                    px, py, pz = x[p, 0], x[p, 1], x[p, 2]
                    qx = (px - ox) / dx
                    qy = (py - oy) / dx
                    qz = (pz - oz) / dx
                    # per axis: the stencil along a component's normal (n) and across it (s)
                    ni0, ni1, nfx = axis_stencil(qx - 0.0, ncx + 1)
                    si0, si1, sfx = axis_stencil(qx - 0.5, ncx)
                    nj0, nj1, nfy = axis_stencil(qy - 0.0, ny + 1)
                    sj0, sj1, sfy = axis_stencil(qy - 0.5, ny)
                    nk0, nk1, nfz = axis_stencil(qz - 0.0, nz + 1)
                    sk0, sk1, sfz = axis_stencil(qz - 0.5, nz)
                    _add_corners(u_num, u_den, lo, hi, ni0, ni1, nfx, sj0, sj1, sfy, sk0, sk1, sfz,
                                 v[p, 0], C[p, 0, 0], C[p, 0, 1], C[p, 0, 2], affine, 0.0, 0.5, 0.5,
                                 px, py, pz, ox, oy, oz, dx)
                    _add_corners(v_num, v_den, lo, hi, si0, si1, sfx, nj0, nj1, nfy, sk0, sk1, sfz,
                                 v[p, 1], C[p, 1, 0], C[p, 1, 1], C[p, 1, 2], affine, 0.5, 0.0, 0.5,
                                 px, py, pz, ox, oy, oz, dx)
                    _add_corners(w_num, w_den, lo, hi, si0, si1, sfx, sj0, sj1, sfy, nk0, nk1, nfz,
                                 v[p, 2], C[p, 2, 0], C[p, 2, 1], C[p, 2, 2], affine, 0.5, 0.5, 0.0,
                                 px, py, pz, ox, oy, oz, dx)
