"""Uniform-grid neighbour search (foamfx.kernels.hashgrid) against brute force."""

import numpy as np
import pytest

from foamfx.kernels import hashgrid


def brute_lists(points, queries, radius):
    """Sorted neighbour indices of each query, |q - p| < radius, same arithmetic as the kernels."""
    dx = queries[:, None, 0] - points[None, :, 0]
    dy = queries[:, None, 1] - points[None, :, 1]
    dz = queries[:, None, 2] - points[None, :, 2]
    inside = dx * dx + dy * dy + dz * dz < radius * radius
    return [np.nonzero(row)[0] for row in inside]


def check_against_brute(points, queries, radius, mode, build_radius=None):
    grid = hashgrid.build(points, radius if build_radius is None else build_radius, mode=mode)
    expected = brute_lists(points, queries, radius)
    counts = hashgrid.count_neighbours(grid, queries, radius)
    offsets, indices = hashgrid.neighbour_pairs(grid, queries, radius)
    assert counts.tolist() == [len(e) for e in expected]
    assert offsets[0] == 0 and np.array_equal(np.diff(offsets), counts)
    for q, e in enumerate(expected):
        assert np.array_equal(indices[offsets[q]:offsets[q + 1]], e)
    return grid, counts


@pytest.mark.parametrize("mode", ["dense", "hashed"])
@pytest.mark.parametrize("radius", [0.03, 0.08, 0.21])
def test_random_points_and_foreign_queries_match_brute_force(mode, radius):
    rng = np.random.default_rng(7)
    points = rng.random((1500, 3)) * [1.0, 0.6, 0.8] + [5.0, -2.0, 0.3]
    # queries not in the set, some outside the points' bounding box
    queries = rng.random((400, 3)) * [1.4, 1.0, 1.2] + [4.8, -2.2, 0.1]
    grid, counts = check_against_brute(points, queries, radius, mode)
    assert grid.hashed == (mode == "hashed")
    assert counts.sum() > 0


@pytest.mark.parametrize("mode", ["dense", "hashed"])
def test_points_queried_count_themselves(mode):
    rng = np.random.default_rng(3)
    points = rng.random((600, 3))
    grid, counts = check_against_brute(points, points, 0.1, mode)
    assert (counts >= 1).all()


@pytest.mark.parametrize("mode", ["dense", "hashed"])
def test_points_on_cell_borders(mode):
    """A lattice with spacing equal to the radius: every point sits on cell borders and
    nearest neighbours are exactly one radius away (excluded, strict <)."""
    radius = 0.1
    axis = np.arange(-3, 4) * radius
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    half = np.arange(-7, 8) * 0.5 * radius  # queries on borders and cell middles
    queries = np.stack(np.meshgrid(half, half[::2], half[1::3], indexing="ij"), -1).reshape(-1, 3)
    for r in (radius, radius * (1 + 1e-12), radius * 1.5):
        check_against_brute(points, queries, r, mode, build_radius=radius)
        check_against_brute(points, points, r, mode, build_radius=radius)


@pytest.mark.parametrize("mode", ["dense", "hashed"])
def test_query_radius_larger_than_cells(mode):
    rng = np.random.default_rng(11)
    points = rng.random((800, 3))
    queries = rng.random((200, 3)) * 1.2 - 0.1
    check_against_brute(points, queries, 0.17, mode, build_radius=0.05)


def test_auto_mode_hashes_sparse_far_apart_points_and_stays_exact():
    rng = np.random.default_rng(5)
    clusters = rng.random((3, 3)) * 500.0
    points = (clusters[rng.integers(0, 3, 900)] + rng.random((900, 3)) * 0.2)
    queries = points[::7] + rng.normal(scale=0.02, size=points[::7].shape)
    grid, _ = check_against_brute(points, queries, 0.05, "auto")
    assert grid.hashed
    dense_grid = hashgrid.build(rng.random((100, 3)), 0.1)
    assert not dense_grid.hashed


def test_sort_is_stable_and_deterministic():
    rng = np.random.default_rng(2)
    points = np.floor(rng.random((3000, 3)) * 4) * 0.25 + 0.1  # many points per cell
    a = hashgrid.build(points, 0.25)
    b = hashgrid.build(points.copy(), 0.25)
    assert np.array_equal(a.order, b.order) and np.array_equal(a.cell_start, b.cell_start)
    for c in range(a.cell_start.shape[0] - 1):
        run = a.order[a.cell_start[c]:a.cell_start[c + 1]]
        assert np.all(np.diff(run) > 0)  # ties keep input order
    assert np.array_equal(a.points_sorted, points[a.order])
    assert sorted(a.order.tolist()) == list(range(points.shape[0]))


def test_empty_grid_non_finite_queries_and_bad_input():
    empty = hashgrid.build(np.zeros((0, 3)), 0.1)
    assert hashgrid.count_neighbours(empty, np.zeros((4, 3)), 0.1).tolist() == [0] * 4
    offsets, indices = hashgrid.neighbour_pairs(empty, np.zeros((2, 3)), 0.1)
    assert offsets.tolist() == [0, 0, 0] and indices.size == 0
    grid = hashgrid.build(np.zeros((5, 3)), 0.1)
    q = np.array([[np.nan, 0, 0], [np.inf, 0, 0], [0, 0, 0], [1e300, -1e300, 0]])
    assert hashgrid.count_neighbours(grid, q, 0.1).tolist() == [0, 0, 5, 0]
    with pytest.raises(ValueError, match="radius"):
        hashgrid.build(np.zeros((5, 3)), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        hashgrid.build(np.full((5, 3), np.nan), 0.1)
