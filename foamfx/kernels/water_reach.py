"""Which water rows can reach a set of foam points during one frame (kernels).

The foam pass merges two cached water frames by id (foamfx.foam.water_field)
and needs, at each substep, only the water that can come close to the foam.
Every merged row moves along a straight path during the frame; it is filed
once per frame under the *block* (a cube of a fixed lattice) of its path's
midpoint, with the path's half-length. A row then lies, at any time of the
frame, within ``half`` of its anchor, so a query point q can only see rows
whose anchor is within R + D of q (R: the search reach, D: the largest
half-length): marking every block that box overlaps, and taking the rows of
the marked blocks, gives a superset of the water the query can see. (The
caller files the few rows with the longest paths under an extra key that is
always marked, so D is the half-length most rows stay within.)

Merged rows are in merged order in both frames' arrays, with ``mode`` saying
which frames a row is in (foamfx.kernels.foam_water). Block keys are linear, ``(i * ny + j) * nz
+ k`` on a lattice of ``bdims`` blocks; coordinates outside are clamped to the
edge blocks on both sides (the row's and the query's), which keeps the
selection a superset because clamping never increases a distance in blocks.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange


@njit_inline
def _block(x, origin, inv_block, n):
    c = math.floor((x - origin) * inv_block)
    if c < 0.0:
        return 0
    if c > n - 1:
        return n - 1
    return int(c)


@njit_inline
def _midpoint(md, p, c, x0, x1, v0, v1, duration):
    """(midpoint, length) along axis c of merged row p's path over the frame (m)."""
    if md == 0:
        d = x1[p, c] - x0[p, c]
        return x0[p, c] + 0.5 * d, d
    if md == 1:
        return x0[p, c] + v0[p, c] * (0.5 * duration), v0[p, c] * duration
    return x1[p, c] - v1[p, c] * (0.5 * duration), v1[p, c] * duration


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def row_blocks(mode, x0, x1, v0, v1, duration, origin, inv_block, bdims, keys_out, half_out):
    """Block key of each merged row's path midpoint, and the path's half-length.

    mode : (m,) int8, 0 in both frames, 1 in the first only, 2 in the second
    only; x0, v0 / x1, v1 : (m, 3) float64, the two frames' positions (m) and
    velocities (m/s) in merged order; duration : s; origin : (3,) m;
    inv_block : 1/m; bdims : (3,) int64. A row in both frames goes from x0 to
    x1; one removed during the frame coasts from x0 along v0; one born arrives
    along v1 at x1 (foamfx.kernels.foam_water.interpolate_rows).
    keys_out : (m,) int64; half_out : (m,) float64, m (written).
    """
    for p in prange(mode.shape[0]):
        md = mode[p]
        m0, d0 = _midpoint(md, p, 0, x0, x1, v0, v1, duration)
        m1, d1 = _midpoint(md, p, 1, x0, x1, v0, v1, duration)
        m2, d2 = _midpoint(md, p, 2, x0, x1, v0, v1, duration)
        half_out[p] = 0.5 * math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        i = _block(m0, origin[0], inv_block, bdims[0])
        j = _block(m1, origin[1], inv_block, bdims[1])
        k = _block(m2, origin[2], inv_block, bdims[2])
        keys_out[p] = (i * bdims[1] + j) * bdims[2] + k


@njit_inline
def _box_blocks(q, p, reach, origin, inv_block, bdims):
    """(i0, i1, j0, j1, k0, k1): the blocks the box [q_p - reach, q_p + reach] overlaps, clamped."""
    return (_block(q[p, 0] - reach, origin[0], inv_block, bdims[0]),
            _block(q[p, 0] + reach, origin[0], inv_block, bdims[0]),
            _block(q[p, 1] - reach, origin[1], inv_block, bdims[1]),
            _block(q[p, 1] + reach, origin[1], inv_block, bdims[1]),
            _block(q[p, 2] - reach, origin[2], inv_block, bdims[2]),
            _block(q[p, 2] + reach, origin[2], inv_block, bdims[2]))


@njit
def mark_boxes(q, reach, origin, inv_block, bdims, marked):
    """Mark every block the box [q - reach, q + reach] of each query point overlaps.

    q : (n, 3) float64, m; reach : m; marked : (nblocks + 1,) bool (updated).
    """
    ny, nz = bdims[1], bdims[2]
    for p in range(q.shape[0]):
        i0, i1, j0, j1, k0, k1 = _box_blocks(q, p, reach, origin, inv_block, bdims)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    marked[(i * ny + j) * nz + k] = True


@njit
def mark_occupied(q, origin, inv_block, bdims, marked):
    """Mark the block holding each query point (q : (n, 3) float64, m; marked updated)."""
    ny, nz = bdims[1], bdims[2]
    for p in range(q.shape[0]):
        i = _block(q[p, 0], origin[0], inv_block, bdims[0])
        j = _block(q[p, 1], origin[1], inv_block, bdims[1])
        k = _block(q[p, 2], origin[2], inv_block, bdims[2])
        marked[(i * ny + j) * nz + k] = True


@njit
def dilate_axis(marked, rings, n0, n1, n2):
    """Mark every block within ``rings`` blocks of a marked one along the last axis of the
    (n0, n1, n2) block array ``marked`` (a flat bool view, updated): a sliding window count."""
    window = np.zeros(n2, dtype=np.bool_)
    for a in range(n0):
        for b in range(n1):
            base = (a * n1 + b) * n2
            count = 0
            for k in range(min(rings, n2)):
                count += marked[base + k]
            for k in range(n2):
                if k + rings < n2:
                    count += marked[base + k + rings]
                window[k] = count > 0
                if k - rings >= 0:
                    count -= marked[base + k - rings]
            for k in range(n2):
                marked[base + k] = window[k]


def mark_dilated(q, rings, origin, inv_block, bdims, marked):
    """Mark the blocks within ``rings`` blocks (per axis) of every block holding a query point.

    For many queries: one pass over the points, then a separable box dilation
    of the block array (three sliding-window passes). With rings =
    floor(reach / block) + 1 it marks a superset of :func:`mark_boxes`.
    marked : (nblocks + 1,) bool, updated (the last entry is left alone).
    Returns the blocks holding a point, (nblocks + 1,) bool: every point in one
    of them is served (its box lies within ``rings`` blocks of its own).
    """
    n0, n1, n2 = (int(d) for d in bdims)
    grid = np.zeros(n0 * n1 * n2, dtype=np.bool_)
    mark_occupied(q, origin, inv_block, bdims, grid)
    occupied = np.zeros(grid.shape[0] + 1, dtype=np.bool_)
    occupied[:-1] = grid
    # the three axes in turn, each brought last by a transposed copy
    cube = grid.reshape(n0, n1, n2)
    dilate_axis(cube.reshape(-1), rings, n0, n1, n2)
    side = np.ascontiguousarray(cube.transpose(0, 2, 1))
    dilate_axis(side.reshape(-1), rings, n0, n2, n1)
    cube = np.ascontiguousarray(side.transpose(0, 2, 1))
    front = np.ascontiguousarray(cube.transpose(2, 1, 0))
    dilate_axis(front.reshape(-1), rings, n2, n1, n0)
    cube = front.transpose(2, 1, 0)
    marked[:-1] |= cube.reshape(-1)
    return occupied


@njit_parallel
def covered(q, reach, origin, inv_block, bdims, marked, occupied, out):
    """out[p] = every block the box [q_p - reach, q_p + reach] overlaps is marked (bool (n,)).

    occupied : (nblocks + 1,) bool from :func:`mark_dilated` (a point in one of
    those blocks is served without looking further), or an empty array.
    """
    ny, nz = bdims[1], bdims[2]
    for p in prange(q.shape[0]):
        if occupied.shape[0]:
            i = _block(q[p, 0], origin[0], inv_block, bdims[0])
            j = _block(q[p, 1], origin[1], inv_block, bdims[1])
            k = _block(q[p, 2], origin[2], inv_block, bdims[2])
            if occupied[(i * ny + j) * nz + k]:
                out[p] = True
                continue
        i0, i1, j0, j1, k0, k1 = _box_blocks(q, p, reach, origin, inv_block, bdims)
        ok = True
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    ok = ok and marked[(i * ny + j) * nz + k]
        out[p] = ok


# -- per-particle substeps: how fast the water is that a point can meet during the frame ------


@njit_inline
def _row_speed(md, p, v0, o0, v1, o1, h):
    """max of |v| + h |omega| over the frames merged row p is in (m/s)."""
    top = 0.0
    if md != 2:
        top = math.sqrt(v0[p, 0] ** 2 + v0[p, 1] ** 2 + v0[p, 2] ** 2) \
            + h * math.sqrt(o0[p, 0] ** 2 + o0[p, 1] ** 2 + o0[p, 2] ** 2)
    if md != 1:
        top = max(top, math.sqrt(v1[p, 0] ** 2 + v1[p, 1] ** 2 + v1[p, 2] ** 2)
                  + h * math.sqrt(o1[p, 0] ** 2 + o1[p, 1] ** 2 + o1[p, 2] ** 2))
    return top


@njit_inline
def _level(speed, scale, cap):
    """ceil(speed * scale) (the frame's substep rule, foamfx.foam.water_field.substep_count), at most cap."""
    n = math.ceil(speed * scale - 1e-9)
    if n > cap:
        return cap
    if n < 0:
        return 0
    return int(n)


@njit_parallel
def row_levels(mode, v0, o0, v1, o1, h, scale, cap, out):
    """Each merged row's substep level: ceil((|v| + h |omega|) scale) of the faster of the frames it is
    in, at most ``cap`` (int32 (m,), written).

    mode : (m,) int8 as for :func:`row_blocks`; v0, o0 / v1, o1 : (m, 3) float64, the two frames'
    velocities (m/s) and omega (rad/s) in merged order; h : m; scale : s/m, the frame's
    duration / (cfl dx) (foamfx.foam.water_field.substep_count's rule for one row).
    """
    for p in prange(mode.shape[0]):
        out[p] = _level(_row_speed(mode[p], p, v0, o0, v1, o1, h), scale, cap)


@njit
def block_levels(keys, row_level, levels):
    """levels[k] = max(levels[k], the largest ``row_level`` of the rows filed under key k).

    keys : (m,) int64 from :func:`row_blocks`; row_level : (m,) int32 from :func:`row_levels`;
    levels : (nblocks + 1,) int32, updated (the last entry collects the always-marked rows,
    whose paths :func:`path_levels` files).
    """
    for p in range(keys.shape[0]):
        if row_level[p] > levels[keys[p]]:
            levels[keys[p]] = row_level[p]


@njit
def path_levels(rows, mode, x0, x1, v0, o0, v1, o1, duration, h, scale, cap, origin, inv_block, bdims, levels):
    """File the level of each of ``rows`` (merged rows with long paths) under every block along its
    straight path over the frame (points at most half a block apart), taking the maximum.

    rows : (k,) int64; the other arrays as for :func:`block_levels` and :func:`row_blocks`;
    levels : (nblocks + 1,) int32, updated.
    """
    ny, nz = bdims[1], bdims[2]
    a = np.empty(3)
    b = np.empty(3)
    for r in range(rows.shape[0]):
        p = rows[r]
        md = mode[p]
        lv = _level(_row_speed(md, p, v0, o0, v1, o1, h), scale, cap)
        for c in range(3):
            if md == 0:
                a[c] = x0[p, c]
                b[c] = x1[p, c]
            elif md == 1:
                a[c] = x0[p, c]
                b[c] = x0[p, c] + v0[p, c] * duration
            else:
                a[c] = x1[p, c] - v1[p, c] * duration
                b[c] = x1[p, c]
        length = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
        steps = int(math.ceil(2.0 * length * inv_block)) + 1
        for s in range(steps + 1):
            t = s / steps
            i = _block(a[0] + t * (b[0] - a[0]), origin[0], inv_block, bdims[0])
            j = _block(a[1] + t * (b[1] - a[1]), origin[1], inv_block, bdims[1])
            k = _block(a[2] + t * (b[2] - a[2]), origin[2], inv_block, bdims[2])
            key = (i * ny + j) * nz + k
            if lv > levels[key]:
                levels[key] = lv


@njit
def dilate_max(src, rings, axis, out):
    """out = the maximum of ``src`` over the window of +-rings blocks along ``axis`` (0, 1 or 2).

    src, out : (n0, n1, n2) int32 block arrays (distinct); rings >= 0.
    """
    n0, n1, n2 = src.shape
    if axis == 0:
        for j in range(n1):
            for k in range(n2):
                for i in range(n0):
                    top = src[i, j, k]
                    for d in range(max(0, i - rings), min(n0, i + rings + 1)):
                        top = max(top, src[d, j, k])
                    out[i, j, k] = top
    elif axis == 1:
        for i in range(n0):
            for k in range(n2):
                for j in range(n1):
                    top = src[i, j, k]
                    for d in range(max(0, j - rings), min(n1, j + rings + 1)):
                        top = max(top, src[i, d, k])
                    out[i, j, k] = top
    else:
        for i in range(n0):
            for j in range(n1):
                for k in range(n2):
                    top = src[i, j, k]
                    for d in range(max(0, k - rings), min(n2, k + rings + 1)):
                        top = max(top, src[i, j, d])
                    out[i, j, k] = top


@njit_parallel
def point_blocks(q, origin, inv_block, bdims, out):
    """out[p] = the linear key of the block holding q_p (clamped to the lattice), int64 (n,)."""
    ny, nz = bdims[1], bdims[2]
    for p in prange(q.shape[0]):
        i = _block(q[p, 0], origin[0], inv_block, bdims[0])
        j = _block(q[p, 1], origin[1], inv_block, bdims[1])
        k = _block(q[p, 2], origin[2], inv_block, bdims[2])
        out[p] = (i * ny + j) * nz + k
