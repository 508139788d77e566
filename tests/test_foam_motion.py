"""Foam motion stage: Eqs. (14)-(15), base advection by id, types, solids (paper §3.2.2)."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from foam_synthetic import ALL_WAVE, FPS, context, foam_at, frame, water_block
from foamfx.core.errors import CacheError, SceneError
from helpers import needs_threads
from foamfx.foam import motion, spin_transfer as transfer, types
from foamfx.foam.water_field import WaterBetween, match_ids
from foamfx.io.cache import BIRTH_CRITERIA
from foamfx.scene.foam import FoamSection

SPRAY, SURFACE, WAVE, BUBBLE = 0, 1, 2, 3


def sample_at(foam_x, water, ctx, foam_v=None, attributes=True, criterion=None):
    """The kernel outputs for foam at foam_x against one water frame (``criterion``: birth_criterion)."""
    foam_x = np.ascontiguousarray(foam_x, dtype=float).reshape(-1, 3)
    foam_v = np.zeros_like(foam_x) if foam_v is None else np.ascontiguousarray(foam_v, dtype=float)
    h = motion.kernel_support(ctx)
    field = WaterBetween(water, water, h).field(0.0)
    return transfer.sample(foam_x, foam_v, field, ctx.params.motion, types.full_weight(h, ctx.dx, ctx.dim),
                           attributes=attributes, criterion=criterion)


# -- Eq. (14) and Eq. (15) ------------------------------------------------------------------------

def test_eq14_hand_computed_case():
    # r = (1, 2, -1), u = v_f - v_p = (-1, 1, 3): r x u = (2*3 - (-1)*1, (-1)(-1) - 1*3, 1*1 - 2*(-1))
    expected = np.array([7.0, -2.0, 3.0]) / 6.0
    got = transfer.omega_pf([1.0, 2.0, 0.0], [0.0, 1.0, 3.0], [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(got[0], expected, rtol=0, atol=1e-15)
    # the kernel's weighted attribute with a single water particle (W = 1): the same number
    ctx = context(1.0, lower=(-5, -5, -5), upper=(5, 5, 5), motion={"support": 4.0})
    water = frame(1, np.array([[0.0, 0.0, 1.0]]), v=[[1.0, 0.0, 0.0]])
    s = sample_at([[1.0, 2.0, 0.0]], water, ctx, foam_v=[[0.0, 1.0, 3.0]])
    assert s.foam_type[0] == SPRAY  # one neighbour: spray, so Eq. (14) uses its own velocity
    np.testing.assert_allclose(s.omega_pf[0], expected, rtol=0, atol=1e-14)


def rigid_water(rng, centre, count, spread, omega, drift):
    x = centre + rng.normal(0.0, spread, (count, 3))
    return x, np.cross(omega, x) + drift


def test_co_rotating_foam_is_unchanged():
    rng = np.random.default_rng(1)
    omega, drift, x_f = np.array([0.3, -1.2, 2.0]), np.array([0.1, 0.2, -0.3]), np.array([0.2, 0.1, -0.1])
    x_p, v_p = rigid_water(rng, x_f, 40, 0.3, omega, drift)
    v_star = np.cross(omega, x_f) + drift  # moving with the rigid rotation
    for alpha in (1.0, 10.0, 100.0):
        np.testing.assert_allclose(transfer.transfer_implicit(x_f, v_star, x_p, v_p, [omega] * 40, alpha, 1.0),
                                   v_star, rtol=0, atol=1e-13)
        np.testing.assert_allclose(transfer.transfer_explicit(x_f, v_star, x_p, v_p, [omega] * 40, alpha, 1.0),
                                   v_star, rtol=0, atol=1e-12)
    # the kernel: water in mirror pairs about the foam, so the base velocity is the rigid one there
    half = rng.normal(0.0, 1.0, (20, 3))
    half[:, 2] = 0.0  # planar, omega along z: then omega_pf = omega exactly
    half *= rng.uniform(0.1, 0.9, (20, 1)) / np.linalg.norm(half, axis=1, keepdims=True)  # |r| > the Eq. 14 floor
    x_p = np.concatenate([x_f + half, x_f - half])
    om_z = np.array([0.0, 0.0, 3.0])
    v_p = np.cross(om_z, x_p) + drift
    ctx = context(0.5, lower=(-5, -5, -5), upper=(5, 5, 5), motion={**ALL_WAVE, "support": 2.0})
    s = sample_at(x_f, frame(1, x_p, v=v_p, omega=om_z), ctx)
    np.testing.assert_allclose(s.u[0], np.cross(om_z, x_f) + drift, rtol=0, atol=1e-13)
    np.testing.assert_allclose(s.omega_pf[0], om_z, rtol=0, atol=1e-12)


@pytest.mark.parametrize("spin", [4.0, -4.0])
def test_foam_at_rest_gains_velocity_in_the_sense_of_omega(spin):
    d, alpha = 0.3, 10.0
    ctx = context(0.25, lower=(-3, -3, -3), upper=(3, 3, 3), gravity=(0, 0, 0),
                  motion={**ALL_WAVE, "alpha": alpha, "support": 2.0})
    water = frame(1, np.zeros((1, 3)), omega=[0.0, 0.0, spin])
    s = sample_at([[d, 0.0, 0.0]], water, ctx)
    # (I + alpha P) u = alpha P (omega x r), P = I - x x^T: u = alpha / (1 + alpha) omega d y
    np.testing.assert_allclose(s.u[0], [0.0, alpha / (1 + alpha) * spin * d, 0.0], rtol=1e-14, atol=1e-15)
    assert np.sign(s.u[0, 1]) == np.sign(spin) and s.u[0, 0] == 0.0  # along omega x r, normal to r
    foam = foam_at([[d, 0.0, 0.0]], foam_type=WAVE)
    stats = motion.advance(foam, water, frame(2, np.zeros((1, 3)), omega=[0.0, 0.0, spin]), ctx)
    assert stats["types"]["fast_surface"] == 1
    assert np.sign(foam.x[0, 1]) == np.sign(spin) and abs(foam.x[0, 1]) > 0.5 * d * abs(spin) / FPS
    # it orbits the water particle: Heun keeps the radius to second order in the turn per substep
    assert abs(np.linalg.norm(foam.x[0]) - d) < 1e-3 * d


def test_kernel_equals_the_reference_transfer_and_explicit_form_for_small_alpha():
    rng = np.random.default_rng(2)
    x_p = rng.uniform(-0.4, 0.4, (60, 3))
    v_p = rng.normal(0, 1, (60, 3))
    om = rng.normal(0, 5, (60, 3))
    x_f = np.array([0.05, -0.02, 0.03])
    h = 1.0
    ctx = context(0.5, lower=(-5, -5, -5), upper=(5, 5, 5), motion={**ALL_WAVE, "alpha": 10.0, "support": 2.0})
    s = sample_at(x_f, frame(1, x_p, v=v_p, omega=om), ctx)
    _, W = transfer._weights(x_f, x_p, h)
    v_base = (W[:, None] * v_p).sum(axis=0)
    np.testing.assert_allclose(s.u[0], transfer.transfer_implicit(x_f, v_base, x_p, v_p, om, 10.0, h),
                               rtol=1e-12, atol=1e-12)
    # backward in alpha equals the paper's explicit Eq. (15) to first order
    gaps = [np.linalg.norm(transfer.transfer_implicit(x_f, v_base, x_p, v_p, om, a, h)
                           - transfer.transfer_explicit(x_f, v_base, x_p, v_p, om, a, h)) for a in (1e-3, 2e-3)]
    assert 3.6 < gaps[1] / gaps[0] < 4.4  # O(alpha^2)
    first = np.linalg.norm(transfer.transfer_explicit(x_f, v_base, x_p, v_p, om, 1e-3, h) - v_base)
    assert gaps[0] < 1e-2 * first


def test_velocity_change_never_exceeds_the_documented_bound():
    rng = np.random.default_rng(3)
    worst = 0.0
    for trial in range(300):
        m = [1, 2, 3, 8, 40][trial % 5]
        x_p = rng.normal(0, 0.3, (m, 3))
        if trial % 7 == 0:
            x_p[:, 1:] *= 1e-3  # nearly collinear with the foam: P almost singular
        x_f = rng.normal(0, 0.05, 3)
        v_p, om = rng.normal(0, 1, (m, 3)), rng.normal(0, 10, (m, 3))
        v_star = rng.normal(0, 1, 3)
        r = x_f - x_p
        rhat = r / np.linalg.norm(r, axis=1, keepdims=True)
        _, W = transfer._weights(x_f, x_p, 2.0)
        g = v_p + np.cross(om, r) - v_star
        perp = g - rhat * (g * rhat).sum(axis=1, keepdims=True)
        D = math.sqrt((W * (perp ** 2).sum(axis=1)).sum())
        for alpha in (0.1, 1.0, 10.0, 100.0):
            change = np.linalg.norm(transfer.transfer_implicit(x_f, v_star, x_p, v_p, om, alpha, 2.0) - v_star)
            ratio = change / (transfer.velocity_change_bound(alpha) * D)
            assert ratio <= 1.0 + 1e-9
            worst = max(worst, ratio)
    assert worst > 0.9  # the bound is sharp, not loose


# -- base advection: water between frames by id ---------------------------------------------------

def test_dense_and_sorted_id_matching_agree_and_refuse_duplicates():
    """Ids within a few times the count go through a lookup table, others through two sorts:
    the same pairs either way (ids shifted by 10^12 take the sorted path)."""
    rng = np.random.default_rng(3)
    id0 = rng.permutation(5000)[:4000]
    id1 = rng.permutation(5000)[:4500]
    dense = match_ids(id0, id1)
    sparse = match_ids(id0 + 10**12, id1 + 10**12)
    for a, b in zip(dense, sparse):
        assert sorted(a.tolist()) == sorted(b.tolist())
    both0, both1, only0, only1 = dense
    assert np.array_equal(id0[both0], id1[both1]) and both0.size + only0.size == 4000
    assert set(id0[only0]).isdisjoint(id1) and set(id1[only1]).isdisjoint(id0)
    for ids in ([1, 1, 2], [10**12, 10**12]):
        with pytest.raises(ValueError, match="not unique"):
            match_ids(np.array(ids), np.array(ids[:1]))


def test_water_is_interpolated_by_id_with_removed_and_born_particles_fading():
    x0 = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    v0 = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    prev = frame(1, x0, v=v0, ids=[10, 11, 12])
    # id 11 is removed, id 13 is born, and the order changes
    x1 = np.array([[2.0, 0.0, 1.0 / FPS], [5.0, 0, 0], [0.0 + 1.0 / FPS, 0, 0]])
    v1 = np.array([[0, 0, 1.0], [0, 0, -3.0], [1.0, 0, 0]])
    nxt = frame(2, x1, v=v1, ids=[12, 13, 10])
    both0, both1, only0, only1 = match_ids(prev.id, nxt.id)
    assert prev.id[both0].tolist() == nxt.id[both1].tolist() == [10, 12]
    assert prev.id[only0].tolist() == [11] and nxt.id[only1].tolist() == [13]
    between = WaterBetween(prev, nxt, h=0.5)
    assert between.counts == {"both": 2, "removed": 1, "born": 1}
    T = 1.0 / FPS
    for s in (0.0, 0.25, 1.0):
        field = between.field(s)
        # merged rows: [10, 12 | 11 (removed) | 13 (born)]; the field holds them in grid order
        x = np.empty((4, 3))
        x[field.grid.order] = field.grid.points_sorted
        np.testing.assert_allclose(x[0], (1 - s) * x0[0] + s * x1[2], atol=1e-15)  # id 10, linear
        np.testing.assert_allclose(x[2], x0[1] + v0[1] * s * T, atol=1e-15)  # id 11 coasts on
        np.testing.assert_allclose(x[3], x1[1] - v1[1] * (1 - s) * T, atol=1e-15)  # id 13 arrives
        presence, velocity = np.empty(4), np.empty((4, 3))
        presence[field.grid.order] = field.wpresence
        velocity[field.grid.order] = field.wv
        np.testing.assert_allclose(presence, [1.0, 1.0, 1.0 - s, s], atol=1e-15)
        np.testing.assert_allclose(velocity[1], (1 - s) * v0[2] + s * v1[0], atol=1e-15)  # id 12


def reference_base_advection(x, frames, h, substeps, heun):
    """Base advection in plain numpy: Shepard average of the id-interpolated water, Euler or Heun
    (with the predictor's sample reused as the next start, as foamfx does)."""
    x = x.copy()
    for a, b in zip(frames[:-1], frames[1:]):
        ida, idb = list(a.id), list(b.id)
        T = b.time - a.time
        rows = []
        for i, pid in enumerate(ida):
            if pid in idb:
                j = idb.index(pid)
                rows.append((a.x[i], b.x[j], a.v[i], b.v[j], 0))
            else:
                rows.append((a.x[i], a.x[i], a.v[i], a.v[i], 1))
        for j, pid in enumerate(idb):
            if pid not in ida:
                rows.append((b.x[j], b.x[j], b.v[j], b.v[j], 2))

        def water(s):
            xs, vs, ps = [], [], []
            for xa, xb, va, vb, mode in rows:
                if mode == 0:
                    xs.append((1 - s) * xa + s * xb)
                    vs.append((1 - s) * va + s * vb)
                    ps.append(1.0)
                elif mode == 1:
                    xs.append(xa + va * s * T)
                    vs.append(va)
                    ps.append(1.0 - s)
                else:
                    xs.append(xb - vb * (1 - s) * T)
                    vs.append(vb)
                    ps.append(s)
            return np.array(xs), np.array(vs), np.array(ps)

        def shepard(points, s):
            wx, wv, wp = water(s)
            r2 = ((points[:, None, :] - wx[None]) ** 2).sum(axis=2)
            w = np.where(r2 < h * h, (1 - r2 / (h * h)) ** 3, 0.0) * wp[None]
            return (w @ wv) / w.sum(axis=1, keepdims=True), w.sum(axis=1) > 0

        dt = T / substeps
        u1, _ = shepard(x, 0.0)
        for k in range(substeps):
            if heun:
                # Heun; the predictor's sample is the next start unless the point moved away from it
                x_pred = x + dt * u1
                u2, found = shepard(x_pred, (k + 1) / substeps)
                x = x + dt * np.where(found[:, None], 0.5 * (u1 + u2), u1)
                fresh, _ = shepard(x, (k + 1) / substeps)
                off = ((x - x_pred) ** 2).sum(axis=1) > (motion.REUSE_TOLERANCE * h) ** 2
                u1 = np.where(off[:, None], fresh, u2)
            else:
                x = x + dt * u1
                u1, _ = shepard(x, (k + 1) / substeps)
    return x


@pytest.mark.parametrize("integrator", ["heun", "euler"])
def test_alpha_zero_is_exactly_base_advection(integrator):
    dx = 0.1
    rng = np.random.default_rng(4)
    x = water_block((0.0, 0.0, 0.0), (0.6, 0.4, 0.6), dx, seed=4)

    def swirl(p):
        c = p - [0.3, 0.0, 0.3]
        return np.stack([-2.0 * c[:, 2], 0.3 * np.sin(8 * p[:, 0]), 2.0 * c[:, 0]], axis=1)

    frames, ids = [], np.arange(x.shape[0])
    for f in range(1, 5):
        frames.append(frame(f, x, v=swirl(x), omega=rng.normal(0, 20, x.shape), ids=ids))
        x = x + swirl(x) / FPS + rng.normal(0, 0.002, x.shape)
        keep = rng.random(x.shape[0]) > 0.03  # some water removed, some born, order shuffled
        born = rng.uniform([0.05, 0.05, 0.05], [0.55, 0.35, 0.55], (10, 3))
        ids = np.concatenate([ids[keep], ids.max() + 1 + np.arange(10)])
        x = np.concatenate([x[keep], born])
        order = rng.permutation(x.shape[0])
        x, ids = x[order], ids[order]
    start = rng.uniform([0.15, 0.1, 0.15], [0.45, 0.3, 0.45], (50, 3))
    settings = {**ALL_WAVE, "min_substeps": 3, "max_substeps": 3, "integrator": integrator}
    trajectories = {}
    for alpha in (0.0, 10.0):
        ctx = context(dx, lower=(-1, -1, -1), upper=(2, 2, 2), gravity=(0, 0, 0), motion={**settings, "alpha": alpha})
        foam = foam_at(start, foam_type=WAVE)
        for a, b in zip(frames[:-1], frames[1:]):
            motion.advance(foam, a, b, ctx)
        trajectories[alpha] = foam.x.copy()
    expected = reference_base_advection(start, frames, dx, 3, integrator == "heun")
    np.testing.assert_allclose(trajectories[0.0], expected, rtol=0, atol=1e-12)
    assert np.abs(trajectories[10.0] - expected).max() > 1e-3  # the transfer does move foam


# -- types ----------------------------------------------------------------------------------------

def pool(dx=0.05, depth=0.4, seed=0):
    return water_block((0.0, 0.0, 0.0), (1.0, depth, 1.0), dx, seed=seed)


def run_frames(foam, water_x, ctx, frames, water_v=None, record=None):
    for f in range(1, frames + 1):
        motion.advance(foam, frame(f, water_x, v=water_v), frame(f + 1, water_x, v=water_v), ctx)
        if record is not None:
            record(foam)


def test_spray_above_the_water_is_ballistic():
    dx = 0.05
    ctx = context(dx, upper=(1.0, 4.0, 1.0), motion={"min_substeps": 2})
    x0 = np.array([[0.3, 3.0, 0.4], [0.6, 2.5, 0.5]])
    v0 = np.array([[0.5, 1.0, -0.2], [-0.3, 0.0, 0.1]])
    foam = foam_at(x0, v=v0, foam_type=SPRAY)
    water = pool(dx)
    run_frames(foam, water, ctx, 12)
    t = 12 / FPS
    g = ctx.gravity
    np.testing.assert_allclose(foam.x, x0 + v0 * t + 0.5 * g * t * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(foam.v, v0 + g * t, rtol=0, atol=1e-12)
    assert (foam.foam_type == SPRAY).all() and foam.age[0] == pytest.approx(t)


def test_bubble_deep_in_still_water_rises_at_its_terminal_speed_and_surfaces():
    dx = 0.05
    ctx = context(dx)
    foam = foam_at([[0.5, 0.1, 0.5]], foam_type=SURFACE)
    water = pool(dx)
    heights, kinds = [], []
    run_frames(foam, water, ctx, 6, record=lambda f: (heights.append(f.x[0, 1]), kinds.append(f.foam_type[0])))
    assert kinds[0] == BUBBLE and all(k == BUBBLE for k in kinds)
    p = ctx.params.motion
    terminal = p.bubble_buoyancy * 9.81 / p.bubble_drag  # v = -k_b g / k_d in still water
    assert foam.v[0, 1] == pytest.approx(terminal, rel=1e-6)  # transient exp(-k_d t) = 1e-7 left
    assert np.all(np.diff(heights) > 0)
    run_frames(foam, water, ctx, 45)
    assert foam.foam_type[0] == SURFACE  # reached the top (0.4 m) and stays there as foam
    assert 0.35 < foam.x[0, 1] < 0.45


def test_surface_foam_stays_on_a_still_surface_and_falling_spray_lands_on_it():
    dx = 0.05
    ctx = context(dx)
    water = pool(dx)
    foam = foam_at([[0.5, 0.41, 0.5], [0.2, 0.38, 0.7], [0.7, 0.8, 0.3]], foam_type=SURFACE)
    lows, highs = [], []
    run_frames(foam, water, ctx, 45, record=lambda f: (lows.append(f.x[:2, 1].min()), highs.append(f.x[:2, 1].max())))
    assert (foam.foam_type == SURFACE).all()  # the spray landed and became surface foam
    level = foam.x[:, 1]
    assert np.ptp(level) < 0.2 * dx  # all held at one level
    assert 0.4 - dx < level.mean() < 0.4 + dx
    assert min(lows) > 0.4 - 2 * dx and max(highs) < 0.4 + 2 * dx
    # still water moves nothing sideways but the hold's tiny pull across the jittered surface
    np.testing.assert_allclose(foam.x[:, [0, 2]], [[0.5, 0.5], [0.2, 0.7], [0.7, 0.3]], atol=0.02 * dx)


def test_foam_never_enters_a_collider_nor_leaves_the_domain():
    from foamfx.core.grid import MacGrid
    from foamfx.world.colliders import Box, Collider, ColliderSet

    dx = 0.05
    grid = MacGrid((20, 20, 20), dx, (0.0, 0.0, 0.0))
    box = ColliderSet([Collider(Box((0.6, 0.3, 0.5), (0.2, 0.6, 1.0)), name="wall")], grid)
    ctx = context(dx, colliders=box)
    water = pool(dx)
    water = water[box.phi(water, 0.0) > 0.0]
    v = np.zeros_like(water)
    v[:, 0] = 1.5  # streaming at the wall (the water itself is cached; the foam must stop there)
    rng = np.random.default_rng(5)
    start = np.stack([rng.uniform(0.05, 0.45, 200), rng.uniform(0.3, 0.42, 200), rng.uniform(0.05, 0.95, 200)], 1)
    foam = foam_at(start)
    worst = []
    run_frames(foam, water, ctx, 15, water_v=v,
               record=lambda f: worst.append(float(box.phi(f.x, 0.0).min())))
    assert min(worst) >= ctx.particle_radius - 1e-9
    assert foam.x[:, 0].max() > 0.45  # it did reach the wall
    assert (foam.x >= ctx.lower + ctx.particle_radius - 1e-12).all()
    assert (foam.x <= ctx.upper - ctx.particle_radius + 1e-12).all()


def test_types_follow_the_neighbour_fraction_thresholds():
    dx = 0.05
    ctx = context(dx)
    water = frame(1, pool(dx))
    heights = np.array([0.2, 0.39, 0.41, 0.43, 0.6])
    pts = np.stack([np.full(5, 0.5), heights, np.full(5, 0.5)], axis=1)
    s = sample_at(pts, water, ctx)
    p = ctx.params.motion
    assert s.frac[0] > p.bubble_fraction and s.foam_type[0] == BUBBLE
    assert s.frac[-1] == 0.0 and s.foam_type[-1] == SPRAY
    assert np.all(np.diff(s.frac) <= 0)  # fewer neighbours further up
    for phi, kind in zip(s.frac, s.foam_type):
        expected = SPRAY if phi < p.spray_fraction else BUBBLE if phi > p.bubble_fraction else SURFACE
        assert kind == expected
    assert 0.9 < s.frac[0] < 1.1  # full_weight is the weight deep in still water


# -- settings -------------------------------------------------------------------------------------

@pytest.mark.parametrize("motion_settings, field", [
    ({"alpha": 101.0}, "alpha"), ({"alpha": -1.0}, "alpha"), ({"support": 0.0}, "support"),
    ({"spray_fraction": 0.7}, "bubble_fraction"), ({"integrator": "rk4"}, "integrator"),
    ({"min_substeps": 5, "max_substeps": 2}, "max_substeps"), ({"viscosity": 1.0}, "viscosity")])
def test_impossible_motion_settings_are_rejected(motion_settings, field):
    with pytest.raises(ValidationError, match=field):
        FoamSection.model_validate({"motion": motion_settings})


def test_a_scene_file_with_a_bad_alpha_names_the_field(tmp_path):
    from foamfx.scene.model import load

    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nname = "s"\n[foam.motion]\nalpha = 1000.0\n')
    with pytest.raises(SceneError, match=r"s\.toml: foam\.motion\.alpha"):
        load(scene)


@needs_threads
def test_motion_is_deterministic_and_independent_of_the_thread_count():
    import numba

    dx = 0.05
    rng = np.random.default_rng(8)
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx, seed=8)
    v, om = rng.normal(0, 1, x.shape), rng.normal(0, 10, x.shape)
    start = np.stack([rng.uniform(0.1, 0.9, 3000), rng.uniform(0.3, 0.5, 3000), rng.uniform(0.1, 0.9, 3000)], 1)
    ctx = context(dx)
    results = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2, 2):
            numba.set_num_threads(threads)
            foam = foam_at(start)
            motion.advance(foam, frame(1, x, v=v, omega=om), frame(2, x + v / FPS, v=v, omega=om), ctx)
            results.append(foam)
    finally:
        numba.set_num_threads(before)
    for other in results[1:]:
        for name in ("x", "v", "foam_type", "omega", "omega_pf", "L"):
            np.testing.assert_array_equal(getattr(results[0], name), getattr(other, name))


def test_water_frames_out_of_order_or_with_repeated_ids_are_cache_errors():
    ctx = context(0.05)
    x = np.zeros((2, 3))
    with pytest.raises(CacheError, match="water frames 3 and 2: out of order"):
        motion.advance(foam_at(x), frame(3, x), frame(2, x), ctx)
    with pytest.raises(CacheError, match="not unique"):
        motion.advance(foam_at(x), frame(1, x, ids=[4, 4]), frame(2, x, ids=[4, 5]), ctx)


def test_wave_only_restricts_the_transfer_to_foam_born_in_the_wave_region():
    # two particles at one point, one born in C (acceleration), one in C* (wave, Eq. 10): with
    # wave_only only the wave-born one is turned by Eq. (15), on slow water and on fast alike
    water = frame(1, np.zeros((1, 3)), omega=[0.0, 0.0, 4.0])
    at = [[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]]
    born = np.array([BIRTH_CRITERIA["acceleration"], BIRTH_CRITERIA["wave"]], dtype=np.int32)
    base = {"spray_fraction": 0.0, "bubble_fraction": 1e9, "support": 2.0, "tangential_surface": False}
    for fast_speed in (0.0, 10.0):
        for wave_only in (True, False):
            ctx = context(0.25, lower=(-3, -3, -3), upper=(3, 3, 3),
                          motion={**base, "fast_speed": fast_speed, "wave_only": wave_only})
            s = sample_at(at, water, ctx, criterion=born)
            assert (s.foam_type == (WAVE if fast_speed == 0.0 else SURFACE)).all()
            moved = np.abs(s.u[:, 1]) > 0.1
            assert moved[1] and moved[0] == (not wave_only), (fast_speed, wave_only, s.u)
    with pytest.raises(ValueError, match="birth_criterion"):
        sample_at(at, water, context(0.25, lower=(-3, -3, -3), upper=(3, 3, 3), motion={**base, "wave_only": True}))


# -- issue 23: the parts a mutation showed untested ---------------------------------------------

def test_one_sided_rigid_water_pulls_foam_to_the_rigid_velocity_by_the_closed_form():
    # water on one side of the foam only (no mirror symmetry, so a reversed omega x r shows): Eq. (15)
    # solved implicitly is u = v~ + (I + alpha P)^-1 alpha P (v_rigid - v~), P = sum W (I - r r^T / |r|^2)
    rng = np.random.default_rng(7)
    x_f = np.array([0.2, 0.1, -0.1])
    offsets = rng.normal(0.0, 1.0, (30, 3))
    offsets[:, 0] = np.abs(offsets[:, 0])  # all on the +x side
    offsets *= rng.uniform(0.2, 0.9, (30, 1)) / np.linalg.norm(offsets, axis=1, keepdims=True)
    x_p = x_f + offsets
    omega, drift = np.array([0.3, -1.2, 2.0]), np.array([0.1, 0.2, -0.3])
    v_p = np.cross(omega, x_p) + drift
    alpha = 10.0
    ctx = context(0.5, lower=(-5, -5, -5), upper=(5, 5, 5), motion={**ALL_WAVE, "support": 2.0, "alpha": alpha})
    s = sample_at(x_f, frame(1, x_p, v=v_p, omega=omega), ctx)
    r = x_f - x_p
    w = (1.0 - (r ** 2).sum(1) / 1.0) ** 3  # h = support dx = 1 m
    W = w / w.sum()
    v_base = W @ v_p
    rhat = r / np.linalg.norm(r, axis=1, keepdims=True)
    P = np.einsum("p,pij->ij", W, np.eye(3)[None] - rhat[:, :, None] * rhat[:, None, :])
    v_rigid = np.cross(omega, x_f) + drift
    expected = v_base + np.linalg.solve(np.eye(3) + alpha * P, alpha * P @ (v_rigid - v_base))
    assert np.linalg.norm(v_rigid - v_base) > 0.1  # the one-sided base velocity is not the rigid one
    np.testing.assert_allclose(s.u[0], expected, rtol=0, atol=1e-12)


def test_tangential_surface_keeps_only_the_change_along_the_surface():
    # surface foam on a block of water with random velocities and spins: with tangential_surface the
    # change Eq. (15) makes is normal to grad phi; without it, it has a normal part
    rng = np.random.default_rng(8)
    dx = 0.1
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.5, 1.0), dx, seed=3)
    water = frame(1, x, v=rng.normal(0.0, 1.0, x.shape), omega=rng.normal(0.0, 3.0, x.shape))
    at = np.stack([rng.uniform(0.3, 0.7, 50), np.full(50, 0.5), rng.uniform(0.3, 0.7, 50)], axis=1)
    base = {"alpha": 0.0, "fast_speed": 100.0, "spray_fraction": 0.05, "bubble_fraction": 0.95}
    s0 = sample_at(at, water, context(dx, motion=base))
    assert np.all(s0.foam_type == SURFACE)
    normal = s0.grad / np.linalg.norm(s0.grad, axis=1, keepdims=True)
    along = {}
    for tangential in (True, False):
        s = sample_at(at, water, context(dx, motion={**base, "alpha": 10.0, "tangential_surface": tangential}))
        change = s.u - s0.u
        assert np.linalg.norm(change, axis=1).min() > 1e-3
        along[tangential] = np.abs((change * normal).sum(1)) / np.linalg.norm(change, axis=1)
    assert along[True].max() < 1e-12
    assert np.median(along[False]) > 0.1


def test_the_surface_hold_moves_at_most_half_h_and_at_most_the_whole_correction():
    from foamfx.kernels import foam_integrate

    h, dt, level = 0.2, 0.01, 0.4

    def hold(frac, grad, rate):
        x = np.zeros((1, 3))
        v = np.zeros((1, 3))
        foam_integrate.integrate_types(
            x, v, np.array([SURFACE], np.int32), np.zeros((1, 3)), np.array([frac]), np.array([grad], float),
            dt, np.array([0.0, -9.81, 0.0]), 0.0, 2.0, 80.0, rate, level, h, -np.ones(3), np.ones(3), 0.0, 3)
        return x[0]

    # far off the level with a weak gradient: the Newton step (0.4 / 0.5 = 0.8 m) is cut to h / 2,
    # and a hold of 1000 / s moves it at most that whole (limited) correction in one substep
    np.testing.assert_allclose(hold(0.0, [0.0, 0.5, 0.0], 1000.0), [0.0, 0.5 * h, 0.0], rtol=1e-12)
    # a short step (0.1 / 2 = 0.05 m < h / 2) at 20 / s: 20 dt = 0.2 of it
    np.testing.assert_allclose(hold(0.3, [0.0, 2.0, 0.0], 20.0), [0.0, 0.2 * 0.05 * 2.0 / 2.0, 0.0], rtol=1e-12)


def test_transfer_fraction_is_the_share_of_the_way_eq15_goes_in_an_isotropic_neighbourhood():
    # water all around the foam (a jittered block), foam at rest among spinning water: the implicit
    # Eq. (15) change is (I + alpha P)^-1 alpha c; for P ~ (2/3) I it is f c / lambda with
    # f = transfer_fraction, so doubling the change needs f, not alpha, doubled
    from foamfx.scene.foam import alpha_of_transfer_fraction, transfer_fraction_of

    assert transfer_fraction_of(alpha_of_transfer_fraction(0.37)) == pytest.approx(0.37, rel=1e-12)
    assert FoamSection.model_validate({"motion": {"transfer_fraction": 0.5}}).motion.alpha == pytest.approx(1.5)
    with pytest.raises(ValidationError, match="alpha or transfer_fraction"):
        FoamSection.model_validate({"motion": {"transfer_fraction": 0.5, "alpha": 3.0}})
    dx = 0.1
    x = water_block((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), dx, seed=4)
    water = frame(1, x, omega=[0.0, 0.0, 3.0])
    at = np.array([[0.5, 0.5, 0.5]])
    settings = {"spray_fraction": 0.0, "bubble_fraction": 1e9, "fast_speed": 0.0, "support": 2.0}
    change = {}
    for f in (0.25, 0.5, 0.75):
        s = sample_at(at, water, context(dx, motion={**settings, "transfer_fraction": f}))
        change[f] = np.linalg.norm(s.u[0])
    big = sample_at(at, water, context(dx, motion={**settings, "alpha": 1e4 / 100}))  # alpha = 100
    for f, c in change.items():
        assert c / np.linalg.norm(big.u[0]) == pytest.approx(f / transfer_fraction_of(100.0), rel=0.1)


def test_grad_phi_is_the_derivative_of_phi_in_every_direction():
    # the kernel's grad phi against central differences of its own phi, at points inside, on and
    # outside a jittered block of water, whose surfaces face +-x, +-y and +-z
    dx = 0.1
    water = frame(1, water_block((0.0, 0.0, 0.0), (0.6, 0.5, 0.7), dx, seed=3))
    ctx = context(dx, lower=(-1, -1, -1), upper=(2, 2, 2), motion={"support": 1.5})
    rng = np.random.default_rng(11)
    points = np.concatenate([rng.uniform((-0.1, -0.1, -0.1), (0.7, 0.6, 0.8), (60, 3)),
                             [[0.62, 0.25, 0.35], [-0.02, 0.25, 0.35], [0.3, 0.52, 0.35], [0.3, 0.25, 0.72]]])
    step = 1e-5
    s = sample_at(points, water, ctx)
    checked = 0
    for a in range(3):
        e = np.zeros(3)
        e[a] = step
        up, down = sample_at(points + e, water, ctx), sample_at(points - e, water, ctx)
        fd = (up.frac - down.frac) / (2.0 * step)
        seen = (s.frac > 0.0) & (up.frac > 0.0) & (down.frac > 0.0)
        np.testing.assert_allclose(s.grad[seen, a], fd[seen], rtol=1e-4, atol=1e-6 / dx)
        checked += int(seen.sum())
    assert checked > 100
    # the four surface points: grad phi points into the water, along the face's normal
    for k, inward in zip(range(-4, 0), ([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 0, -1])):
        g = s.grad[k] / np.linalg.norm(s.grad[k])
        assert g @ np.asarray(inward, float) > 0.9, (k, g)


@pytest.mark.parametrize("kind", ["spray", "bubble"])
def test_spray_and_bubble_drag_steps_are_the_exact_solution_of_their_linear_ode(kind):
    # dv/dt = a + k (target - v) has v(t) = v_inf + (v0 - v_inf) e^(-kt), v_inf = target + a / k,
    # x(t) = x0 + v_inf t + (v0 - v_inf)(1 - e^(-kt)) / k: one step of any length lands on it
    k, dt = 6.0, 0.2  # k dt = 1.2: far from the small-k dt branch
    settings = {"spray_drag": k, "bubble_drag": k, "bubble_buoyancy": 2.0, "surface_hold": 0.0}
    ctx = context(0.1, lower=(-50, -50, -50), upper=(50, 50, 50), motion=settings)
    x0, v0, u = np.array([[0.1, 0.2, 0.3]]), np.array([[1.5, -0.5, 2.0]]), np.array([[0.4, 0.7, -0.3]])
    g = np.asarray(ctx.gravity)
    is_spray = kind == "spray"
    a, target = (g, 0.0 * u) if is_spray else (-2.0 * g, u)
    sample = transfer.Sample.empty(1)
    sample.u[:] = u
    sample.foam_type[:] = SPRAY if is_spray else BUBBLE
    sample.frac[:] = 0.0 if is_spray else 1.0
    x, v = x0.copy(), v0.copy()
    types.integrate(x, v, np.zeros(1, np.int32), sample, dt, ctx, 0.1)
    v_inf = target + a / k
    decay = math.exp(-k * dt)
    np.testing.assert_allclose(v, v_inf + (v0 - v_inf) * decay, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x, x0 + v_inf * dt + (v0 - v_inf) * (1.0 - decay) / k, rtol=1e-12, atol=1e-12)


def test_the_omega_attribute_is_the_weighted_mean_of_the_waters_omega():
    # water spinning at one omega everywhere: the foam's omega attribute is exactly that omega,
    # wherever the foam is and however many neighbours it has
    dx = 0.1
    x = water_block((0.0, 0.0, 0.0), (0.5, 0.4, 0.5), dx, seed=4)
    omega = np.array([0.7, -1.3, 2.1])
    water = frame(1, x, omega=omega)
    ctx = context(dx, lower=(-1, -1, -1), upper=(2, 2, 2))
    points = np.random.default_rng(2).uniform((0.0, 0.0, 0.0), (0.5, 0.45, 0.5), (40, 3))
    s = sample_at(points, water, ctx, attributes=True)
    seen = s.frac > 0.0
    assert seen.sum() > 30
    np.testing.assert_allclose(s.omega[seen], np.broadcast_to(omega, (int(seen.sum()), 3)), rtol=1e-12)
