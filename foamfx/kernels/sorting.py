"""Stable counting sort of integer keys (cell sorts of the solver, the hash grid, the angular lattice)."""

import numba
import numpy as np

from foamfx.core.jit import njit, njit_parallel, prange


@njit
def _counting_sort_serial(keys, nkeys, start_out, order_out):
    """Stable counting sort of ``keys`` in ``[0, nkeys)``.

    keys : (n,) int64; start_out : (nkeys + 1,) int64, run starts (written);
    order_out : (n,) int64, indices sorted by key, ties in input order (written).
    Serial: the scatter order is what makes the sort stable.
    """
    start_out[:] = 0
    for p in range(keys.shape[0]):
        start_out[keys[p] + 1] += 1
    for c in range(nkeys):
        start_out[c + 1] += start_out[c]
    cursor = start_out[:-1].copy()
    for p in range(keys.shape[0]):
        c = keys[p]
        order_out[cursor[c]] = p
        cursor[c] += 1


@njit_parallel
def _chunk_histograms(keys, bounds, counts):
    """counts[c, k] += the keys k in rows bounds[c]:bounds[c + 1] (one chunk per thread)."""
    for c in prange(counts.shape[0]):
        for p in range(bounds[c], bounds[c + 1]):
            counts[c, keys[p]] += 1


@njit
def _chunk_offsets(counts, start_out):
    """Exclusive prefix sum of ``counts`` in (key, chunk) order, in place; writes the run starts."""
    total = 0
    for k in range(counts.shape[1]):
        start_out[k] = total
        for c in range(counts.shape[0]):
            here = counts[c, k]
            counts[c, k] = total
            total += here
    start_out[counts.shape[1]] = total


@njit_parallel
def _chunk_scatter(keys, bounds, offsets, order_out):
    for c in prange(offsets.shape[0]):
        for p in range(bounds[c], bounds[c + 1]):
            k = keys[p]
            order_out[offsets[c, k]] = p
            offsets[c, k] += 1


#: counting_sort splits the keys into one chunk per thread from this many keys per chunk on.
PARALLEL_SORT_MIN = 1 << 18


def counting_sort(keys, nkeys, start_out, order_out):
    """Stable counting sort of ``keys`` in ``[0, nkeys)``.

    keys : (n,) int64; start_out : (nkeys + 1,) int64, run starts (written);
    order_out : (n,) int64, indices sorted by key, ties in input order (written).
    Large inputs with few keys per row are sorted in one chunk per thread (a
    histogram each, one prefix sum over (key, chunk), then each chunk
    scatters its rows in order): the same output as the serial sort.
    """
    n = keys.shape[0]
    chunks = min(numba.get_num_threads(), n // PARALLEL_SORT_MIN)
    if chunks < 2 or nkeys * chunks > n:
        _counting_sort_serial(keys, nkeys, start_out, order_out)
        return
    bounds = (np.arange(chunks + 1, dtype=np.int64) * n) // chunks
    counts = np.zeros((chunks, nkeys), dtype=np.int64)
    _chunk_histograms(keys, bounds, counts)
    _chunk_offsets(counts, start_out)
    _chunk_scatter(keys, bounds, counts, order_out)
