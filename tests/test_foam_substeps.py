"""Substeps per foam particle (motion.substeps = "per_particle"): each particle takes what the water
it can meet needs, particles of the frame-wide count are unchanged bit for bit, and the others
stay within a small fraction of a cell of the frame-wide result."""

import numpy as np

from foam_synthetic import FPS, context, foam_at, frame, water_block
from foamfx.foam import motion, spin_transfer as transfer, types

CENTRE = np.array([0.5, 0.0, 0.5])
CORE = 0.15  # m: the water spins inside this radius, and is still outside


def swirl_frames(dx):
    """Two frames of a pool whose core spins at 12 rad/s about the vertical axis; the rest is still."""
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.16, 1.0), dx, seed=3)
    rel = x - CENTRE
    spin = np.where(np.hypot(rel[:, 0], rel[:, 2]) < CORE, 12.0, 0.0)
    turn = spin / FPS
    c, s = np.cos(turn), np.sin(turn)
    nxt = CENTRE + np.stack([c * rel[:, 0] + s * rel[:, 2], rel[:, 1], -s * rel[:, 0] + c * rel[:, 2]], 1)
    v0 = spin[:, None] * np.stack([rel[:, 2], np.zeros(len(x)), -rel[:, 0]], 1)
    rel1 = nxt - CENTRE
    v1 = spin[:, None] * np.stack([rel1[:, 2], np.zeros(len(x)), -rel1[:, 0]], 1)
    omega = np.zeros((len(x), 3))
    omega[:, 1] = -spin  # the particles' own spin in the core's sense (h |omega| keeps 2 substeps)
    return frame(1, x, v=v0, omega=omega), frame(2, nxt, v=v1, omega=omega)


def surface_points(water, dx, count, seed):
    rng = np.random.default_rng(seed)
    top = water.x[water.x[:, 1] > water.x[:, 1].max() - dx]
    return top[rng.choice(len(top), count)] + rng.normal(0.0, 0.2 * dx, (count, 3))


def test_slow_foam_takes_fewer_substeps_and_fast_foam_the_same_bits():
    dx = 0.04
    a, b = swirl_frames(dx)
    points = surface_points(a, dx, 1500, seed=5)
    per_particle = foam_at(points)
    shared = foam_at(points.copy())
    ctx_p = context(dx, motion={"substeps": "per_particle"})
    ctx_f = context(dx, motion={"substeps": "frame"})
    h = motion.kernel_support(ctx_p)
    levels = motion.WaterBetween(a, b, h).substep_levels(points, np.zeros(len(points)), dx, ctx_p.params.motion)
    stats_p = motion.advance(per_particle, a, b, ctx_p)
    stats_f = motion.advance(shared, a, b, ctx_f)
    top = stats_f["frame_substeps"]
    # the core's rim moves 12 rad/s x 0.15 m = 1.8 m/s: ceil(1.8 / 30 / 0.04) = 2 cells per frame
    assert top == stats_f["substeps"] == 2
    assert stats_p["substeps"] == top and set(stats_p["substep_groups"]) == {"1", "2"}
    assert stats_p["mean_substeps"] < top
    # every particle that can meet the spinning core during the frame takes the full count:
    # those within the core plus the support, two cells and the frame's travel
    radius = np.hypot(points[:, 0] - CENTRE[0], points[:, 2] - CENTRE[2])
    assert (levels[radius < CORE + h + 2 * dx] == top).all()
    assert (levels[radius > CORE + 8 * dx] == 1).all()
    same = levels == top
    # what a frame stores is sampled at the particles' final positions over the second frame's water
    ref = transfer.sample(per_particle.x, per_particle.v, motion.WaterBetween(b, b, h).field(0.0),
                          ctx_p.params.motion, types.full_weight(h, dx, 3), attributes=True)
    assert np.abs(per_particle.omega[:, 1]).max() > 1.0
    np.testing.assert_allclose(per_particle.omega, ref.omega, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(per_particle.omega_pf, ref.omega_pf, rtol=1e-12, atol=1e-9)
    for name in ("x", "v", "omega", "omega_pf", "foam_type", "age"):
        np.testing.assert_array_equal(getattr(per_particle, name)[same], getattr(shared, name)[same], err_msg=name)
    # foam in still water: one substep ends where two do, but for the few that change type within
    # the frame (spray landing on the surface, seen once instead of twice): within a quarter cell
    apart = np.linalg.norm(per_particle.x[~same] - shared.x[~same], axis=1) / dx
    assert np.quantile(apart, 0.9) < 0.01 and apart.max() < 0.25


def test_uniform_water_gives_one_group_and_the_frame_results():
    dx = 0.05
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.15, 1.0), dx, seed=1)
    v = np.tile([1.6, 0.0, 0.0], (len(x), 1))
    a, b = frame(1, x, v=v), frame(2, x + v / FPS, v=v)
    points = surface_points(a, dx, 600, seed=2)
    one, two = foam_at(points, v=v[:600]), foam_at(points.copy(), v=v[:600])
    stats = motion.advance(one, a, b, context(dx))
    motion.advance(two, a, b, context(dx, motion={"substeps": "frame"}))
    assert stats["substep_groups"] == {str(stats["frame_substeps"]): 600} and stats["frame_substeps"] == 2
    for name in ("x", "v", "omega", "omega_pf", "foam_type", "age"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
