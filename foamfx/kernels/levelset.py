"""Liquid level set from particles and cell classification (grid side of FLIP).

The liquid surface is the zero crossing of ``phi``, sampled at cell centres
(see :mod:`foamfx.core.grid`): for each cell centre ``x_c``

    phi(x_c) = min over particles p in the 3x3x3 neighbouring cells of |x_c - x_p| - radius

clamped to at most ``3 * dx`` (that is also the value of cells with no particle
nearby). ``phi < 0`` is inside the liquid. This is the "union of spheres" level
set of Zhu & Bridson without position averaging; the free-surface pressure
boundary condition (ghost fluid, :mod:`foamfx.kernels.pressure`) reads it.

Particle binning convention (shared with the lead's counting sort): the cell of
a particle is ``floor((x - origin) / dx)`` clamped to the grid, flat index
``c = (i * ny + j) * nz + k``, and the particles of cell ``c`` are
``x[cell_start[c]:cell_start[c + 1]]``. The gather kernel prunes neighbour cells
by their box distance, which is exact for this binning (a clamped particle
outside the domain is never closer than its cell's box).

Parallel kernels here write one output cell per iteration; results do not
depend on the thread count.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange
from foamfx.core.grid import AIR, FLUID, SOLID

#: Cells farther than this (in cells) from every particle get ``phi = PHI_FAR * dx``.
PHI_FAR = 3.0


@njit
def bin_particles(x, origin, dx, nx, ny, nz, cell_start_out, order_out):
    """Counting sort of particles by cell (serial, stable, deterministic).

    x : (n, 3) float64, m. origin : (3,) float64, m. dx : float, m.
    cell_start_out : (nx*ny*nz + 1,) int64, written: particles of flat cell c are
    ``order_out[cell_start_out[c]:cell_start_out[c+1]]``.
    order_out : (n,) int64, written: particle indices sorted by cell, stable.
    """
    n = x.shape[0]
    ncell = nx * ny * nz
    cell_of = np.empty(n, dtype=np.int64)
    for c in range(ncell + 1):
        cell_start_out[c] = 0
    for p in range(n):
        i = min(max(int(math.floor((x[p, 0] - origin[0]) / dx)), 0), nx - 1)
        j = min(max(int(math.floor((x[p, 1] - origin[1]) / dx)), 0), ny - 1)
        k = min(max(int(math.floor((x[p, 2] - origin[2]) / dx)), 0), nz - 1)
        c = (i * ny + j) * nz + k
        cell_of[p] = c
        cell_start_out[c + 1] += 1
    for c in range(ncell):
        cell_start_out[c + 1] += cell_start_out[c]
    fill = cell_start_out[:ncell].copy()
    for p in range(n):
        c = cell_of[p]
        order_out[fill[c]] = p
        fill[c] += 1


@njit_inline
def _nearest_in_range(x, start, stop, cx, cy, cz, best2):
    """Smallest squared distance from (cx, cy, cz) to x[start:stop], or best2 if none is closer."""
    for p in range(start, stop):
        ex = x[p, 0] - cx
        ey = x[p, 1] - cy
        ez = x[p, 2] - cz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < best2:
            best2 = d2
    return best2


@njit_parallel
def particle_levelset_sorted(x, cell_start, radius, origin, dx, phi_out):
    """Liquid signed distance at cell centres from cell-sorted particles.

    x : (n, 3) float64, m, sorted by cell (see module docstring).
    cell_start : (nx*ny*nz + 1,) int64, particle ranges per flat cell.
    radius : float, m, particle radius subtracted from the distance.
    origin : (3,) float64, m. dx : float, m.
    phi_out : (nx, ny, nz) float64, m, written: min(|x_c - x_p|) - radius over the
    particles of the 3x3x3 neighbouring cells, at most ``PHI_FAR * dx``.

    Parallel over x-slabs (gather: one write per cell). The 3x3x3 block is read
    as 9 rows of 3 cells along k (one contiguous particle range each). The own
    cell goes first: a particle closer than dx/2 can't be beaten by any other
    cell, and the 4 diagonal rows are skipped when one closer than dx/sqrt(2)
    is known, so interior cells usually read only their own particles.
    """
    nx, ny, nz = phi_out.shape
    far = PHI_FAR * dx
    half2 = 0.25 * dx * dx
    for i in prange(nx):
        cx = origin[0] + (i + 0.5) * dx
        for j in range(ny):
            cy = origin[1] + (j + 0.5) * dx
            for k in range(nz):
                cz = origin[2] + (k + 0.5) * dx
                c = (i * ny + j) * nz + k
                best2 = _nearest_in_range(x, cell_start[c], cell_start[c + 1], cx, cy, cz,
                                          (far + radius) * (far + radius))
                k0 = max(k - 1, 0)
                k1 = min(k + 1, nz - 1)
                for diagonal in range(2):
                    # Rows with |di| + |dj| <= 1 first, then the 4 diagonal rows.
                    if best2 <= half2 * (1 + diagonal):
                        break
                    for di in range(-1, 2):
                        ii = i + di
                        if ii < 0 or ii >= nx:
                            continue
                        for dj in range(-1, 2):
                            jj = j + dj
                            if jj < 0 or jj >= ny or (abs(di) + abs(dj) == 2) != (diagonal == 1):
                                continue
                            row = (ii * ny + jj) * nz
                            best2 = _nearest_in_range(x, cell_start[row + k0], cell_start[row + k1 + 1],
                                                      cx, cy, cz, best2)
                phi = math.sqrt(best2) - radius
                phi_out[i, j, k] = phi if phi < far else far


def particle_levelset(x, radius, origin, dx, phi_out):
    """Liquid signed distance at cell centres from particles in any order.

    Same result as :func:`particle_levelset_sorted`; bins the particles first
    with :func:`bin_particles` (serial counting sort, allocates (n,) and
    (ncell+1,) int64 work arrays). Use the sorted variant when the particles
    are already sorted by cell.

    x : (n, 3) float64, m. radius : float, m. origin : (3,) float64, m.
    dx : float, m. phi_out : (nx, ny, nz) float64, m, written.
    """
    nx, ny, nz = phi_out.shape
    x = np.ascontiguousarray(x, dtype=np.float64)
    origin = np.ascontiguousarray(origin, dtype=np.float64)
    cell_start = np.empty(nx * ny * nz + 1, dtype=np.int64)
    order = np.empty(x.shape[0], dtype=np.int64)
    bin_particles(x, origin, float(dx), nx, ny, nz, cell_start, order)
    particle_levelset_sorted(x[order], cell_start, float(radius), origin, float(dx), phi_out)


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def classify_cells(phi, solid_phi, cell_type_out):
    """Cell types from the liquid and solid level sets.

    phi : (nx, ny, nz) float64, m, liquid signed distance (negative inside).
    solid_phi : (nx, ny, nz) float64, m, solid signed distance (negative inside).
    cell_type_out : (nx, ny, nz) int8, written: SOLID where solid_phi < 0,
    else FLUID where phi < 0, else AIR.
    """
    nx, ny, nz = phi.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if solid_phi[i, j, k] < 0.0:
                    cell_type_out[i, j, k] = SOLID
                elif phi[i, j, k] < 0.0:
                    cell_type_out[i, j, k] = FLUID
                else:
                    cell_type_out[i, j, k] = AIR
