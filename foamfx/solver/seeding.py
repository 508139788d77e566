"""Seeding particles: 8 per cell, stratified 2x2x2 and jittered from a seeded RNG."""

import numpy as np

_STRATA = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(1, 8, 3)


def cells_in_box(lower, upper, grid):
    """Integer (m, 3) indices of the grid cells overlapping the box [lower, upper] (m)."""
    origin = grid.origin_array
    lo = np.maximum(np.floor((np.asarray(lower) - origin) / grid.dx).astype(np.int64), 0)
    hi = np.minimum(np.ceil((np.asarray(upper) - origin) / grid.dx).astype(np.int64), grid.shape)
    if grid.is_2d:
        lo[2], hi[2] = 0, 1
    if np.any(hi <= lo):
        return np.zeros((0, 3), dtype=np.int64)
    axes = [np.arange(lo[a], hi[a]) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def samples_in_cells(cells, grid, rng, jitter=0.3):
    """8 jittered samples per cell of ``cells`` (m, 3) int -> (8 m, 3) float64 positions (m).

    One sample per octant of each cell, at the octant's centre plus a uniform
    random offset of ``jitter`` times the octant's width (1: anywhere in the
    octant; 0: a regular lattice, which aliases in FLIP). The default 0.3 keeps
    a still free surface within +-0.04 dx of flat, so a pool at rest stays at rest.
    In a 2D slab run every sample is put on the mid-plane.
    """
    jitter = 0.5 + jitter * (rng.random((cells.shape[0], 8, 3)) - 0.5)
    points = grid.origin_array + (cells.reshape(-1, 1, 3) + 0.5 * (_STRATA + jitter)) * grid.dx
    points = points.reshape(-1, 3)
    if grid.is_2d:
        points[:, 2] = grid.mid_plane_z()
    return points


def cell_centers(cells, grid):
    return grid.origin_array + (cells + 0.5) * grid.dx


def flat_index(cells, grid):
    return (cells[:, 0] * grid.ny + cells[:, 1]) * grid.nz + cells[:, 2]
