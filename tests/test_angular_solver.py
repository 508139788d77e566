"""The angular-momentum stage inside the solver: one-way coupling, long runs (Fig. 5: test_fig5.py)."""

import json

import numpy as np
import pytest

from helpers import SCENES, foamfx_cli, run_solver, scene_with


def test_one_way_by_default_water_is_bit_identical_without_the_stage():
    with_stage = run_solver(scene_with(SCENES / "dam_break.toml", "tiny"), 6)
    without = run_solver(scene_with(SCENES / "dam_break.toml", "tiny", angular={"enabled": False}), 6)
    assert with_stage.angular is not None and without.angular is None
    for name in ("x", "v", "id", "d"):
        np.testing.assert_array_equal(getattr(with_stage.particles, name), getattr(without.particles, name))
    assert np.abs(with_stage.particles.L).max() > 0.0  # the stage did run
    assert np.abs(without.particles.L).max() == 0.0


def test_apic_source_reports_the_flow_rotation():
    solver = run_solver(scene_with(SCENES / "dam_break.toml", "tiny",
                                   solver={"transfer": "apic", "flip_ratio": 0.0},
                                   angular={"source": "apic"}), 4)
    omega = solver.omega()
    C = solver.particles.C.astype(np.float64)
    expected = 0.5 * np.stack([C[:, 2, 1] - C[:, 1, 2], C[:, 0, 2] - C[:, 2, 0], C[:, 1, 0] - C[:, 0, 1]], 1)
    # C is stored as float32: agreement to float32 round-off
    np.testing.assert_allclose(omega, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max())
    np.testing.assert_allclose(solver.particles.L, omega * solver.angular.inertia, rtol=1e-12)
    assert np.abs(omega).max() > 0.1


@pytest.mark.slow
def test_angular_momentum_stays_finite_for_ten_seconds_of_a_2d_dam_break():
    scene = scene_with(SCENES / "dam_break.toml", "tiny", domain={"dim": 2, "resolution": 32},
                       scene={"frames": [1, 301]})
    solver = run_solver(scene, 300)
    assert solver.time == pytest.approx(10.0)
    L = solver.particles.L
    assert np.isfinite(L).all() and np.isfinite(solver.omega()).all()
    assert np.abs(L).max() > 0.0
    # in 2D the spin is about z only (up to round-off of the in-plane lever arms)
    assert np.abs(L[:, :2]).max() < 1e-9 * np.abs(L[:, 2]).max()


def test_validate_fig6_finds_rotation_where_the_water_lands(tmp_path):
    result = foamfx_cli("validate", "fig6", "--out", tmp_path, "--quiet")
    assert result.returncode == 0, result.stderr
    metrics = json.loads((tmp_path / "fig6.json").read_text())
    summary = metrics["summary"]
    assert 2500 < metrics["particles"] < 3500
    assert summary["mean_concentration"] > 1.0  # more spin in the impact zone than its share
    frames = metrics["frames"]
    before_impact = [f for f in frames if f["time_s"] < 0.2]
    assert max(f["p99"] for f in before_impact) < 0.1 * summary["peak_p99_rad_s"]
