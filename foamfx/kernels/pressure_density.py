"""Particle density on the grid: the right-hand side of the density projection.

The pressure solve keeps the grid velocity divergence-free, which only stops the
particle density from *changing*; what FLIP already did to it (particles packed
at the floor, spread in thin sheets) it never sees. The density projection
(Kugelstadt et al. 2019, "Implicit Density Projection for Volume Conserving
Liquids") measures that error from the particles and removes it with a second
Poisson solve on the pressure system (docs/pressure.md, "Density projection").

Density is the P2G weight sum the transfer already computes: each face's ``den``
is sum_p w(x_p - x_face) with the trilinear tent of the velocity transfer, 8 at the
seeding density. A cell's relative density is the mean of its six faces over 8:

    rho_c = (sum over the 6 faces of den_f) / (6 * 8)            (1 at rest density)

A face on a wall or against a SOLID cell has no particles on its far side, so its
weight sum counts twice (mirror images in the wall; the stencil's clamping already
folds the faces along the wall): water resting on the floor reads 1, not 0.92.

Near the free surface the tent reaches past the water and reads less than 1 however
full the cell is (about 0.2 in the level set's FLUID layer above the particles and
0.85 in the top layer of water). Cells within ``reach`` cells of an AIR cell
(Chebyshev distance; the solver uses 2) are therefore left out: deviation 0.
Everywhere deeper the deviation counts both ways, so the correction fills rarefied
water as well as spreading packed water.
"""

from foamfx.core.jit import njit_inline, njit_parallel, prange
from foamfx.core.grid import AIR, FLUID, SOLID
from foamfx.core import constants

#: Particles per cell at the seeding density (2 x 2 x 2).
PARTICLES_PER_CELL = float(constants.PARTICLES_PER_CELL)


@njit_parallel
def near_air(cell_type, reach, scratch, out):
    """1 where an AIR cell lies within Chebyshev distance ``reach`` (cells), else 0.

    cell_type : (nx, ny, nz) int8. scratch, out : (nx, ny, nz) uint8, written (out is the
    result). A box dilation done one axis at a time, inner loops along contiguous k.
    """
    nx, ny, nz = cell_type.shape
    for i in prange(nx):  # along x: out = any AIR in the x-window
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = 0
        for a in range(max(i - reach, 0), min(i + reach + 1, nx)):
            for j in range(ny):
                for k in range(nz):
                    if cell_type[a, j, k] == AIR:
                        out[i, j, k] = 1
    for i in prange(nx):  # along y
        for j in range(ny):
            for k in range(nz):
                scratch[i, j, k] = 0
            for b in range(max(j - reach, 0), min(j + reach + 1, ny)):
                for k in range(nz):
                    scratch[i, j, k] |= out[i, b, k]
    for i in prange(nx):  # along z
        for j in range(ny):
            for k in range(nz):
                hit = 0
                for d in range(max(k - reach, 0), min(k + reach + 1, nz)):
                    hit |= scratch[i, j, d]
                out[i, j, k] = hit


@njit_parallel
def density_deviation(u_den, v_den, w_den, cell_type, surface, limit, dev_out):
    """Relative particle density minus 1 of every FLUID cell away from the surface.

    u_den, v_den, w_den : face-shaped float64, sums of trilinear weights (the P2G
    denominators). cell_type : (nx, ny, nz) int8. surface : (nx, ny, nz) uint8, 1 near
    the free surface (:func:`near_air`), where the deviation is set to 0. limit : largest
    |deviation| kept (a packed clump is spread over several substeps).
    dev_out : (nx, ny, nz) float64, written, dimensionless; 0 outside FLUID cells.
    """
    nx, ny, nz = cell_type.shape
    norm = 1.0 / (6.0 * PARTICLES_PER_CELL)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if cell_type[i, j, k] != FLUID or surface[i, j, k]:
                    dev_out[i, j, k] = 0.0
                    continue
                total = 0.0
                for side in range(2):
                    step = 2 * side - 1
                    total += _mirrored(u_den[i + side, j, k], cell_type, i + step, j, k)
                    total += _mirrored(v_den[i, j + side, k], cell_type, i, j + step, k)
                    total += _mirrored(w_den[i, j, k + side], cell_type, i, j, k + step)
                dev_out[i, j, k] = min(max(total * norm - 1.0, -limit), limit)


@njit_inline
def _mirrored(den, cell_type, oi, oj, ok):
    """A face's weight sum, doubled when the cell across it is a wall or SOLID."""
    nx, ny, nz = cell_type.shape
    if oi < 0 or oi >= nx or oj < 0 or oj >= ny or ok < 0 or ok >= nz or cell_type[oi, oj, ok] == SOLID:
        return 2.0 * den
    return den


@njit_parallel
def add_scaled(src, scale, dst):
    """dst += scale * src, elementwise (3D float64 arrays of one shape)."""
    nx, ny, nz = dst.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                dst[i, j, k] += scale * src[i, j, k]
