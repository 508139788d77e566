"""The foam substep's bookkeeping kernels equal the numpy expressions they replace, bit for bit."""

import numpy as np

from foamfx.kernels import foam_substep, particles
from foamfx.kernels.foam_sample import BUBBLE, FAST_SURFACE, SPRAY, SURFACE


def _rows(n=5000, seed=3):
    rng = np.random.default_rng(seed)
    return rng, rng.normal(size=(n, 3)), rng.normal(size=(n, 3))


def test_heun_mean_averages_where_the_prediction_saw_water_and_keeps_the_start_elsewhere():
    rng, u, u_ahead = _rows()
    local, local_ahead = rng.random(len(u)), rng.random(len(u))
    frac = np.where(rng.random(len(u)) < 0.3, 0.0, rng.random(len(u)))
    found = frac > 0.0
    want_u, want_local = u.copy(), local.copy()
    want_u[found] = 0.5 * (want_u[found] + u_ahead[found])
    np.maximum(want_local, local_ahead, out=want_local, where=found)
    foam_substep.heun_mean(u, local, u_ahead, local_ahead, frac)
    assert np.array_equal(u, want_u) and np.array_equal(local, want_local)
    assert 0 < found.sum() < len(u)


def test_moved_from_flags_and_counts_the_rows_farther_than_the_limit():
    rng, x, _ = _rows()
    x_pred = x + 0.01 * rng.normal(size=x.shape)
    limit2 = 0.015 ** 2
    out = np.empty(len(x), dtype=np.bool_)
    count = foam_substep.moved_from(x, x_pred, limit2, out)
    want = ((x - x_pred) ** 2).sum(axis=1) > limit2
    assert np.array_equal(out, want) and count == want.sum() > 0


def test_max_speed_ratio_is_over_carried_foam_above_the_floor_only():
    rng, _, v = _rows()
    foam_type = rng.choice([SPRAY, SURFACE, FAST_SURFACE, BUBBLE], size=len(v)).astype(np.int32)
    local = rng.random(len(v))
    local[::5] = 1e-6  # under the floor: no ratio
    keep = ((foam_type == SURFACE) | (foam_type == FAST_SURFACE)) & (local > 1e-3)
    want = float((np.sqrt((v[keep] ** 2).sum(axis=1)) / local[keep]).max())
    assert foam_substep.max_speed_ratio(v, foam_type, local, 1e-3) == want
    # spray with a far larger ratio does not count; nothing carried: 0
    v[foam_type == SPRAY] *= 1e6
    assert foam_substep.max_speed_ratio(v, foam_type, local, 1e-3) == want
    assert foam_substep.max_speed_ratio(v, np.full(len(v), SPRAY, dtype=np.int32), local, 1e-3) == 0.0


def test_unpermute_into_puts_every_row_back_where_permute_into_took_it():
    rng, x, _ = _rows()
    order = rng.permutation(len(x))
    for a in (x, rng.integers(0, 9, size=len(x)).astype(np.int32), rng.random(len(x))):
        moved = particles.permute_into(a, order, np.empty_like(a))
        assert np.array_equal(moved, a[order])
        back = np.zeros_like(a)
        particles.unpermute_into(moved, order, back)
        assert np.array_equal(back, a)
