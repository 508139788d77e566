"""Foam dissolution (paper §3.2.3): lifespan from momentum, screen-density culling, opacity ramps."""

import numpy as np
import pytest
from pydantic import ValidationError

from foam_synthetic import FPS, context, foam_at, frame, water_block
from foamfx.foam import dissolution, motion
from foamfx.scene.foam import FoamSection

DT = 1.0 / FPS


def pool(dx=0.05):
    return water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx, seed=1)


def surface_points(rng, n):
    return np.stack([rng.uniform(0.1, 0.9, n), np.full(n, 0.4), rng.uniform(0.1, 0.9, n)], axis=1)


def life_story(foam, ctx, rng, water_at, frames):
    """Run motion + dissolution; per id: (lifespan at start, age and opacity on its last frame)."""
    born = dict(zip(foam.id.tolist(), foam.lifespan.tolist()))
    last = {}
    history = {i: [] for i in born}
    counts, stats = [len(foam)], []
    for f in range(1, frames + 1):
        if len(foam) == 0:
            break
        motion.advance(foam, water_at(f), water_at(f + 1), ctx)
        stats.append(dissolution.dissolve(foam, ctx, rng))
        counts.append(len(foam))
        for i, age, op in zip(foam.id.tolist(), foam.age.tolist(), foam.opacity.tolist()):
            last[i] = (age, op)
            history[i].append(op)
    return born, last, history, counts, stats


def test_foam_on_still_water_dies_within_its_lifespan_and_fades_out():
    ctx = context(0.05)
    rng = np.random.default_rng(0)
    water = pool()
    foam = foam_at(surface_points(rng, 300))
    foam.lifespan[:] = dissolution.initial_lifespan(np.ones(300), ctx, rng)
    d = ctx.params.dissolution
    assert d.lifespan_min <= foam.lifespan.min() and foam.lifespan.max() <= d.lifespan_max
    born, last, history, counts, stats = life_story(foam, ctx, rng, lambda f: frame(f, water), 200)
    assert counts[-1] == 0  # everything dissolved
    for i, life in born.items():
        age_last, opacity_last = last[i]
        # removed on the first frame its lifespan fell below 0: aged within one frame of it
        assert life - DT - 1e-9 <= age_last < life + 1e-9
        assert opacity_last <= DT / d.fade_out + 1e-12  # no popping out
    assert all(s["removed_max_opacity"] <= s["opacity_bound"] + 1e-12 for s in stats)
    assert sum(s["removed"]["lifespan"] for s in stats) == 300
    # in, then out: once the opacity falls it never rises again (fading is irreversible)
    assert all(np.all(np.diff(h[int(np.argmax(h)):]) <= 1e-12) for h in history.values())
    assert all(h[0] <= DT / d.fade_in + 1e-12 for h in history.values())  # no popping in either


def test_a_settling_scene_loses_foam_and_moving_foam_lives_longer():
    """Water sloshing with a speed that decays as exp(-t / 0.4 s): the foam count only goes down."""
    ctx = context(0.05, upper=(6.0, 1.0, 1.0))
    rng = np.random.default_rng(1)
    base = pool()

    def water_at(f):
        t = (f - 1) / FPS
        shift = 2.0 * 0.4 * (1.0 - np.exp(-t / 0.4))  # the integral of the speed 2 exp(-t / 0.4)
        v = np.zeros_like(base)
        v[:, 0] = 2.0 * np.exp(-t / 0.4)
        return frame(f, base + [shift, 0.0, 0.0], v=v)

    foam = foam_at(surface_points(rng, 400), lifespan=2.0)
    _, _, _, counts, _ = life_story(foam, ctx, rng, water_at, 150)
    assert counts[0] == 400 and counts[-1] == 0
    assert all(b <= a for a, b in zip(counts[:-1], counts[1:]))
    # moving foam lived past its lifespan at birth: the momentum gain kept it (and capped it)
    assert np.argmax(np.asarray(counts) < 400) * DT > 2.0 + DT
    d = ctx.params.dissolution
    assert len(counts) - 1 <= (d.lifespan_max + 2.0) * FPS  # and it still died once the water settled


@pytest.mark.parametrize("fps", [24.0, 60.0])
def test_the_lifespan_gain_is_capped_and_fading_is_irreversible(fps):
    ctx = context(0.05, fps=fps)
    DT = 1.0 / fps  # the frame's duration, not 1/30
    d = ctx.params.dissolution
    foam = foam_at(np.full((3, 3), 0.5), lifespan=[d.lifespan_max - 0.001, 2.0, d.fade_out * 0.5])
    foam.v[:, 0] = 10.0 * d.momentum_speed  # very fast: the gain saturates
    dissolution.dissolve(foam, ctx, np.random.default_rng(0))
    assert foam.lifespan[0] == pytest.approx(d.lifespan_max)  # capped at lifespan_max
    gain = DT * d.surface_decay * (d.momentum_gain - 1.0)
    assert foam.lifespan[1] == pytest.approx(2.0 + gain)
    assert foam.lifespan[2] == pytest.approx(d.fade_out * 0.5 - DT)  # fading: no gain any more


@pytest.mark.parametrize("fps", [24.0, 60.0])
def test_a_fast_decay_reaches_the_fade_and_never_jumps_over_it(fps):
    # still foam of a type that decays at 200 s per s would lose 3.3-8.3 s in one frame, past its
    # whole fade: it stops one frame into the fade instead, and fades out over fade_out from there
    ctx = context(0.05, fps=fps, dissolution={"surface_decay": 200.0})
    d = ctx.params.dissolution
    dt = 1.0 / fps
    foam = foam_at(np.full((2, 3), 0.5), lifespan=[3.0, 1.0])
    foam.age[:] = 1.0
    stats = dissolution.dissolve(foam, ctx, np.random.default_rng(0))
    assert len(foam) == 2 and stats["removed"]["lifespan"] == 0
    np.testing.assert_allclose(foam.lifespan, d.threshold + d.fade_out - dt)
    np.testing.assert_allclose(foam.opacity, (d.fade_out - dt) / d.fade_out)
    frames = 1
    while len(foam):
        stats = dissolution.dissolve(foam, ctx, np.random.default_rng(0))
        assert stats["removed_max_opacity"] <= stats["opacity_bound"] + 1e-12
        frames += 1
    assert frames == pytest.approx(d.fade_out * fps + 1, abs=1)  # the whole fade, one frame at a time


def expected_culls(x, ctx):
    """(mean, sd) of the number of particles at ``x`` culled in one frame: sum (n - capacity) over cells."""
    d = ctx.params.dissolution
    pix, inside = dissolution.screen_positions(x, ctx.camera, ctx.width, ctx.height)
    cells = (pix[inside] // d.screen_cell).astype(np.int64)
    _, n = np.unique(cells[:, 1] * 100000 + cells[:, 0], return_counts=True)
    capacity = d.screen_density * d.screen_cell ** 2
    p = np.where(n > capacity, 1.0 - capacity / n, 0.0)
    return float((n * p).sum()), float(np.sqrt((n * p * (1.0 - p)).sum()))


def test_screen_density_culling_keeps_each_cells_capacity_on_average():
    # a patch of foam at about twice the allowed density (64 a cell) over ~50 cells
    ctx = context(0.05, dissolution={"screen_density": 1.0, "screen_cell": 8})
    rng = np.random.default_rng(3)
    x = np.stack([rng.uniform(0.3, 0.7, 6000), np.full(6000, 0.5), rng.uniform(0.3, 0.7, 6000)], axis=1)
    foam = foam_at(x, lifespan=5.0)
    foam.age[:] = 1.0
    mean, sd = expected_culls(x, ctx)
    assert 1000 < mean < 5000 and sd > 10  # crowded cells with a real chance either way
    stats = dissolution.dissolve(foam, ctx, rng)
    assert abs(stats["culled"] - mean) < 4.0 * sd


def test_screen_density_culling_fades_crowded_foam_out_without_popping():
    ctx = context(0.05, dissolution={"screen_density": 0.05, "screen_cell": 8})
    rng = np.random.default_rng(2)
    clump = 0.5 + rng.normal(0.0, 0.004, (400, 3))  # a few pixels wide on screen
    sparse = np.stack([np.linspace(0.1, 0.9, 10), np.full(10, 0.1), np.full(10, 0.2)], axis=1)  # ~10 px apart
    foam = foam_at(np.concatenate([clump, sparse]), lifespan=5.0)
    foam.age[:] = 1.0
    foam.opacity[:] = 1.0
    stats = dissolution.dissolve(foam, ctx, rng)
    culled = foam.lifespan <= ctx.params.dissolution.fade_out + 1e-12
    assert stats["culled"] == culled.sum() and 0 < stats["culled"] <= 400
    assert not culled[400:].any()  # sparse foam is left alone
    # a crowded cell of n keeps its capacity on average: n - capacity of its foam start fading
    assert stats["culled"] == pytest.approx(expected_culls(foam.x[:400], ctx)[0], abs=4.0)
    assert np.all(foam.opacity == 1.0)  # nothing jumps this frame
    kept = culled.sum()
    fading = foam.id[culled]
    previous = dict(zip(foam.id.tolist(), foam.opacity.tolist()))
    for _ in range(int(ctx.params.dissolution.fade_out * FPS) + 2):
        stats = dissolution.dissolve(foam, ctx, rng)
        assert stats["removed_max_opacity"] <= stats["opacity_bound"] + 1e-12
        now = dict(zip(foam.id.tolist(), foam.opacity.tolist()))
        assert all(now[i] <= previous[i] + 1e-12 for i in fading if i in now)
        previous = now
    assert not np.isin(fading, foam.id).any() and kept > 0  # all culled foam has faded away


def test_opacity_ramps_in_from_zero_at_birth_and_initial_lifespans_follow_the_potential():
    ctx = context(0.05)
    d = ctx.params.dissolution
    age = np.array([0.0, 0.5 * d.fade_in, d.fade_in, 3.0, 3.0, 1.5 * d.fade_in])
    life = np.array([4.0, 4.0, 4.0, 0.5 * d.fade_out, -0.1, d.threshold + 1.5 * d.fade_out])
    # past both ramps (1.5 fade_in old, 1.5 fade_out of life left) the opacity is 1, not more
    np.testing.assert_allclose(dissolution.opacity(age, life, ctx), [0.0, 0.5, 1.0, 0.5, 0.0, 1.0])
    a = dissolution.initial_lifespan(np.zeros(5), ctx, np.random.default_rng(3))
    np.testing.assert_allclose(a, d.lifespan_min)
    b1 = dissolution.initial_lifespan(np.full(1000, 2.0), ctx, np.random.default_rng(3))
    b2 = dissolution.initial_lifespan(np.full(1000, 2.0), ctx, np.random.default_rng(3))
    np.testing.assert_array_equal(b1, b2)  # deterministic for a seed; potential clipped to 1
    assert d.lifespan_min <= b1.min() and b1.max() <= d.lifespan_max and b1.max() > d.lifespan_max - 0.1


@pytest.mark.parametrize("settings, field", [
    ({"lifespan_min": 3.0, "lifespan_max": 2.0}, "lifespan_max"), ({"fade_out": -1.0}, "fade_out"),
    ({"screen_cell": 0}, "screen_cell"), ({"momentum_speed": 0.0}, "momentum_speed")])
def test_impossible_dissolution_settings_are_rejected(settings, field):
    with pytest.raises(ValidationError, match=field):
        FoamSection.model_validate({"dissolution": settings})
