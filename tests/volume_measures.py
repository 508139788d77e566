"""Two-sided measures of a FLIP liquid's volume (used by the volume tests and by the experiments
in docs/solver.md, "Volume").

Counting particles alone cannot see volume: the sum of every block's particles is the particle
count, whatever the water does. What changes is the space they fill. Both measures here look at
that space, so they read a gain (particles spread thinner than the seeding density) as well as
a loss (particles packed denser).

- :func:`block_volume`: 2 x 2 x 2-cell blocks deep inside the water (every neighbour block at
  least half full) count as full of water whatever their particle count; every other block
  counts what its particles carry (8 per cell). Packed water needs fewer blocks than its
  particles fill at rest density, rarefied water more.
- :func:`pool_depth`: the free surface from a union-of-balls level set of the particles (radius
  √3/2 dx, the solver's), found column by column and moved down by the level set's own offset,
  which is measured on the seeded water and hardly depends on how particles are arranged
  (docs/pressure.md: +0.55 dx on a jittered lattice, +0.54 dx on random positions).
"""

import numpy as np

from foamfx.kernels.levelset import particle_levelset

BLOCK = 2
PER_CELL = 8


def block_counts(solver, block=BLOCK):
    """Particles per block of ``block``^3 cells, shape ceil(grid.shape / block)."""
    g = solver.grid
    n = -(-np.asarray(g.shape) // block)
    idx = np.floor((solver.particles.x - g.origin_array) / (block * g.dx)).astype(np.int64)
    idx = np.clip(idx, 0, n - 1)
    flat = (idx[:, 0] * n[1] + idx[:, 1]) * n[2] + idx[:, 2]
    return np.bincount(flat, minlength=int(n.prod())).reshape(tuple(n))


def block_volume(solver, block=BLOCK):
    """Liquid volume (m^3): interior blocks count whole, the others their particles' volume."""
    g = solver.grid
    counts = block_counts(solver, block)
    cells = np.minimum(block, np.asarray(g.shape))  # a 2D slab's blocks are one cell thick
    full = PER_CELL * int(np.prod(cells))
    # a block is interior when it and all 26 neighbours are at least half full; the walls count
    # as full (water resting on the floor is still interior)
    half = np.pad(counts >= full // 2, 1, constant_values=True)
    interior = np.ones(counts.shape, dtype=bool)
    for di in range(3):
        for dj in range(3):
            for dk in range(3):
                interior &= half[di:di + counts.shape[0], dj:dj + counts.shape[1], dk:dk + counts.shape[2]]
    block_volume = float(np.prod(cells)) * g.cell_volume
    return float(interior.sum() * block_volume + counts[~interior].sum() * g.cell_volume / PER_CELL)


def levelset(solver):
    """Union-of-balls level set (m) of the current particles on the solver grid."""
    g = solver.grid
    phi = np.empty(g.shape)
    particle_levelset(solver.particles.x, solver.levelset_radius, g.origin_array, g.dx, phi)
    return phi


def surface_crossings(phi, axis, origin, dx):
    """Where phi first turns >= 0 walking up ``axis`` from index 0 (m), one per grid line.

    Lines that start outside the liquid or never leave it are skipped. The crossing is linear
    between cell centres.
    """
    p = np.moveaxis(phi, axis, -1).reshape(-1, phi.shape[axis])
    inside = p < 0.0
    starts = inside[:, 0]
    first_out = np.argmin(inside, axis=1)  # first False
    ok = starts & ~inside.all(axis=1)
    rows = np.nonzero(ok)[0]
    j = first_out[rows]
    a, b = p[rows, j - 1], p[rows, j]
    return origin + (j - 1 + 0.5 + a / (a - b)) * dx


def surface_offset(solver, axis, edge):
    """How far (m) the level set's surface lies beyond a seeded water edge at ``edge`` along ``axis``.

    The median over grid lines: lines grazing the block's other faces cross early.
    """
    g = solver.grid
    crossings = surface_crossings(levelset(solver), axis, g.origin_array[axis], g.dx)
    return float(np.median(crossings) - edge)


def pool_depth(solver, offset):
    """Mean depth (m) of the pool over every column that holds water (y up)."""
    g = solver.grid
    crossings = surface_crossings(levelset(solver), 1, g.origin_array[1], g.dx)
    return float(crossings.mean() - offset - g.origin_array[1])
