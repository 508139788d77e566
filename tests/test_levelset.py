"""Particle level set, cell classification, face validity and velocity extrapolation."""

import numpy as np
import pytest

from foamfx.core.grid import AIR, FLUID, SOLID, MacGrid
from foamfx.kernels.extrapolate import extrapolate_velocity, valid_faces
from foamfx.kernels.levelset import (PHI_FAR, bin_particles, classify_cells,
                                     particle_levelset, particle_levelset_sorted)


def reference_levelset(x, radius, grid):
    """NumPy brute force: min over particles in the 3x3x3 neighbouring cells, clamped."""
    cells = np.clip(np.floor((x - grid.origin_array) / grid.dx).astype(int), 0, np.array(grid.shape) - 1)
    centres = grid.cell_centers()
    phi = np.empty(grid.shape)
    for index in np.ndindex(*grid.shape):
        near = np.all(np.abs(cells - np.array(index)) <= 1, axis=1)
        dist = np.linalg.norm(x[near] - centres[index], axis=1)
        phi[index] = (dist.min() if near.any() else np.inf) - radius
    return np.minimum(phi, PHI_FAR * grid.dx)


def test_single_particle_levelset_is_distance_minus_radius():
    grid = MacGrid((9, 8, 7), 0.1, origin=(-0.3, 0.2, 0.0))
    x = np.array([[0.13, 0.61, 0.33]])
    radius = 0.06
    phi = np.empty(grid.shape)
    particle_levelset(x, radius, grid.origin_array, grid.dx, phi)

    dist = np.linalg.norm(grid.cell_centers() - x[0], axis=-1)
    home = np.floor((x[0] - grid.origin_array) / grid.dx).astype(int)
    index = np.stack(np.meshgrid(*[np.arange(s) for s in grid.shape], indexing="ij"), axis=-1)
    near = np.all(np.abs(index - home) <= 1, axis=-1)
    assert near.sum() == 27
    assert np.allclose(phi[near], dist[near] - radius, rtol=0, atol=1e-14)
    assert np.all(phi[~near] == PHI_FAR * grid.dx)
    assert phi[tuple(home)] < 0.0 and phi.min() == phi[tuple(home)]


@pytest.mark.parametrize("count", [400, 4000])  # sparse, and dense enough to prune neighbours
def test_sorted_and_unsorted_levelset_match_brute_force(count):
    grid = MacGrid((10, 9, 8), 0.05)
    rng = np.random.default_rng(count)
    x = rng.uniform(-0.02, 0.52, (count, 3))  # a few outside the box: clamped into edge cells
    x[:, 1] *= 0.6
    radius = 0.6 * grid.dx
    expected = reference_levelset(x, radius, grid)

    phi = np.empty(grid.shape)
    particle_levelset(x, radius, grid.origin_array, grid.dx, phi)
    assert np.allclose(phi, expected, rtol=0, atol=1e-14)

    cell_start = np.empty(grid.nx * grid.ny * grid.nz + 1, dtype=np.int64)
    order = np.empty(len(x), dtype=np.int64)
    bin_particles(x, grid.origin_array, grid.dx, *grid.shape, cell_start, order)
    flat = np.ravel_multi_index(
        np.clip(np.floor(x / grid.dx).astype(int), 0, np.array(grid.shape) - 1).T, grid.shape)
    assert np.array_equal(order, np.argsort(flat, kind="stable"))
    assert np.array_equal(np.diff(cell_start), np.bincount(flat, minlength=grid.nx * grid.ny * grid.nz))
    phi_sorted = np.empty(grid.shape)
    particle_levelset_sorted(np.ascontiguousarray(x[order]), cell_start, radius,
                             grid.origin_array, grid.dx, phi_sorted)
    assert np.array_equal(phi_sorted, phi)


def test_classification_solid_then_fluid_then_air():
    rng = np.random.default_rng(1)
    phi = rng.normal(size=(6, 5, 4))
    solid_phi = rng.normal(size=(6, 5, 4))
    cell_type = np.empty((6, 5, 4), dtype=np.int8)
    classify_cells(phi, solid_phi, cell_type)
    expected = np.where(solid_phi < 0, SOLID, np.where(phi < 0, FLUID, AIR))
    assert np.array_equal(cell_type, expected)


def test_valid_faces_touch_fluid():
    cell_type = np.full((4, 3, 2), AIR, dtype=np.int8)
    cell_type[1, 1, 0] = FLUID
    cell_type[3, 0, 1] = SOLID
    for axis, shape in enumerate([(5, 3, 2), (4, 4, 2), (4, 3, 3)]):
        valid = np.empty(shape, dtype=np.uint8)
        valid_faces(cell_type, axis, valid)
        expected = np.zeros(shape, dtype=np.uint8)
        face = [1, 1, 0]
        expected[tuple(face)] = 1
        face[axis] += 1
        expected[tuple(face)] = 1
        assert np.array_equal(valid, expected)


def reference_layer(field, valid):
    """NumPy version of one extrapolation layer: returns (field, valid) after it."""
    padded = np.pad(field * valid, 1)
    padded_valid = np.pad(valid, 1).astype(float)
    total = np.zeros_like(field)
    count = np.zeros_like(field)
    for axis in range(3):
        for step in (-1, 1):
            sl = [slice(1, -1)] * 3
            sl[axis] = slice(1 + step, padded.shape[axis] - 1 + step)
            total += padded[tuple(sl)]
            count += padded_valid[tuple(sl)]
    new = (valid == 0) & (count > 0)
    out = field.copy()
    out[new] = total[new] / count[new]
    return out, (valid.astype(bool) | new).astype(np.uint8)


def test_extrapolation_keeps_valid_values_and_fills_layers_with_neighbour_means():
    rng = np.random.default_rng(2)
    field = rng.normal(size=(9, 8, 7))
    valid = np.zeros(field.shape, dtype=np.uint8)
    valid[2:4, 2:4, 1:3] = 1
    valid[7, 6, 5] = 1  # a second, isolated source
    start = field.copy()

    expected, expected_valid = field.copy(), valid.copy()
    previous_valid = valid.copy()
    for layers in range(1, 4):
        expected, expected_valid = reference_layer(expected, expected_valid)
        result, result_valid = field.copy(), valid.copy()
        filled = extrapolate_velocity(result, result_valid, layers)
        assert filled == expected_valid.sum() - valid.sum() > 0
        assert np.array_equal(result_valid, expected_valid)
        assert np.allclose(result, expected, rtol=0, atol=1e-14)
        # valid faces keep their values; faces beyond the last layer are untouched
        assert np.array_equal(result[valid == 1], start[valid == 1])
        assert np.array_equal(result[result_valid == 0], start[result_valid == 0])
        assert result_valid.sum() > previous_valid.sum()
        previous_valid = result_valid

    many, many_valid = field.copy(), valid.copy()
    extrapolate_velocity(many, many_valid, 50)
    assert many_valid.all()
    inside = valid == 1
    # means of means stay within the range of the original values (maximum principle)
    assert many[~inside].min() >= start[inside].min() - 1e-12
    assert many[~inside].max() <= start[inside].max() + 1e-12
