"""Clump separation: shifts for the overfull cells only give the positions of the full pass.

The reference is the pass foamfx ran before issue #26: a shift row for every
particle (zero outside cells above the threshold), then x += shift.
"""

import numba
import numpy as np
import pytest

from foamfx.kernels import particles as pk
from foamfx.kernels.sorting import counting_sort
from foamfx.solver.flip import CLUMP_THRESHOLD


@numba.njit(cache=False)
def _full_pass_reference(x, cell_start, nx, ny, nz, threshold, spacing, out):
    for c in range(nx * ny * nz):
        first, last = cell_start[c], cell_start[c + 1]
        i = c // (ny * nz)
        j = (c // nz) % ny
        k = c % nz
        for p in range(first, last):
            sx = sy = sz = 0.0
            if last - first > threshold:
                for a in range(max(i - 1, 0), min(i + 2, nx)):
                    for b in range(max(j - 1, 0), min(j + 2, ny)):
                        for d in range(max(k - 1, 0), min(k + 2, nz)):
                            cc = (a * ny + b) * nz + d
                            for q in range(cell_start[cc], cell_start[cc + 1]):
                                if q == p:
                                    continue
                                rx = x[p, 0] - x[q, 0]
                                ry = x[p, 1] - x[q, 1]
                                rz = x[p, 2] - x[q, 2]
                                r = np.sqrt(rx * rx + ry * ry + rz * rz)
                                if r < spacing and r > 1e-12:
                                    push = 0.5 * (spacing - r) / r
                                    sx += push * rx
                                    sy += push * ry
                                    sz += push * rz
            out[p, 0] = sx
            out[p, 1] = sy
            out[p, 2] = sz


def _packed(shape, dx, seed):
    """Sorted particles: 8 per cell on average, a few cells packed with 20-40, duplicates too."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    x = rng.uniform(0, 1, (8 * nx * ny * nz, 3)) * np.array(shape) * dx
    for _ in range(6):
        cell = rng.integers(0, shape)
        x = np.concatenate([x, (cell + rng.uniform(0, 1, (rng.integers(20, 40), 3))) * dx, x[:2]])
    if nz == 1:
        x[:, 2] = 0.5 * dx
    keys = np.empty(len(x), dtype=np.int64)
    pk.cell_index(x, np.zeros(3), dx, nx, ny, nz, keys)
    start = np.empty(nx * ny * nz + 1, dtype=np.int64)
    order = np.empty(len(x), dtype=np.int64)
    counting_sort(keys, nx * ny * nz, start, order)
    return np.ascontiguousarray(x[order]), start


@pytest.mark.parametrize("shape", [(9, 7, 6), (10, 8, 1)])
def test_overfull_cell_shifts_move_particles_as_the_full_pass(shape):
    dx = 0.1
    x, start = _packed(shape, dx, sum(shape))
    planar = shape[2] == 1
    full = np.empty_like(x)
    _full_pass_reference(x, start, *shape, CLUMP_THRESHOLD, 0.5 * dx, full)
    if planar:
        full[:, 2] = 0.0
    expected = x + full
    counts = np.diff(start)
    cells = np.flatnonzero(counts > CLUMP_THRESHOLD).astype(np.int64)
    assert 0 < len(cells) < len(counts)
    offsets = np.concatenate([[0], np.cumsum(counts[cells])]).astype(np.int64)
    shift = np.full((offsets[-1], 3), np.nan)
    pk.clump_shifts(x, start, cells, offsets, *shape, 0.5 * dx, shift)
    moved = x.copy()
    pk.apply_clump_shifts(moved, start, cells, shift, planar)
    assert np.array_equal(moved, expected)
    assert not np.array_equal(moved, x)  # something was spread


def test_a_run_without_clumps_leaves_positions_alone():
    from helpers import SCENES, run_solver, scene_with

    solver = run_solver(scene_with(SCENES / "dam_break.toml", "tiny"), 0)
    before = solver.particles.x.copy()
    solver._separate_clumps()  # the freshly seeded block has 8 particles per cell
    assert np.array_equal(solver.particles.x, before)
