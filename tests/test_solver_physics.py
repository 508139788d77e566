"""Physics of the water core: rest, free fall, stirring, 2D, determinism (volume: test_water_volume.py)."""

import numpy as np
import pytest

from helpers import SCENES, TEST_SCENES, angular_momentum_about, run_solver, scene_with

G = 9.81


def surface_height(solver):
    """Mean over occupied columns of the highest particle in each column (m)."""
    g = solver.grid
    x = solver.particles.x
    cols = (np.floor(x[:, 0] / g.dx).astype(int) * g.nz + np.floor(x[:, 2] / g.dx).astype(int))
    top = np.full(g.nx * g.nz, -np.inf)
    np.maximum.at(top, cols, x[:, 1])
    return float(top[np.isfinite(top)].mean())


def test_water_at_rest_stays_at_rest_for_two_seconds():
    scene = scene_with(SCENES / "water_box_rest.toml", "tiny", scene={"frames": [1, 49]})
    from foamfx.solver.flip import FlipSolver

    solver = FlipSolver(scene)
    solver.initialize()
    h0 = surface_height(solver)
    limit = 0.05 * np.sqrt(G * solver.grid.dx)
    worst_speed, worst_drift = 0.0, 0.0
    for _ in range(48):  # 2 s at 24 fps
        solver.advance_frame()
        worst_speed = max(worst_speed, float(np.linalg.norm(solver.particles.v, axis=1).max()))
        worst_drift = max(worst_drift, abs(surface_height(solver) - h0))
    assert solver.time == pytest.approx(2.0)
    assert worst_speed < limit, f"max speed {worst_speed:.4f} m/s >= {limit:.4f}"
    assert worst_drift < 0.5 * solver.grid.dx


def fall_error(min_substeps):
    scene = scene_with(TEST_SCENES / "free_fall.toml", solver={"min_substeps": min_substeps})
    from foamfx.solver.flip import FlipSolver

    solver = FlipSolver(scene)
    solver.initialize()
    y0 = solver.particles.x[:, 1].mean()
    for _ in range(24):
        solver.advance_frame()
    analytic = y0 - 0.5 * G * solver.time ** 2
    fallen = y0 - analytic
    # every particle falls together: the blob keeps its shape
    spread = np.ptp(solver.particles.v[:, 1])
    return (solver.particles.x[:, 1].mean() - analytic) / fallen, spread


def test_free_fall_follows_the_analytic_parabola():
    err_fine, spread = fall_error(6)
    err_coarse, _ = fall_error(3)
    # velocity first, then position: x_N = x_0 - g dt^2 N (N + 1) / 2, so the centroid
    # sits g t dt / 2 below the parabola, -dt / t of the fall (24 frames of min_substeps)
    assert err_fine == pytest.approx(-1.0 / (24 * 6), rel=1e-3), f"{err_fine:.4%} of the fall"
    assert spread < 1e-6 * G  # every particle falls together
    # first-order splitting of gravity and advection: half the step, half the error
    assert err_coarse / err_fine == pytest.approx(2.0, rel=1e-3)


def test_rotating_box_spins_the_water_its_way():
    solver = run_solver(scene_with(TEST_SCENES / "stir.toml"), 24)
    p = solver.particles
    L = angular_momentum_about(p.x, p.v, solver.particle_mass, [0.5, 0.0, 0.5])
    # rigid-rotation angular momentum at the box's rate, as a scale
    r2 = (p.x[:, 0] - 0.5) ** 2 + (p.x[:, 2] - 0.5) ** 2
    rigid = solver.particle_mass * r2.sum() * 4.0
    assert L[1] > 0.05 * rigid, f"L_y = {L[1]:.3f}, rigid {rigid:.3f}"
    assert abs(L[0]) < 0.01 * L[1] and abs(L[2]) < 0.01 * L[1]
    # nothing inside the spinning box
    assert (solver.colliders.phi(p.x, solver.time) > 0.0).all()


def test_2d_slab_run_never_leaves_the_plane():
    scene = scene_with(SCENES / "dam_break.toml", "tiny", domain={"dim": 2, "resolution": 24})
    solver = run_solver(scene, 10)
    p = solver.particles
    assert solver.grid.shape[2] == 1
    assert np.all(p.x[:, 2] == solver.grid.mid_plane_z())
    assert np.all(p.v[:, 2] == 0.0)
    assert np.ptp(p.x[:, 0]) > 0.5  # the column collapsed along x


def test_same_scene_and_seed_give_identical_state():
    scene = scene_with(SCENES / "dam_break.toml", "tiny")
    a = run_solver(scene, 6).particles
    b = run_solver(scene, 6).particles
    for name in a.names():
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    other = run_solver(scene_with(SCENES / "dam_break.toml", "tiny", scene={"seed": 99}), 6).particles
    assert not np.array_equal(a.x, other.x)


def test_particle_advection_is_the_grid_sample_for_apic_and_keeps_the_volume_correction():
    # pure APIC without feedback: each particle's velocity is the grid velocity at its
    # position, so moving it by its own velocity ("particle") is the Euler step through the
    # grid; the density projection's displacement, sampled separately there, must match the
    # Euler step's (which reads it from the faces)
    runs = {}
    for advection in ("euler", "particle"):
        scene = scene_with(SCENES / "dam_break.toml", "tiny",
                           solver={"transfer": "apic", "flip_ratio": 0.0, "advection": advection,
                                   "volume_correction": "density"})
        runs[advection] = run_solver(scene, 4)
    a, b = runs["euler"].particles, runs["particle"].particles
    ia, ib = np.argsort(a.id), np.argsort(b.id)
    assert np.array_equal(a.id[ia], b.id[ib])
    np.testing.assert_allclose(b.x[ib], a.x[ia], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.v[ib], a.v[ia], rtol=0, atol=1e-7)
    # and the correction did act: without it the particles end elsewhere
    scene = scene_with(SCENES / "dam_break.toml", "tiny",
                       solver={"transfer": "apic", "flip_ratio": 0.0, "advection": "particle",
                               "volume_correction": "none"})
    plain = run_solver(scene, 4).particles
    assert np.abs(plain.x[np.argsort(plain.id)] - b.x[ib]).max() > 1e-4
