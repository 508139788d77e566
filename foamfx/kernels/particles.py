"""Per-particle bookkeeping kernels: cell sort, permutation, advection, checks."""

import math

import numpy as np

from foamfx.core.jit import REDUCTION_BLOCK, njit, njit_inline, njit_parallel, prange


def scratch(work, name, shape, dtype=np.float64, capacity=0):
    """A scratch array of ``shape``, a view into storage kept in ``work`` (a dict).

    The storage grows by 25 % when too small (to at least ``capacity`` rows when
    given: the most a caller will ask for) and is otherwise reused, so the
    bounding box or particle count changing between substeps does not
    reallocate (and page-fault) every time. ``work=None`` allocates.
    """
    size = int(np.prod(shape))
    if work is None:
        return np.empty(shape, dtype=dtype)
    store = work.get(name)
    if store is None or store.dtype != dtype or store.shape[0] < size:
        rest = int(np.prod(shape[1:])) if len(shape) > 1 else 1
        store = np.empty(max(size + size // 4, int(capacity) * rest), dtype=dtype)
        work[name] = store
    return store[:size].reshape(shape)


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def cell_index(x, origin, dx, nx, ny, nz, out):
    """Flat cell index ``(i * ny + j) * nz + k`` of each particle (clamped into the grid).

    x : (n, 3) float64, m; out : (n,) int64
    """
    for p in prange(x.shape[0]):
        i = min(max(int(math.floor((x[p, 0] - origin[0]) / dx)), 0), nx - 1)
        j = min(max(int(math.floor((x[p, 1] - origin[1]) / dx)), 0), ny - 1)
        k = min(max(int(math.floor((x[p, 2] - origin[2]) / dx)), 0), nz - 1)
        out[p] = (i * ny + j) * nz + k


@njit_parallel
def gather_rows(src, order, dst):
    """dst[i] = src[order[i]] for 2D arrays (n, m)."""
    m = src.shape[1]
    for i in prange(order.shape[0]):
        s = order[i]
        for c in range(m):
            dst[i, c] = src[s, c]


@njit_parallel
def scatter_rows(src, order, dst):
    """dst[order[i]] = src[i] for 2D arrays (n, m): the inverse of :func:`gather_rows`, in place."""
    m = src.shape[1]
    for i in prange(order.shape[0]):
        d = order[i]
        for c in range(m):
            dst[d, c] = src[i, c]


def _rows2d(array):
    if not array.flags.c_contiguous:
        raise ValueError("particles: a row permutation needs C-contiguous arrays")
    return array.reshape(array.shape[0], -1)


def permute_into(array, order, dst):
    """dst = array[order] (rows; any trailing shape; dst C-contiguous, of that shape and dtype)."""
    if array.shape[0]:
        gather_rows(_rows2d(array), order, _rows2d(dst))
    return dst


def unpermute_into(array, order, dst):
    """dst[order] = array: the inverse of :func:`permute_into`, in place."""
    if array.shape[0]:
        scatter_rows(_rows2d(array), order, _rows2d(dst))
    return dst


def permute(array, order):
    """A copy of ``array`` with rows in ``order`` (any trailing shape, any dtype)."""
    if array.shape[0] == 0:
        return array.copy()
    flat = array.reshape(array.shape[0], -1)
    out = np.empty_like(flat)
    gather_rows(flat, order, out)
    return out.reshape(array.shape)


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def reflect_into_box(x, vel, lower, upper):
    """Keep particles inside [lower, upper] (m) by mirroring them at the bounds.

    A particle that crossed a bound by d is put back d inside it (at most
    half the box), and the velocity component that carried it out is zeroed.
    Mirroring rather than clamping keeps particles that hit a wall together
    from being stacked onto one plane, which would pack them ever denser and
    lose volume. A zero-width axis (the 2D slab's z) pins that coordinate.
    """
    for p in prange(x.shape[0]):
        for a in range(3):
            lo = lower[a]
            hi = upper[a]
            if x[p, a] < lo:
                x[p, a] = min(2.0 * lo - x[p, a], 0.5 * (lo + hi))
                if vel[p, a] < 0.0:
                    vel[p, a] = 0.0
            elif x[p, a] > hi:
                x[p, a] = max(2.0 * hi - x[p, a], 0.5 * (lo + hi))
                if vel[p, a] > 0.0:
                    vel[p, a] = 0.0


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def frame_acceleration(v, v_frame, frame_dt, d_out):
    """The acceleration each particle had over a frame: d = |v - v_frame| / frame_dt (paper §3.1.1).

    v : (n, 3) float64, m/s, velocity at the end of the frame (after every
    projection, collision and wall step). v_frame : (n, 3) float32, m/s,
    velocity at its start (or at emission). frame_dt : s. d_out : (n,) float32, m/s^2.
    """
    inv = 1.0 / frame_dt
    for p in prange(v.shape[0]):
        ax = v[p, 0] - v_frame[p, 0]
        ay = v[p, 1] - v_frame[p, 1]
        az = v[p, 2] - v_frame[p, 2]
        d_out[p] = math.sqrt(ax * ax + ay * ay + az * az) * inv


@njit  # serial, as frame_acceleration
def frame_acceleration_vector(v, v_frame, fps, out):
    """out = (v - v_frame) * fps, the frame's acceleration vector, straight into ``out``.

    v : (n, 3) float64, m/s; v_frame : (n, 3) float32, m/s; fps : 1/s;
    out : (n, 3) float64 or float32, m/s^2. Computed in float64 and rounded once
    into ``out``: the numbers of ``((v - v_frame) * fps).astype(out.dtype)``
    without its two (n, 3) float64 temporaries.
    """
    for p in range(v.shape[0]):
        for a in range(3):
            out[p, a] = (v[p, a] - v_frame[p, a]) * fps


@njit_parallel
def _count_nonfinite_blocks(flat, partial):
    nblocks = partial.shape[0]
    for b in prange(nblocks):
        lo = b * REDUCTION_BLOCK
        hi = min(lo + REDUCTION_BLOCK, flat.shape[0])
        c = 0
        for i in range(lo, hi):
            if not math.isfinite(flat[i]):
                c += 1
        partial[b] = c


def count_nonfinite(array):
    """Number of NaN/Inf entries of a float array (parallel, deterministic)."""
    flat = np.ascontiguousarray(array).reshape(-1)
    if flat.size == 0:
        return 0
    partial = np.zeros((flat.size + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK, dtype=np.int64)
    _count_nonfinite_blocks(flat, partial)
    return int(partial.sum())


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def _max_norm_blocks(v, partial):
    for b in prange(partial.shape[0]):
        lo = b * REDUCTION_BLOCK
        hi = min(lo + REDUCTION_BLOCK, v.shape[0])
        m = 0.0
        for i in range(lo, hi):
            s = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
            if s > m:
                m = s
        partial[b] = m


@njit_inline
def box_init(partial, b):
    """Row b of a (nblocks, 7) bounds table: an empty box (lower 3, upper 3) and no bad rows."""
    for c in range(3):
        partial[b, c] = np.inf
        partial[b, 3 + c] = -np.inf
    partial[b, 6] = 0.0


@njit_inline
def box_add(partial, b, x0, x1, x2):
    """Grow row b of a bounds table by the point (x0, x1, x2); a non-finite point counts as bad."""
    if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)):
        partial[b, 6] += 1.0
        return
    partial[b, 0] = min(partial[b, 0], x0)
    partial[b, 1] = min(partial[b, 1], x1)
    partial[b, 2] = min(partial[b, 2], x2)
    partial[b, 3] = max(partial[b, 3], x0)
    partial[b, 4] = max(partial[b, 4], x1)
    partial[b, 5] = max(partial[b, 5], x2)


def box_result(partial):
    """(lower (3,), upper (3,), bad rows) of a bounds table (an empty table: an empty box)."""
    if partial.shape[0] == 0:
        return np.full(3, np.inf), np.full(3, -np.inf), 0
    return partial[:, :3].min(axis=0), partial[:, 3:6].max(axis=0), int(partial[:, 6].sum())


@njit_parallel
def _bounds_blocks(x, partial):
    for b in prange(partial.shape[0]):
        box_init(partial, b)
        for i in range(b * REDUCTION_BLOCK, min((b + 1) * REDUCTION_BLOCK, x.shape[0])):
            box_add(partial, b, x[i, 0], x[i, 1], x[i, 2])


def bounds(x):
    """(lower (3,), upper (3,), rows with a NaN or Inf) of an (n, 3) float64 array; one parallel pass
    (numpy's axis-0 min, max and isfinite take several times longer on (n, 3) rows)."""
    partial = np.empty(((x.shape[0] + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK, 7))
    _bounds_blocks(np.ascontiguousarray(x, dtype=np.float64), partial)
    return box_result(partial)


@njit_parallel
def _max_speed_scale_blocks(v, omega, h, partial):
    for b in prange(partial.shape[0]):
        top = 0.0
        for p in range(b * REDUCTION_BLOCK, min((b + 1) * REDUCTION_BLOCK, v.shape[0])):
            top = max(top, math.sqrt(v[p, 0] ** 2 + v[p, 1] ** 2 + v[p, 2] ** 2)
                      + h * math.sqrt(omega[p, 0] ** 2 + omega[p, 1] ** 2 + omega[p, 2] ** 2))
        partial[b] = top


def max_speed_scale(v, omega, h):
    """max over rows of |v| + h |omega| (m/s): v, omega (n, 3) m/s and rad/s, h in m."""
    if v.shape[0] == 0:
        return 0.0
    partial = np.zeros((v.shape[0] + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK)
    _max_speed_scale_blocks(v, omega, float(h), partial)
    return float(partial.max())


def max_speed(v):
    """max |v| over rows of an (n, 3) array, m/s."""
    if v.shape[0] == 0:
        return 0.0
    partial = np.zeros((v.shape[0] + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK)
    _max_norm_blocks(v, partial)
    return float(np.sqrt(partial.max()))


@njit_inline
def _clump_push(x, cell_start, p, i, j, k, nx, ny, nz, spacing):
    """Half the overlap with every neighbour (this and the adjacent cells) closer than ``spacing``."""
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for a in range(max(i - 1, 0), min(i + 2, nx)):
        for b in range(max(j - 1, 0), min(j + 2, ny)):
            for d in range(max(k - 1, 0), min(k + 2, nz)):
                cc = (a * ny + b) * nz + d
                for q in range(cell_start[cc], cell_start[cc + 1]):
                    if q == p:
                        continue
                    rx = x[p, 0] - x[q, 0]
                    ry = x[p, 1] - x[q, 1]
                    rz = x[p, 2] - x[q, 2]
                    r = math.sqrt(rx * rx + ry * ry + rz * rz)
                    if r < spacing and r > 1e-12:
                        push = 0.5 * (spacing - r) / r
                        sx += push * rx
                        sy += push * ry
                        sz += push * rz
    return sx, sy, sz


@njit_parallel
def clump_shifts(x, cell_start, cells, offsets, nx, ny, nz, spacing, out):
    """Displacements (m) that spread the particles of overfull cells.

    x : (n, 3) float64 sorted by cell; cell_start : (nx*ny*nz + 1,) int64;
    cells : (m,) int64, the overfull cells (``counts > threshold``); offsets : (m + 1,)
    int64, row of ``out`` where each cell's particles start. Each neighbour (same or
    adjacent cell) closer than ``spacing`` pushes a particle away by half the overlap.
    out : (offsets[-1], 3) float64, one row per particle of those cells, in order.

    The interpolated MAC velocity is not divergence-free point by point, so
    slow water drifts into stagnation points near the floor and packs there:
    the one place FLIP loses volume. Only packed cells pay for this pass.
    """
    for t in prange(cells.shape[0]):
        c = cells[t]
        i = c // (ny * nz)
        j = (c // nz) % ny
        k = c % nz
        row = offsets[t]
        for p in range(cell_start[c], cell_start[c + 1]):
            sx, sy, sz = _clump_push(x, cell_start, p, i, j, k, nx, ny, nz, spacing)
            out[row, 0] = sx
            out[row, 1] = sy
            out[row, 2] = sz
            row += 1


@njit  # serial: only the overfull cells' particles
def apply_clump_shifts(x, cell_start, cells, shift, planar):
    """x += shift for the particles of ``cells`` (rows of :func:`clump_shifts`); z kept when planar."""
    row = 0
    for t in range(cells.shape[0]):
        c = cells[t]
        for p in range(cell_start[c], cell_start[c + 1]):
            x[p, 0] += shift[row, 0]
            x[p, 1] += shift[row, 1]
            if not planar:
                x[p, 2] += shift[row, 2]
            row += 1
