"""d, the foam pass's birth criterion: the acceleration each particle had over the frame.

The water cache's ``acceleration`` is |v(t_f) - v(t_f-1)| / frame dt (paper §3.1.1), measured
after every stage of every substep, so still water reads still and water stopped by a wall or
a pool reads loud. The still-water bound is foamfx.io.cache.STILL_WATER_ACCELERATION.
"""

import numpy as np
import pytest

from helpers import SCENES, TEST_SCENES, scene_with

from foamfx.io.cache import STILL_WATER_ACCELERATION
from foamfx.solver.flip import FlipSolver
from foamfx.experiments.common import scene_from_dict

G = 9.81
LOUD = 100.0 * STILL_WATER_ACCELERATION


def by_id(arrays):
    order = np.argsort(arrays["id"])
    return {k: np.asarray(v)[order] for k, v in arrays.items()}


# The tank as the scene has it (0.4 m deep is 12.8 cells at 32^3), and 0.375 m, a whole number of
# cells at 16^3 and 48^3 too: a partly filled top row of cells is not at rest (it settles at up to
# 0.06 m/s at 48^3), and this test is about water that is.
@pytest.mark.parametrize("resolution, depth", [(16, 0.375), (32, 0.4), (48, 0.375)])
def test_still_water_reads_still(resolution, depth):
    pool = {"volume": {"shape": "box", "center": [0.5, depth / 2, 0.5], "size": [1.0, depth, 1.0]}}
    solver = FlipSolver(scene_with(SCENES / "water_box_rest.toml", None, domain={"resolution": resolution},
                                   angular={"enabled": False}, fluids=[pool]))
    solver.initialize()
    assert np.all(solver.particles.d == 0.0)  # nothing has happened yet
    below = []
    for _ in range(48):  # 2 s at 24 fps
        solver.advance_frame()
        if solver.time > 0.25 - 1e-9:
            below.append(float((solver.particles.d < STILL_WATER_ACCELERATION).mean()))
    assert min(below) >= 0.999, f"worst frame: {min(below):.4%} below {STILL_WATER_ACCELERATION} m/s^2"
    # the assumption: this water really is at rest (the rest test's bound on the speed)
    assert np.linalg.norm(solver.particles.v, axis=1).max() < 0.05 * np.sqrt(G * solver.grid.dx)


def test_free_fall_reads_gravity_over_the_frame_not_the_substep():
    scene = scene_with(TEST_SCENES / "free_fall.toml")  # 60 fps, 6 substeps a frame, no walls reached
    solver = FlipSolver(scene)
    solver.initialize()
    for _ in range(12):
        stats = solver.advance_frame()
    assert len(stats) >= 6
    assert solver.particles.x[:, 1].min() > 4 * solver.grid.dx  # still falling freely
    np.testing.assert_allclose(solver.particles.d, G, rtol=1e-4)
    a = solver.frame_arrays()["acceleration_vector"]
    np.testing.assert_allclose(a, np.broadcast_to([0.0, -G, 0.0], a.shape), atol=1e-3)


def test_d_is_the_cached_velocity_change_by_id():
    """Two consecutive cache frames give d: nothing after the last stage is missed."""
    solver = FlipSolver(scene_with(SCENES / "dam_break.toml", "tiny", angular={"enabled": False}))
    solver.initialize()
    previous = by_id(solver.frame_arrays())
    for _ in range(8):  # the column hits the far wall at 16^3 within these frames
        solver.advance_frame()
        now = by_id(solver.frame_arrays())
        assert np.array_equal(now["id"], previous["id"])
        change = (now["velocity"] - previous["velocity"]) * solver.fps
        np.testing.assert_allclose(now["acceleration_vector"], change, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(now["acceleration"], np.linalg.norm(change, axis=1), rtol=1e-5, atol=1e-4)
        previous = now
    assert previous["acceleration"].max() > LOUD


def test_water_born_mid_frame_accelerates_from_its_emission_velocity():
    jet = np.array([2.0, 0.0, 0.0])
    data = {"scene": {"name": "jet", "fps": 24.0, "frames": [1, 5], "seed": 4},
            "domain": {"size": [1.0, 1.0, 1.0], "resolution": 16},
            "solver": {"min_substeps": 3}, "angular": {"enabled": False},
            "emitters": [{"volume": {"shape": "box", "center": [0.2, 0.7, 0.5], "size": [0.1, 0.1, 0.1]},
                          "velocity": jet.tolist(), "frames": [1, 6]}]}
    solver = FlipSolver(scene_from_dict(data, "test"))
    solver.initialize()
    seen = set()
    for _ in range(3):
        solver.advance_frame()
        now = by_id(solver.frame_arrays())
        born = ~np.isin(now["id"], list(seen))
        assert born.any()
        expected = (now["velocity"][born] - jet) * solver.fps
        np.testing.assert_allclose(now["acceleration_vector"][born], expected, rtol=1e-5, atol=1e-3)
        seen.update(now["id"].tolist())


def test_surge_hitting_the_far_wall_reads_loud():
    solver = FlipSolver(scene_with(SCENES / "dam_break.toml", None, domain={"resolution": 32},
                                   angular={"enabled": False}))
    solver.initialize()
    dx = solver.grid.dx
    for _ in range(15):  # 0.5 s
        solver.advance_frame()
        x = solver.particles.x
        at_wall = x[:, 0] > 1.0 - 2 * dx
        if at_wall.mean() >= 0.05:  # the frame the surge reaches the far wall
            break
    else:
        pytest.fail("the surge never reached the far wall")
    d = solver.particles.d[at_wall]
    assert np.mean(d >= LOUD) >= 0.9, f"{np.mean(d >= LOUD):.1%} of the surge at the wall read >= {LOUD} m/s^2"
    # water far behind the front, resting on the floor near the near wall, is not at impact
    assert np.median(solver.particles.d[x[:, 0] < 0.1]) < LOUD


def test_drop_hitting_a_pool_reads_loud_and_the_pool_far_away_stays_quiet():
    scene = scene_with(SCENES / "water_box_rest.toml", None, domain={"resolution": 32}, angular={"enabled": False},
                       fluids=[{"volume": {"shape": "box", "center": [0.5, 0.1, 0.5], "size": [1.0, 0.2, 1.0]}},
                               {"volume": {"shape": "sphere", "center": [0.5, 0.55, 0.5], "radius": 0.08}}])
    solver = FlipSolver(scene)
    solver.initialize()
    drop_ids = solver.particles.id[solver.particles.x[:, 1] > 0.3]
    hit = None
    for _ in range(24):
        solver.advance_frame()
        p = solver.particles
        drop = np.isin(p.id, drop_ids)
        if hit is None and p.x[drop, 1].min() < 0.2:  # the drop reaches the pool's surface
            hit = solver.time
        if hit is not None and solver.time >= hit + 1.5 / solver.fps:
            break
    assert hit is not None, "the drop never reached the pool"
    d = p.d[drop]
    assert np.mean(d >= LOUD) >= 0.5, f"only {np.mean(d >= LOUD):.1%} of the drop read >= {LOUD} m/s^2"
    corners = (np.minimum(p.x[:, 0], 1 - p.x[:, 0]) < 0.15) & (np.minimum(p.x[:, 2], 1 - p.x[:, 2]) < 0.15)
    assert np.mean(p.d[corners & ~drop] < LOUD) >= 0.99


def test_acceleration_vector_goes_straight_into_the_snapshot_with_the_numbers_of_the_float64_cast():
    """frame_acceleration_vector rounds (v - v_frame) * fps once, as the float64 temporaries then
    the writer's cast did; the snapshot's float32 array is written in place, not copied into."""
    from foamfx.kernels import particles as pk
    from foamfx.solver.simulate import FrameSnapshot
    from foamfx.io.cache import WATER_ATTRIBUTES

    rng = np.random.default_rng(4)
    v = rng.normal(0.0, 3.0, (5003, 3))
    v_frame = (v + rng.normal(0.0, 1e-3, v.shape)).astype(np.float32)
    for dtype in (np.float32, np.float64):
        out = np.empty(v.shape, dtype=dtype)
        pk.frame_acceleration_vector(v, v_frame, 30.0, out)
        assert np.array_equal(out.view(np.uint8), ((v - v_frame) * 30.0).astype(dtype).view(np.uint8))
    solver = FlipSolver(scene_with(SCENES / "dam_break.toml", "tiny"))
    solver.initialize()
    solver.advance_frame()
    p = solver.particles
    taken = FrameSnapshot(WATER_ATTRIBUTES).take(solver)
    expected = ((p.v - p.v_frame) * solver.fps).astype(np.float32)
    assert np.array_equal(taken["acceleration_vector"].view(np.uint8), expected.view(np.uint8))
