"""P2G's gather over face x-planes equals the two-colour slab scatter it replaced, bit for bit.

The reference below is the scatter foamfx used before issue #26 (kernels/apic.py
then): particles sorted by cell, 2-cell x-slabs ``[2s, 2s + 2)``, the even slabs
first, then the odd ones, each slab's particles in order, every particle adding
its 8 stencil corners per component in (di, dj, dk) order.
"""

import numba
import numpy as np
import pytest

from foamfx.kernels import apic
from foamfx.kernels import p2g as gather
from foamfx.kernels import particles as pk
from foamfx.kernels.sorting import counting_sort
from helpers import needs_threads


@numba.njit(cache=False)
def _scatter_reference(x, v, C, slab_start, affine, origin, dx, faces_num, faces_den):
    ox, oy, oz = origin[0], origin[1], origin[2]
    nslabs = slab_start.shape[0] - 1
    for colour in range(2):
        for s in range(colour, nslabs, 2):
            for p in range(slab_start[s], slab_start[s + 1]):
                px, py, pz = x[p, 0], x[p, 1], x[p, 2]
                for a in range(3):
                    num = faces_num[a]
                    den = faces_den[a]
                    nx, ny, nz = num.shape
                    i0, j0, k0, i1, j1, k1, fx, fy, fz = apic.component_stencil(
                        px, py, pz, a, ox, oy, oz, dx, nx, ny, nz)
                    offx = 0.0 if a == 0 else 0.5
                    offy = 0.0 if a == 1 else 0.5
                    offz = 0.0 if a == 2 else 0.5
                    for di in range(2):
                        i = i1 if di else i0
                        wx = fx if di else 1.0 - fx
                        for dj in range(2):
                            j = j1 if dj else j0
                            wy = fy if dj else 1.0 - fy
                            for dk in range(2):
                                k = k1 if dk else k0
                                wz = fz if dk else 1.0 - fz
                                wgt = wx * wy * wz
                                if wgt == 0.0:
                                    continue
                                val = v[p, a]
                                if affine:
                                    val += (C[p, a, 0] * (ox + (i + offx) * dx - px)
                                            + C[p, a, 1] * (oy + (j + offy) * dx - py)
                                            + C[p, a, 2] * (oz + (k + offz) * dx - pz))
                                num[i, j, k] += wgt * val
                                den[i, j, k] += wgt


def _face_shapes(shape):
    nx, ny, nz = shape
    return [(nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1)]


def _sorted_particles(shape, dx, origin, n, seed):
    """n particles in the box (some on cell walls, a few just outside it), sorted by cell."""
    rng = np.random.default_rng(seed)
    size = np.array(shape) * dx
    x = origin + rng.uniform(-0.02, 1.02, (n, 3)) * size
    on_walls = rng.random(n) < 0.1  # exactly on a cell boundary
    x[on_walls] = origin + np.floor(rng.uniform(0, 1, (on_walls.sum(), 3)) * np.array(shape)) * dx
    # leave some cell columns empty, pile some up: uneven work per plane
    x = x[(x[:, 0] - origin[0]) // dx != 2]
    x = np.concatenate([x, origin + rng.uniform(0.6, 0.7, (n // 4, 3)) * size])
    if shape[2] == 1:
        x[:, 2] = origin[2] + 0.5 * dx
    nx, ny, nz = shape
    keys = np.empty(len(x), dtype=np.int64)
    pk.cell_index(x, origin, dx, nx, ny, nz, keys)
    start = np.empty(nx * ny * nz + 1, dtype=np.int64)
    order = np.empty(len(x), dtype=np.int64)
    counting_sort(keys, nx * ny * nz, start, order)
    x = np.ascontiguousarray(x[order])
    v = rng.normal(0.0, 1.0, (len(x), 3))
    C = rng.normal(0.0, 20.0, (len(x), 3, 3)).astype(np.float32)
    return x, v, C, start


def _reference(x, v, C, start, shape, affine, origin, dx):
    nx, ny, nz = shape
    idx = np.minimum(np.arange((nx + 1) // 2 + 1) * 2 * ny * nz, nx * ny * nz)
    num = [np.zeros(s) for s in _face_shapes(shape)]
    den = [np.zeros(s) for s in _face_shapes(shape)]
    _scatter_reference(x, v, C, start[idx].copy(), affine, origin, dx, numba.typed.List(num),
                       numba.typed.List(den))
    return num, den


def _gather(x, v, C, start, shape, affine, origin, dx, bounds=None):
    faces = [np.full(s, np.nan) for s in _face_shapes(shape) for _ in range(2)]  # p2g overwrites
    if bounds is None:
        bounds = gather.plane_blocks(start, shape[1] * shape[2], shape[0] + 1)
    gather.p2g(x, v, C, start, np.asarray(bounds, dtype=np.int64), affine, origin, dx, *faces)
    return faces[0::2], faces[1::2]


CASES = [((9, 7, 5), True), ((9, 7, 5), False), ((8, 6, 1), True), ((1, 4, 3), False), ((12, 3, 4), True)]


@pytest.mark.parametrize("shape, affine", CASES)
def test_gather_p2g_equals_the_slab_scatter_bit_for_bit(shape, affine):
    dx, origin = 0.1, np.array([-0.3, 0.2, 1.0])
    x, v, C, start = _sorted_particles(shape, dx, origin, 3000, sum(shape))
    ref_num, ref_den = _reference(x, v, C, start, shape, affine, origin, dx)
    num, den = _gather(x, v, C, start, shape, affine, origin, dx)
    for a in range(3):
        assert np.array_equal(num[a], ref_num[a]), a
        assert np.array_equal(den[a], ref_den[a]), a
    assert all(d.sum() > 0 for d in den)


def _partitions(nplanes, start, column):
    """Every way the solver or a caller may cut the planes: one run, one per plane, by particle
    count for 1-5 threads, and odd fixed cuts."""
    yield [0, nplanes]
    yield list(range(nplanes + 1))
    for threads in range(1, 6):
        yield gather.plane_blocks(start, column, nplanes, threads)
    yield [0, 1, 4, nplanes]
    yield [0, nplanes - 1, nplanes]


@pytest.mark.parametrize("shape", [(10, 6, 5), (7, 5, 1)])
def test_any_cut_into_plane_runs_and_a_dropped_affine_view_give_the_same_faces(shape):
    dx, origin = 0.05, np.zeros(3)
    x, v, C, start = _sorted_particles(shape, dx, origin, 2000, 1)
    zero = np.broadcast_to(np.zeros((1, 3, 3), dtype=np.float32), (len(x), 3, 3))  # Particles.drop_affine
    ref = _reference(x, v, zero, start, shape, False, origin, dx)
    for bounds in _partitions(shape[0] + 1, start, shape[1] * shape[2]):
        num, den = _gather(x, v, zero, start, shape, False, origin, dx, bounds)
        assert all(np.array_equal(a, b) for a, b in zip(num + den, ref[0] + ref[1])), bounds


def test_plane_blocks_cut_the_particles_evenly():
    shape, dx, origin = (64, 8, 8), 1.0 / 64, np.zeros(3)
    x, v, C, start = _sorted_particles(shape, dx, origin, 40000, 5)
    x = x[x[:, 0] < 0.4]  # water on one side of the tank only
    keys = np.empty(len(x), dtype=np.int64)
    pk.cell_index(x, origin, dx, *shape, keys)
    start = np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=64 * 8 * 8))])
    column = start[np.arange(65) * 64]
    for threads in (1, 2, 3, 8):
        bounds = gather.plane_blocks(start, 64, 65, threads)
        assert bounds[0] == 0 and bounds[-1] == 65 and np.all(np.diff(bounds) > 0)
        assert len(bounds) - 1 <= threads
        counts = np.diff(column[np.minimum(bounds, 64)])
        assert counts.max() <= len(x) / threads + 2 * column.max() / 8, (threads, counts)


@needs_threads
def test_gather_p2g_does_not_depend_on_the_thread_count():
    shape, dx, origin = (16, 8, 8), 0.05, np.zeros(3)
    x, v, C, start = _sorted_particles(shape, dx, origin, 20000, 2)
    previous = numba.get_num_threads()
    results = []
    try:
        for threads in sorted({1, previous}):
            numba.set_num_threads(threads)
            results.append(_gather(x, v, C, start, shape, True, origin, dx))
    finally:
        numba.set_num_threads(previous)
    one, many = results
    assert all(np.array_equal(a, b) for a, b in zip(one[0] + one[1], many[0] + many[1]))
