"""Foam diagnostics: Clark–Evans clumping index, rotational energy, speed ratios, frame dict."""

import json
import math

import numpy as np
import pytest

from foam_helpers import foam_pass, shot_water
from foam_synthetic import context, foam_at, frame, water_block
from test_foam_birth_shots import RUN_OUT
from foamfx.foam import diagnostics, motion


def brute_nearest(points):
    d = np.sqrt(((points[:, None, :] - points[None]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_nearest_distances_match_brute_force(dim):
    rng = np.random.default_rng(dim)
    pts = rng.random((700, dim)) * [3.0, 1.0, 0.5][:dim]
    pts[::50] += 10.0  # a few far outliers, found by the ring search among themselves
    pts = np.concatenate([pts, [[40.0, 55.0, 70.0][:dim]]])  # one alone, past the rings: the full scan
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


def eq14_brute_force(xf, vf, xp, vp, h):
    """Eq. (14) weighted by the Shepard-normalised kernel, every foam-water pair (the stored omega_pf)."""
    r = xf[:, None, :] - xp[None, :, :]
    r2 = (r ** 2).sum(-1)
    w = np.where(r2 < h * h, (1.0 - r2 / (h * h)) ** 3, 0.0)
    lever = np.cross(r, vf[:, None, :] - vp[None, :, :]) / np.maximum(r2, (0.05 * h) ** 2)[..., None]
    return (w[..., None] * lever).sum(1) / w.sum(1)[:, None]


def test_rotational_energy_and_speed_ratios_of_foam_on_spinning_water():
    dx = 0.05
    ctx = context(dx, gravity=(0, 0, 0), motion={"alpha": 10.0})
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx)
    spin = np.array([0.0, 3.0, 0.0])
    v = np.cross(spin, x - [0.5, 0.0, 0.5])
    water = frame(1, x, v=v, omega=spin)
    rng = np.random.default_rng(5)
    foam = foam_at(np.stack([rng.uniform(0.2, 0.8, 500), np.full(500, 0.405), rng.uniform(0.2, 0.8, 500)], 1))
    motion.advance(foam, water, water, ctx)  # a zero-length step sets the attributes
    foam.age[:] = 1.0 / 30.0  # as if moved: the speed ratios count moved foam only
    inertia = motion.foam_inertia(ctx)
    # Eq. (14) against every foam-water pair, and the energies of its result and of the water's omega
    np.testing.assert_allclose(foam.omega_pf, eq14_brute_force(foam.x, foam.v, x, v, dx), rtol=1e-9, atol=1e-9)
    own, at_water = diagnostics.rotational_energy(foam, ctx)
    assert own > 0.0
    assert own == pytest.approx(0.5 * inertia * (eq14_brute_force(foam.x, foam.v, x, v, dx) ** 2).sum(), rel=1e-9)
    assert at_water == pytest.approx(0.5 * inertia * 500 * 9.0, rel=1e-9)  # omega = spin everywhere
    np.testing.assert_allclose(foam.L, inertia * foam.omega)
    ratios = diagnostics.speed_ratios(foam, water, ctx)
    # U_loc = max within h of |v_p| + h |omega_p| (spin r + 3 h), brute force
    r2 = ((foam.x[:, None, :] - x[None]) ** 2).sum(-1)
    u_loc = np.where(r2 < dx * dx, np.linalg.norm(v, axis=1)[None] + dx * 3.0, 0.0).max(axis=1)
    np.testing.assert_allclose(ratios, np.linalg.norm(foam.v, axis=1) / u_loc, rtol=1e-12)
    assert ratios.size == 500 and ratios.max() <= 1.0 + math.sqrt(10.0)
    out = diagnostics.frame_diagnostics(foam, water, ctx)
    json.dumps(out)  # goes into frame meta and the manifest as it is
    assert out["count"] == 500 and out["speed_ratio"]["max"] == pytest.approx(ratios.max())
    # uniform random points in a plane (every foam particle at y = 0.405): Clark-Evans 1 in 2D
    assert out["clumping_3d_detail"]["dim"] == 2
    assert out["clumping_3d"] == pytest.approx(1.0, abs=0.1)
    assert out["clumping_screen"] == pytest.approx(diagnostics.clumping_screen(foam, ctx)["ratio"])


@pytest.mark.parametrize("alpha", [0.0, 10.0])
def test_the_speed_ratio_of_moved_foam_stays_within_its_bound_on_every_frame(tmp_path_factory, tmp_path, alpha):
    # the dam break's run-out: foam born at the front every frame. Eq. (15) keeps moved surface
    # foam below (1 + sqrt(alpha)) U_loc; the newborn carry their birth triangle's velocity, which
    # the bound does not cover (counted, a frame read 2.7 at alpha = 0), so they are left out
    scene, water_dir = shot_water(tmp_path_factory, "dam_break.toml", "run_out", run_out=RUN_OUT)
    foam = foam_pass(scene, water_dir, tmp_path / "foam", sets=(f"foam.motion.alpha={alpha}",))
    bound = 1.0 + math.sqrt(alpha)
    checked = 0
    for f in foam.frames[1:]:
        stats = foam[f].meta["diagnostics"]["speed_ratio"]
        assert stats["bound"] == pytest.approx(bound)
        assert stats["max"] <= bound * (1.0 + 1e-9), f
        checked += "p50" in stats
    assert checked >= len(foam.frames) - 2  # moved foam on (nearly) every frame


def test_speed_ratios_leave_out_the_newborn():
    # newborns carry their birth triangle's velocity, which Eq. (15) never acted on: a fast newborn
    # on slow water must not read as the motion stage breaking its bound
    dx = 0.05
    ctx = context(dx, gravity=(0, 0, 0), motion={"alpha": 0.0})
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx)
    water = frame(1, x, v=np.tile([1.0, 0.0, 0.0], (len(x), 1)))
    rng = np.random.default_rng(6)
    at = np.stack([rng.uniform(0.2, 0.8, 40), np.full(40, 0.395), rng.uniform(0.2, 0.8, 40)], 1)
    foam = foam_at(at, v=np.tile([0.5, 0.0, 0.0], (40, 1)))
    foam.age[:20] = 1.0 / 30.0  # moved one frame
    foam.v[20:] = [5.0, 0.0, 0.0]  # newborn, five times the water's speed
    ratios = diagnostics.speed_ratios(foam, water, ctx)
    assert ratios.size == 20
    np.testing.assert_allclose(ratios, 0.5, rtol=1e-9)  # the 20 moved ones: |v| / U_loc = 0.5 / 1
    assert diagnostics.frame_diagnostics(foam, water, ctx)["speed_ratio"]["max"] == pytest.approx(0.5)
