"""Foam motion over real water caches and a strong synthetic swirl: stability of Eq. (15) at alpha = 10."""

import numpy as np
import pytest

from foam_synthetic import FPS, context, foam_at, frame, water_block
from foamfx.io import cache
from foamfx.world.camera import select_camera
from foamfx.foam import diagnostics, dissolution, motion, spin_transfer as transfer, types
from foamfx.foam.context import context_from_water
from foamfx.scene.foam import FoamSection
from foamfx.foam.water import WaterFrame
from foamfx.kernels import hashgrid
from helpers import SCENES, TEST_SCENES

#: The speed ratio |v_f| / U_loc observed in the scenes stays below this (docs/foam_motion.md);
#: the guaranteed bound is 1 + sqrt(alpha) = 4.16 at alpha = 10.
OBSERVED_BOUND = 3.0


@pytest.fixture(scope="module")
def water_caches(tmp_path_factory):
    from foamfx.solver.simulate import simulate

    root = tmp_path_factory.mktemp("water")
    simulate(SCENES / "dam_break.toml", root / "dam", preset="tiny", frames=(1, 16), quiet=True)
    simulate(TEST_SCENES / "tornado_pool.toml", root / "tornado", quiet=True)
    return {"dam_break": root / "dam", "tornado": root / "tornado"}


def surface_foam(water, ctx, rng, count=3000):
    """Foam where the water has few neighbours (its surface), a little jittered."""
    h = motion.kernel_support(ctx)
    grid = hashgrid.build(water.x, h)
    near = hashgrid.count_neighbours(grid, water.x, h)
    surface = np.flatnonzero(near < np.median(near))
    pick = rng.choice(surface, count)
    return foam_at(water.x[pick] + rng.normal(0.0, 0.2 * ctx.dx, (count, 3)))


def run_scene(folder, alpha=10.0):
    water = cache.open(folder)
    params = FoamSection.model_validate({"motion": {"alpha": alpha}})
    ctx = context_from_water(water, params, select_camera(water.manifest))
    frames = [WaterFrame.from_cache_frame(water[f]) for f in water.frames]
    rng = np.random.default_rng(0)
    foam = surface_foam(frames[1], ctx, rng)
    ratios, speeds = [], []
    for a, b in zip(frames[1:-1], frames[2:]):
        stats = motion.advance(foam, a, b, ctx)
        dissolution.dissolve(foam, ctx, rng)
        assert np.isfinite(foam.x).all() and np.isfinite(foam.v).all()
        frame_ratios = diagnostics.speed_ratios(foam, b, ctx)
        ratios.append(max(stats["max_speed_ratio"], frame_ratios.max() if frame_ratios.size else 0.0))
        speeds.append(float(np.linalg.norm(foam.v, axis=1).max()))
    return ratios, speeds, foam, ctx


@pytest.mark.parametrize("scene", ["dam_break", "tornado"])
def test_foam_speed_stays_bounded_in_real_scenes(water_caches, scene):
    ratios, speeds, foam, ctx = run_scene(water_caches[scene])
    assert max(ratios) <= transfer.speed_ratio_bound(10.0)
    assert max(ratios) <= OBSERVED_BOUND
    assert max(ratios) > 0.5  # the foam does move with the water
    assert len(foam) > 0 and max(speeds) > 0.3


def test_foam_in_a_strong_swirl_with_mismatched_spin_stays_bounded():
    """Water in rigid rotation at 8 rad/s, each particle's omega random with 30 rad/s spread."""
    for dx in (0.04, 0.06):
        rng = np.random.default_rng(7)
        x = water_block((0.0, 0.0, 0.0), (1.0, 0.3, 1.0), dx, seed=7)
        x = x[np.hypot(x[:, 0] - 0.5, x[:, 2] - 0.5) < 0.45]
        spin = np.array([0.0, 8.0, 0.0])
        omega = rng.normal(0.0, 30.0, x.shape)
        ctx = context(dx, motion={"alpha": 10.0})

        def at(f, pos):
            return frame(f, pos, v=np.cross(spin, pos - [0.5, 0.0, 0.5]), omega=omega)

        centre = np.array([0.5, 0.0, 0.5])
        ring = x[(x[:, 1] > 0.25)]
        foam = foam_at(ring[rng.choice(len(ring), 2000)])
        worst, fastest = 0.0, 0.0
        for f in range(1, 13):
            turn = 8.0 / FPS
            c, s = np.cos(turn), np.sin(turn)
            rel = x - centre
            nxt = centre + np.stack([c * rel[:, 0] + s * rel[:, 2], rel[:, 1], -s * rel[:, 0] + c * rel[:, 2]], 1)
            stats = motion.advance(foam, at(f, x), at(f + 1, nxt), ctx)
            x = nxt
            worst = max(worst, stats["max_speed_ratio"])
            assert np.isfinite(foam.v).all()
            water_speed = np.linalg.norm(np.cross(spin, foam.x - centre), axis=1)
            fastest = max(fastest, float(np.max(np.linalg.norm(foam.v, axis=1) / (water_speed + 1e-3))))
        assert worst <= transfer.speed_ratio_bound(10.0)
        assert fastest > 1.5  # the transfer is at work: foam much faster than the swirl there
        # foam carried by the water stays in it (within the kernel support of the 0.45 m disc)
        radius = np.hypot(*(foam.x - centre)[:, [0, 2]].T)
        carried = (foam.foam_type == 1) | (foam.foam_type == 2)
        assert carried.sum() > 500 and radius[carried].max() < 0.45 + motion.kernel_support(ctx)


@pytest.mark.parametrize("scene", ["dam_break", "tornado"])
def test_sampling_only_the_water_within_reach_of_the_foam_changes_nothing(water_caches, scene):
    """A small clump of foam: the motion over the water that can come near it (restrict=True,
    the default) equals the motion over all of the water, bit for bit, frame after frame."""
    water = cache.open(water_caches[scene])
    ctx = context_from_water(water, FoamSection(), select_camera(water.manifest))
    frames = [WaterFrame.from_cache_frame(water[f]) for f in water.frames]
    foam = surface_foam(frames[1], ctx, np.random.default_rng(1), count=400)
    near_first = np.linalg.norm(foam.x - foam.x[0], axis=1) < 6 * ctx.dx  # one clump, not the whole pool
    foam = foam_at(foam.x[near_first])
    whole = foam_at(foam.x.copy())
    # at the start the water near the clump is part of the water only: the selection has work to save
    h = motion.kernel_support(ctx)
    first = motion.WaterBetween(frames[1], frames[2], h)
    near = first.field(0.0, near=foam.x)
    assert 0 < len(near) < len(first) == len(frames[1].id)
    whole_water = first.field(0.0)

    def seen(field, q):  # the water positions within h of q
        x = field.grid.points_sorted
        return {tuple(r) for r in x[np.linalg.norm(x - q, axis=1) < h]}

    assert near.covers(foam.x) and all(seen(near, q) == seen(whole_water, q) for q in foam.x)
    # a point across the pool: served only if it sees all of its water here
    far = frames[1].x[np.argmax(np.linalg.norm(frames[1].x - foam.x[0], axis=1))]
    assert seen(whole_water, far)
    assert not near.covers(far[None]) or seen(near, far) == seen(whole_water, far)
    for a, b in zip(frames[1:-1], frames[2:]):
        stats = motion.advance(foam, a, b, ctx)
        motion.advance(whole, a, b, ctx, restrict=False)
        for name in ("x", "v", "omega", "omega_pf", "foam_type"):
            np.testing.assert_array_equal(getattr(foam, name), getattr(whole, name), err_msg=name)
        assert stats["substeps"] >= 1
    # the speed-ratio diagnostic samples the water near the foam only: the same as over all of it
    full = transfer.sample(foam.x, foam.v, motion.WaterBetween(b, b, h).field(0.0), ctx.params.motion,
                           types.full_weight(h, ctx.dx, ctx.dim))
    carried = (foam.foam_type == types.FOAM_TYPES["surface"]) | (foam.foam_type == types.FOAM_TYPES["fast_surface"])
    keep = carried & (full.local_speed > diagnostics.RATIO_FLOOR)
    expected = np.linalg.norm(foam.v[keep], axis=1) / full.local_speed[keep]
    np.testing.assert_array_equal(diagnostics.speed_ratios(foam, b, ctx), expected)
