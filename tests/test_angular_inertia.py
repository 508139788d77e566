"""The water particles' moment of inertia: omega that does not depend on the resolution.

The calibration experiment: a block of water seeded as the solver seeds it
(8 jittered particles per cell) is spun up from rest to a rigid rotation at
Omega by forces over a few substeps; the stage sees each substep's velocity
change, exactly what it sees inside the solver, and integrates the torque.
The foam pass then reads omega = L / I.
"""

import numpy as np
import pytest

from helpers import SCENES, run_solver, scene_with

from foamfx.core.errors import SceneError
from foamfx.core.grid import MacGrid
from foamfx.scene.model import MIN_INERTIA_FACTOR, Scene
from foamfx.solver.angular import AngularMomentumStage
from foamfx.solver.seeding import cells_in_box, samples_in_cells

OMEGA = 10.0  # rad/s
RADIUS = 0.25  # m: a cylinder of water about z
THICKNESS_CELLS = 4  # the product kernel's x-y moments do not see the z extent
SPIN_UP_TIME = 0.1  # s
SUBSTEPS = 8
RESOLUTIONS = (32, 64, 128)


def cylinder(dx, planar=False, seed=0):
    """Particles of a water cylinder (radius RADIUS, axis z) seeded like the solver; and its axis point."""
    n = int(np.ceil(2 * RADIUS / dx)) + 4
    nz = 1 if planar else THICKNESS_CELLS
    grid = MacGrid((n, n, nz), dx, (-n * dx / 2, -n * dx / 2, 0.0))
    center = np.array([0.0, 0.0, grid.mid_plane_z() if planar else nz * dx / 2])
    half = np.array([RADIUS, RADIUS, nz * dx / 2])
    x = samples_in_cells(cells_in_box(center - half, center + half, grid), grid,
                         np.random.default_rng(seed), 0.3)
    r = x - center
    return x[r[:, 0] ** 2 + r[:, 1] ** 2 < RADIUS ** 2], center


def rigid_spin_up(x0, center, stage):
    """Spin the particles up from rest to OMEGA (constant angular acceleration); returns omega."""
    L = np.zeros_like(x0)
    dt = SPIN_UP_TIME / SUBSTEPS
    alpha = OMEGA / SPIN_UP_TIME
    r0 = x0 - center

    def state(t):
        angle = 0.5 * alpha * t * t
        c, s = np.cos(angle), np.sin(angle)
        r = np.column_stack([c * r0[:, 0] - s * r0[:, 1], s * r0[:, 0] + c * r0[:, 1], r0[:, 2]])
        v = alpha * t * np.column_stack([-r[:, 1], r[:, 0], np.zeros(len(r))])
        return center + r, v

    for k in range(SUBSTEPS):
        x, v_before = state(k * dt)
        _, v_after = state((k + 1) * dt)  # tangential and centripetal change, as in the water
        stage.step(x, v_before, v_after, np.zeros(3), dt, L)
    return stage.omega(L)


def stage_for(dx, **options):
    return AngularMomentumStage(dx, 1000.0 * dx ** 3 / 8.0, **options)


def mean_spin(dx, **options):
    x, center = cylinder(dx, planar=options.get("planar", False))
    omega = rigid_spin_up(x, center, stage_for(dx, **options))
    return np.linalg.norm(omega, axis=1).mean(), omega


def test_scaled_inertia_gives_the_rotation_rate_at_every_resolution():
    means = {}
    for res in RESOLUTIONS:
        mean, omega = mean_spin(1.0 / res)
        assert np.all(omega[:, 2] > 0.0)  # every particle spins with the water
        # about z on average; single particles tilt a little where the random
        # seeding makes a neighbourhood lopsided (the block's top and bottom)
        assert np.abs(omega[:, :2].mean(axis=0)).max() < 0.01 * OMEGA
        assert omega[:, 2].mean() == pytest.approx(mean, rel=0.01)
        means[res] = mean
    values = np.array(list(means.values()))
    assert np.all(np.abs(values / OMEGA - 1.0) < 0.10), means
    assert values.max() / values.min() < 1.10, means
    # the surface, where the neighbourhood is one-sided, reads less: its share falls with dx
    assert values[0] < values[1] < values[2] <= 1.02 * OMEGA


def test_paper_inertia_reproduces_omega_falling_as_dx_squared():
    """I = k m (k = 1/30 m^2) gives omega = 30 (h^2/6) Omega = 5 h^2 Omega: today's numbers.

    Measured on the code before the scaled inertia (same experiment, grid
    method): 0.186, 0.048, 0.012 rad/s at dx = 1/32, 1/64, 1/128.
    """
    paper = []
    for res in RESOLUTIONS:
        dx = 1.0 / res
        x, center = cylinder(dx)
        scaled_stage = stage_for(dx)
        scaled = rigid_spin_up(x, center, scaled_stage)
        paper_stage = stage_for(dx, inertia="paper")
        from_paper = rigid_spin_up(x, center, paper_stage)
        assert paper_stage.inertia == pytest.approx(paper_stage.particle_mass / 30.0, rel=1e-15)
        # the same L, divided by another I
        np.testing.assert_allclose(from_paper * paper_stage.inertia, scaled * scaled_stage.inertia,
                                   rtol=1e-12)
        mean = np.linalg.norm(from_paper, axis=1).mean()
        h = 2.0 * dx
        assert mean == pytest.approx(5.0 * h * h * OMEGA, rel=0.10)
        paper.append(mean)
    ratios = np.array(paper[:-1]) / np.array(paper[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)  # dx^2: the issue being fixed


@pytest.mark.parametrize("method, planar", [("grid", True), ("exact", False), ("exact", True)])
def test_each_kernel_has_its_own_calibrated_factor(method, planar):
    mean, _ = mean_spin(1.0 / 32, method=method, planar=planar)
    assert abs(mean / OMEGA - 1.0) < 0.10
    stage = stage_for(1.0 / 32, method=method, planar=planar)
    expected = {("grid", True): 1 / 6, ("exact", False): 2 / 11, ("exact", True): 1 / 5}
    assert stage.inertia_factor == pytest.approx(expected[(method, planar)], rel=1e-15)


def test_inertia_factor_scales_omega_inversely():
    dx = 1.0 / 32
    base, _ = mean_spin(dx)
    doubled, _ = mean_spin(dx, inertia_factor=2.0 / 6.0)
    assert doubled == pytest.approx(0.5 * base, rel=1e-12)


@pytest.mark.parametrize("inertia", ["scaled", "paper"])
@pytest.mark.parametrize("resolution", [16, 32, 64])
def test_seeded_omega_uses_the_stage_inertia(inertia, resolution):
    omega0 = [0.0, 3.0, -2.0]
    scene = scene_with(SCENES / "dam_break.toml", "tiny", domain={"resolution": resolution},
                       angular={"inertia": inertia},
                       fluids=[{"volume": {"shape": "box", "center": [0.3, 0.3, 0.3],
                                           "size": [0.2, 0.2, 0.2]}, "omega": omega0}])
    solver = run_solver(scene, 0)
    stage = solver.angular
    h = 2.0 * solver.grid.dx
    expected_inertia = (solver.particle_mass / 30.0 if inertia == "paper"
                        else solver.particle_mass * h * h / 6.0)
    assert stage.inertia == pytest.approx(expected_inertia, rel=1e-14)
    assert len(solver.particles) > 0
    np.testing.assert_allclose(solver.omega(), np.broadcast_to(omega0, (len(solver.particles), 3)),
                               rtol=1e-14, atol=1e-14)


def scene_dict(**angular):
    return {"scene": {"name": "s"}, "angular": angular}


def test_schema_defaults_and_floors():
    section = Scene.model_validate(scene_dict()).angular
    assert section.inertia == "scaled" and section.inertia_factor is None
    for inertia, floor in MIN_INERTIA_FACTOR.items():
        ok = Scene.model_validate(scene_dict(inertia=inertia, inertia_factor=floor)).angular
        assert ok.inertia_factor == floor
        stage_for(0.02, inertia=inertia, inertia_factor=floor)  # the stage accepts it too
        with pytest.raises(ValueError, match="inertia_factor: must be >="):
            Scene.model_validate(scene_dict(inertia=inertia, inertia_factor=0.5 * floor))
        with pytest.raises(SceneError, match="inertia_factor"):
            stage_for(0.02, inertia=inertia, inertia_factor=0.5 * floor)


def test_scene_file_errors_name_the_key(tmp_path):
    from foamfx.scene.model import load

    bad = {"inertia = \"sphere\"": "angular.inertia", "inertia_factor = 1e-9": "angular.inertia_factor",
           'source = "apic"\nfeedback = true': "angular.feedback: needs source"}
    for body, where in bad.items():
        path = tmp_path / "s.toml"
        path.write_text(f'[scene]\nname = "s"\n[angular]\n{body}\n')
        with pytest.raises(SceneError, match=where):
            load(path)
