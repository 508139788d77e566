"""The counting sort: stable, and the per-thread chunked path gives the serial path's output."""

import numpy as np
import pytest

from foamfx.kernels import sorting
from helpers import needs_threads


def _reference(keys, nkeys):
    order = np.argsort(keys, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=nkeys))])
    return start, order


@pytest.mark.parametrize("n, nkeys", [(0, 4), (7, 3), (1 << 20, 1000), (1 << 20, 400_000)])
def test_counting_sort_is_stable_and_matches_a_stable_argsort(n, nkeys):
    rng = np.random.default_rng(n + nkeys)
    keys = rng.integers(0, nkeys, n).astype(np.int64)
    start = np.empty(nkeys + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    sorting.counting_sort(keys, nkeys, start, order)
    ref_start, ref_order = _reference(keys, nkeys)
    np.testing.assert_array_equal(start, ref_start)
    np.testing.assert_array_equal(order, ref_order)


@needs_threads
def test_the_chunked_path_runs_and_equals_the_serial_one():
    rng = np.random.default_rng(3)
    n, nkeys = 1 << 20, 5000
    keys = np.sort(rng.integers(0, nkeys, n)).astype(np.int64)[rng.permutation(n) % 97 != 0]
    n = keys.shape[0]
    assert min(sorting.numba.get_num_threads(), n // sorting.PARALLEL_SORT_MIN) >= 2  # chunked
    serial = (np.empty(nkeys + 1, dtype=np.int64), np.empty(n, dtype=np.int64))
    chunked = (np.empty(nkeys + 1, dtype=np.int64), np.empty(n, dtype=np.int64))
    sorting._counting_sort_serial(keys, nkeys, *serial)
    sorting.counting_sort(keys, nkeys, *chunked)
    np.testing.assert_array_equal(serial[0], chunked[0])
    np.testing.assert_array_equal(serial[1], chunked[1])
