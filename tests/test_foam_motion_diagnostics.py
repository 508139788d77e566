"""Foam diagnostics: Clark–Evans clumping index, rotational energy, speed ratios, frame dict."""

import json
import math

import numpy as np
import pytest

from foam_synthetic import context, foam_at, frame, water_block
from foamfx.foam import diagnostics, motion


def brute_nearest(points):
    d = np.sqrt(((points[:, None, :] - points[None]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_nearest_distances_match_brute_force(dim):
    rng = np.random.default_rng(dim)
    pts = rng.random((700, dim)) * [3.0, 1.0, 0.5][:dim]
    pts[::50] += 10.0  # a few far outliers: past the ring search, found by the full scan
    np.testing.assert_allclose(diagnostics.nearest_distances(pts), brute_nearest(pts), rtol=0, atol=1e-12)


@pytest.mark.parametrize("dim, extent", [(1, [5.0]), (2, [2.0, 1.0]), (3, [1.0, 0.7, 0.4])])
def test_clark_evans_is_one_for_a_random_pattern_with_the_edge_correction(dim, extent):
    rng = np.random.default_rng(10 + dim)
    ratios, plain = [], []
    for _ in range(5):
        pts = rng.random((4000, dim)) * extent
        r = diagnostics.clark_evans(pts)
        ratios.append(r["ratio"])
        plain.append(diagnostics.nearest_distances(pts).mean() / r["expected_nn"])
    assert abs(np.mean(ratios) - 1.0) < 0.025
    if dim > 1:  # uncorrected, the box edge biases it upwards (in 1D only two points touch it)
        assert np.mean(plain) > np.mean(ratios) + 0.005


def test_clark_evans_reads_lattices_as_regular_and_clumps_as_clumped():
    lattice = np.stack(np.meshgrid(np.arange(60), np.arange(40), indexing="ij"), -1).reshape(-1, 2) * 0.1
    assert diagnostics.clark_evans(lattice)["ratio"] == pytest.approx(2.0, rel=0.05)  # a / (0.5 a)
    rng = np.random.default_rng(4)
    centres = rng.random((40, 2))
    clumps = (centres[:, None] + rng.normal(0.0, 0.005, (40, 50, 2))).reshape(-1, 2)
    assert diagnostics.clark_evans(clumps)["ratio"] < 0.3
    assert diagnostics.clark_evans(np.zeros((2, 2)))["ratio"] is None  # too few points
    assert diagnostics.clark_evans(np.zeros((5, 3)))["ratio"] is None  # all in one place
    line = diagnostics.clark_evans(np.c_[np.arange(10.0), np.zeros(10)])  # a lattice on a line
    assert line["dim"] == 1 and line["ratio"] == pytest.approx(1.0 / (0.5 * 9.0 / 10.0))  # 1 / (1 / 2 lambda)


def test_rotational_energy_and_speed_ratios_of_foam_on_spinning_water():
    dx = 0.05
    ctx = context(dx, gravity=(0, 0, 0), motion={"alpha": 10.0})
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx)
    spin = np.array([0.0, 3.0, 0.0])
    water = frame(1, x, v=np.cross(spin, x - [0.5, 0.0, 0.5]), omega=spin)
    rng = np.random.default_rng(5)
    foam = foam_at(np.stack([rng.uniform(0.2, 0.8, 500), np.full(500, 0.405), rng.uniform(0.2, 0.8, 500)], 1))
    motion.advance(foam, water, water, ctx)  # a zero-length step sets the attributes
    inertia = motion.foam_inertia(ctx)
    own, at_water = diagnostics.rotational_energy(foam, ctx)
    assert own == pytest.approx(0.5 * inertia * (foam.omega_pf ** 2).sum())
    assert at_water == pytest.approx(0.5 * inertia * 500 * 9.0, rel=1e-9)  # omega = spin everywhere
    np.testing.assert_allclose(foam.L, inertia * foam.omega)
    ratios = diagnostics.speed_ratios(foam, water, ctx)
    assert ratios.size == 500 and ratios.max() <= 1.0 + math.sqrt(10.0)
    out = diagnostics.frame_diagnostics(foam, water, ctx)
    json.dumps(out)  # goes into frame meta and the manifest as it is
    assert out["count"] == 500 and out["speed_ratio"]["max"] == pytest.approx(ratios.max())
    assert out["clumping_screen"] is not None and out["clumping_3d"] is not None
    assert 0.0 < out["clumping_screen"] < 2.0
