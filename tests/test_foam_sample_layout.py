"""The foam-water pass's layout (half-cell runs, candidate culling, fixed lattice) changes no result."""

import numpy as np
import pytest

from foam_synthetic import context, frame, water_block
from foamfx.foam import motion, spin_transfer as transfer, types
from foamfx.foam.water_field import WaterBetween
from foamfx.kernels import hashgrid

FIELDS = ("u", "foam_type", "frac", "grad", "local_speed", "omega", "omega_pf")


def _setup(seed=3, count=4000, outlier=False):
    dx = 0.05
    rng = np.random.default_rng(seed)
    x = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), dx, seed=seed)
    if outlier:  # one particle far away: the bounding box is too large for a dense grid
        x = np.concatenate([x, [[400.0, 300.0, -500.0]]])
    v, om = rng.normal(0, 1, x.shape), rng.normal(0, 10, x.shape)
    # foam in the bulk, at the surface, just above it and far above (no water within h)
    foam = np.stack([rng.uniform(-0.1, 1.1, count), rng.uniform(0.2, 0.6, count),
                     rng.uniform(-0.1, 1.1, count)], 1)
    ctx = context(dx, lower=(-1, -1, -1), upper=(2, 2, 2))
    h = motion.kernel_support(ctx)
    field = WaterBetween(frame(1, x, v=v, omega=om), frame(2, x + v / 30.0, v=v, omega=om), h).field(0.5)
    return ctx, field, foam, rng.normal(0, 1, foam.shape), x, h


def _sample(ctx, field, foam, vf, visit):
    w_full = types.full_weight(field.h, ctx.dx, ctx.dim)
    return transfer.sample(foam, vf, field, ctx.params.motion, w_full, visit=visit, attributes=True)


def test_results_do_not_depend_on_the_visit_order_or_on_the_other_rows():
    ctx, field, foam, vf, _, _ = _setup()
    n = foam.shape[0]
    sorted_ = _sample(ctx, field, foam, vf, field.visit_order(foam))
    shuffled = _sample(ctx, field, foam, vf, np.random.default_rng(0).permutation(n))
    every_third = np.arange(0, n, 3, dtype=np.int64)
    subset = _sample(ctx, field, foam, vf, every_third)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(sorted_, name), getattr(shuffled, name))
        np.testing.assert_array_equal(getattr(sorted_, name)[every_third], getattr(subset, name)[every_third])


@pytest.mark.parametrize("hashed", [False, True])
def test_the_neighbour_set_is_every_water_particle_within_h(hashed):
    # phi = sum_p w_pf / w_full over the brute-force neighbour list, and no water: spray with phi 0
    ctx, field, foam, vf, _, h = _setup(seed=5, count=1500, outlier=hashed)
    assert field.grid.hashed == hashed
    s = _sample(ctx, field, foam, vf, field.visit_order(foam))
    xw = field.grid.points_sorted
    w_full = types.full_weight(h, ctx.dx, ctx.dim)
    r2 = ((foam[:, None, :] - xw[None, :, :]) ** 2).sum(axis=2)
    w = np.where(r2 < h * h, (1.0 - r2 / (h * h)) ** 3, 0.0) * field.wpresence[None, :]
    expected = w.sum(axis=1) / w_full
    np.testing.assert_allclose(s.frac, expected, rtol=1e-12, atol=1e-15)
    lonely = (r2 < h * h).sum(axis=1) == 0
    assert lonely.sum() > 100 and (~lonely).sum() > 100  # both kinds are exercised
    assert (s.foam_type[lonely] == types.FOAM_TYPES["spray"]).all()
    assert (s.frac[lonely] == 0.0).all()
    # the largest |v| + h |omega| among the neighbours, exactly
    speed = np.where(r2 < h * h, field.wspeed[None, :], 0.0).max(axis=1)
    np.testing.assert_array_equal(s.local_speed, speed)


def test_a_snapped_grid_keeps_its_cells_on_one_lattice_as_the_points_move():
    rng = np.random.default_rng(2)
    x = rng.uniform(0.13, 0.87, (5000, 3))
    cell = None
    for shift in (0.0, 0.011, -0.027):
        grid = hashgrid.build(x + shift, 0.04, snap=True)
        cell = grid.cell_size
        ratio = grid.origin / cell
        np.testing.assert_allclose(ratio, np.round(ratio), rtol=0, atol=1e-9)
        assert (grid.origin <= (x + shift).min(axis=0)).all()
    assert cell is not None


def test_half_cell_coordinates_halve_to_the_cell_coordinates():
    rng = np.random.default_rng(4)
    x = rng.uniform(-2.0, 3.0, (20000, 3))
    grid = hashgrid.build(x, 0.07)
    keys = np.empty(x.shape[0], dtype=np.int64)
    hashgrid.half_cell_keys(x, grid.origin, 1.0 / grid.cell_size, grid.dims, grid.table_size, keys)
    cells = np.empty(x.shape[0], dtype=np.int64)
    hashgrid.point_keys(x, grid.origin, 1.0 / grid.cell_size, grid.dims, grid.table_size, cells)
    # the key's cell part is the point's cell in the box padded by one cell on each side
    t = np.floor((x - grid.origin) / grid.cell_size).astype(np.int64) + 1
    padded = grid.dims + 2
    np.testing.assert_array_equal(keys >> 3, (t[:, 0] * padded[1] + t[:, 1]) * padded[2] + t[:, 2])
    order = hashgrid.half_cell_order(grid, x)
    assert (np.diff(keys[order]) >= 0).all()
    assert np.array_equal(np.sort(order), np.arange(x.shape[0]))
    assert cells.min() >= 0


def test_both_half_cell_sorts_give_the_same_order(monkeypatch):
    rng = np.random.default_rng(6)
    x = rng.uniform(0.0, 1.0, (3000, 3))
    grid = hashgrid.build(x, 0.05)
    assert 8 * np.prod(grid.dims + 2) > 4 * x.shape[0]  # so with no floor the two-pass sort runs
    one_sort = hashgrid.half_cell_order(grid, x)
    monkeypatch.setattr(hashgrid, "ONE_SORT_BUCKETS", 0)
    two_sorts = hashgrid.half_cell_order(grid, x)
    np.testing.assert_array_equal(one_sort, two_sorts)


def _merged_frames(seed=5):
    """Two frames with removed, born, fast and teleported water (paths of every length)."""
    rng = np.random.default_rng(seed)
    x0 = water_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), 0.05, seed=seed)
    n = x0.shape[0]
    v0 = rng.normal(0, 1, x0.shape)
    v0[:20] *= 30.0  # a few fast ones
    x1 = x0 + v0 / 30.0
    x1[20:25] = rng.uniform(0, 1, (5, 3))  # teleported between the frames: paths across the box
    ids0 = np.arange(n)
    keep = rng.random(n) > 0.05  # 5 % removed, 3 % born, the order shuffled
    born = np.arange(n, n + n // 30)
    ids1 = np.concatenate([ids0[keep], born])
    x1 = np.concatenate([x1[keep], rng.uniform(0, 1, (born.size, 3))])
    v1 = np.concatenate([v0[keep], rng.normal(0, 1, (born.size, 3))])
    order = rng.permutation(ids1.size)
    om0, om1 = rng.normal(0, 5, x0.shape), rng.normal(0, 5, x1.shape)
    return (frame(1, x0, v=v0, omega=om0, ids=ids0),
            frame(2, x1[order], v=v1[order], omega=om1[order], ids=ids1[order]))


def _seen(field, q, radius):
    """Rows (position, velocity, presence) of ``field`` within ``radius`` of q, in the field's order."""
    near = np.linalg.norm(field.water[:, :3] - q, axis=1) < radius
    return field.water[near][:, [0, 1, 2, 3, 4, 5, 9]]


@pytest.mark.parametrize("dilate", [False, True])
def test_a_field_near_points_holds_every_row_they_can_see_in_the_same_order(monkeypatch, dilate):
    if dilate:  # the many-points path: blocks around the occupied blocks instead of a box per point
        from foamfx.foam import water_field as advection
        monkeypatch.setattr(advection, "MARK_BOXES_LIMIT", 0)
    prev, nxt = _merged_frames()
    ctx = context(0.05, lower=(-1, -1, -1), upper=(2, 2, 2))
    h = motion.kernel_support(ctx)
    between = WaterBetween(prev, nxt, h)
    assert between.counts["removed"] > 0 and between.counts["born"] > 0
    rng = np.random.default_rng(1)
    points = rng.uniform([0.1, 0.1, 0.1], [0.3, 0.3, 0.3], (40, 3))  # a clump in one corner
    elsewhere = points[rng.integers(0, 40, 200)] + rng.uniform(-0.5, 0.5, (200, 3))
    for s in (0.0, 0.37, 1.0):
        whole = between.field(s)
        near = between.field(s, near=points)
        assert 0 < len(near) < 0.5 * len(whole)
        assert near.covers(points) and whole.covers(elsewhere)
        served = [near.covers(q[None]) for q in elsewhere]
        assert any(served) and not all(served)
        # every point it serves sees the same water, in the same order, as in all of the water
        for q in np.concatenate([points, elsewhere[served]]):
            np.testing.assert_array_equal(_seen(near, q, 1.5 * h), _seen(whole, q, 1.5 * h))
        # and the foam-water pass gives the same bits
        vf = rng.normal(0, 1, points.shape)
        a = transfer.sample(points, vf, near, ctx.params.motion, types.full_weight(h, ctx.dx, ctx.dim),
                            attributes=True)
        b = transfer.sample(points, vf, whole, ctx.params.motion, types.full_weight(h, ctx.dx, ctx.dim),
                            attributes=True)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # served() is what covers() sums up, point by point
    np.testing.assert_array_equal(near.served(elsewhere), served)
    assert whole.served(elsewhere).all()


def test_a_field_near_no_points_or_far_points_is_empty_and_still_samples():
    prev, nxt = _merged_frames()
    ctx = context(0.05, lower=(-1, -1, -1), upper=(2, 2, 2))
    h = motion.kernel_support(ctx)
    between = WaterBetween(prev, nxt, h)
    for near in (np.zeros((0, 3)), np.array([[50.0, 50.0, 50.0]])):
        field = between.field(0.5, near=near)
        assert len(field) <= 0.01 * len(between)  # at most the few longest paths
        assert field.covers(near)
    # still water has no long paths: a field near no points holds nothing at all
    still = frame(1, water_block((0.0, 0.0, 0.0), (0.5, 0.5, 0.5), 0.05))
    empty = WaterBetween(still, still, h).field(0.0, near=np.zeros((0, 3)))
    assert len(empty) == 0 and empty.grid.n == 0
    # foam far from every water particle: spray, the same as over all of the water
    far = np.array([[50.0, 50.0, 50.0]])
    a = transfer.sample(far, np.zeros((1, 3)), between.field(0.5, near=far), ctx.params.motion,
                        types.full_weight(h, ctx.dx, ctx.dim), attributes=True)
    b = transfer.sample(far, np.zeros((1, 3)), between.field(0.5), ctx.params.motion,
                        types.full_weight(h, ctx.dx, ctx.dim), attributes=True)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.frac[0] == 0.0
