"""Base advection's water: two cached frames merged by id, at any time between them.

The foam follows the water particles themselves (Kim and Lee; Ihmsen et al.
2012, docs/methods.md §1.2, §2.5): the velocity at a foam particle is the
kernel-weighted (Shepard) average of the water particles within the support
h, found through the shared hash grid (:mod:`foamfx.kernels.hashgrid`). The
same neighbours give Eq. (15)'s sum, so one pass yields both; a grid velocity
would need a second structure and is not in the water cache
(docs/foam_motion.md, "Advection source", has the measurement).

Between two cached frames the water is interpolated by persistent id, at
frame fraction s in [0, 1]:

- an id in both frames: position, velocity and omega linear in s;
- an id only in the first frame (the solver removed it during the frame):
  it coasts on, x0 + v0 s T, and its kernel weight fades as 1 - s;
- an id only in the second frame (born during the frame): it arrives along
  x1 - v1 (1 - s) T, its weight growing as s.

So the water a foam particle sees changes continuously in time, also across
frames, and particles that exist in one frame only never pop in or out.

A field can hold only the water that can come near given points (the foam
about to be sampled): every merged row is filed once per frame under the
block of its path's midpoint (:mod:`foamfx.kernels.water_reach`), and the
blocks within reach of the points give a superset of what they can see, in
the same order, so their samples are the same bits as over all of the water
(docs/foam_motion.md, "Only the water near the foam").
"""

import math
import time

import numpy as np

from foamfx.core.jit import REDUCTION_BLOCK
from foamfx.core.errors import CacheError, NumericalError
from foamfx.kernels import foam_sample, foam_water, hashgrid, particles, water_reach


def match_ids(id0, id1):
    """Rows of ids in both arrays and in one only.

    Returns (both0, both1, only0, only1): int64 index arrays with
    ``id0[both0] == id1[both1]``; ``only0`` / ``only1`` index the ids missing
    from the other frame. Ids must be unique within each frame.
    """
    id0 = np.asarray(id0, dtype=np.int64)
    id1 = np.asarray(id1, dtype=np.int64)
    if id0.shape == id1.shape and np.array_equal(id0, id1):
        rows = np.arange(id0.shape[0], dtype=np.int64)
        empty = np.zeros(0, dtype=np.int64)
        return rows, rows, empty, empty
    n0, n1 = id0.shape[0], id1.shape[0]
    if n0 and n1 and min(id0.min(), id1.min()) >= 0 and max(id0.max(), id1.max()) < 4 * (n0 + n1) + 1024:
        return _match_dense(id0, id1, int(max(id0.max(), id1.max())) + 1)
    o0 = np.argsort(id0, kind="stable")
    o1 = np.argsort(id1, kind="stable")
    s0 = id0[o0]
    s1 = id1[o1]
    if (s0.size > 1 and not (np.diff(s0) > 0).all()) or (s1.size > 1 and not (np.diff(s1) > 0).all()):
        raise ValueError("water ids are not unique within a frame")
    pos = np.searchsorted(s1, s0)
    pos_c = np.minimum(pos, max(s1.size - 1, 0))
    found = (pos < s1.size) & (s1[pos_c] == s0) if s1.size else np.zeros(s0.size, dtype=bool)
    in1 = np.zeros(s1.size, dtype=bool)
    in1[pos_c[found]] = True
    return o0[found], o1[pos_c[found]], o0[~found], o1[~in1]


def _match_dense(id0, id1, size):
    """:func:`match_ids` for ids in 0..size-1 with size a few times the count (the solver's and the
    importer's ids): a lookup table instead of two sorts, O(n) (0.33 s instead of 1.37 s at 2.5 M).
    Rows come in each frame's own order."""
    rows1 = np.full(size, -1, dtype=np.int64)
    rows1[id1] = np.arange(id1.shape[0], dtype=np.int64)
    seen0 = np.zeros(size, dtype=bool)
    seen0[id0] = True
    if np.count_nonzero(rows1 >= 0) != id1.shape[0] or np.count_nonzero(seen0) != id0.shape[0]:
        raise ValueError("water ids are not unique within a frame")
    pos = rows1[id0]
    found = pos >= 0
    both0 = np.flatnonzero(found)
    both1 = pos[both0]
    in1 = np.zeros(id1.shape[0], dtype=bool)
    in1[both1] = True
    return both0, both1, np.flatnonzero(~found), np.flatnonzero(~in1)


def _in_merged_order(frame, rows, scratch, side):
    """(x, v, omega) of ``frame``'s water in merged order: row p is the frame's row ``rows[p]``
    (rows where it is -1 are never read).

    The frame's own arrays when its rows are already there (rows[p] = p, as
    when both frames hold the same ids in the same order); otherwise copies
    (the solver re-sorts its particles by cell every step, so the next frame's
    rows of the same ids jump about): once per frame, and every field then
    reads them in sequence. ``scratch``: a dict of reused buffers or None.
    """
    present = rows >= 0
    if bool((rows[present] == np.flatnonzero(present)).all()):
        return frame.x, frame.v, frame.omega
    source = np.where(present, rows, 0)
    copies = []
    for name in ("x", "v", "omega"):
        out = particles.scratch(scratch, f"merged_{side}_{name}", (rows.shape[0], 3), np.float64)
        particles.gather_rows(getattr(frame, name), source, out)
        copies.append(out)
    return tuple(copies)


class WaterField:
    """The water at one instant, ready for the foam-water pass.

    grid : HashGrid over the water positions (cell = h); water : (nw,
    foam_sample.WATER_COLS) float64, the packed rows the pass reads, in the
    grid's sorted order: position (m), velocity (m/s), omega (rad/s), presence
    weight, |v| + h |omega| (m/s); wv, womega, wpresence, wspeed are views of
    its columns; h : m; s : the frame fraction it is at. ``reach`` (None for
    all of the water) tells which points it serves exactly
    (:meth:`WaterBetween.field`).
    """

    def __init__(self, grid, water, h, s=0.0, reach=None):
        self.grid = grid
        self.water = water
        self.wv = water[:, 3:6]
        self.womega = water[:, 6:9]
        self.wpresence = water[:, 9]
        self.wspeed = water[:, 10]
        self.h = float(h)
        self.s = float(s)
        self.reach = reach

    def __len__(self):
        return self.water.shape[0]

    def visit_order(self, x):
        """An order of the points ``x`` (n, 3) by the half-cell they fall in (int64 (n,)).

        Foam of one half-cell shares one gathered list of water candidates in
        :func:`foamfx.kernels.foam_sample.sample_water`, and cells follow each
        other in memory order, so consecutive queries find their water in
        cache. Points with no water within h (beyond the padded box) go last.
        """
        return hashgrid.half_cell_order(self.grid, x)

    def served(self, x):
        """(n,) bool: the points of ``x`` (n, 3) that see here all the water they would see in all of it."""
        if self.reach is None:
            return np.ones(x.shape[0], dtype=np.bool_)
        return self.reach.served(x)

    def covers(self, x):
        """True when every point of ``x`` (n, 3) is :meth:`served`."""
        return bool(self.served(x).all())


class _Reach:
    """The blocks a field's water was taken from (foamfx.kernels.water_reach), for :meth:`covers`."""

    def __init__(self, lattice, marked, radius, occupied=None):
        self.lattice = lattice
        self.marked = marked
        self.radius = radius
        self.occupied = np.zeros(0, dtype=np.bool_) if occupied is None else occupied

    def served(self, x):
        ok = np.empty(x.shape[0], dtype=np.bool_)
        origin, inv_block, bdims = self.lattice
        water_reach.covered(np.ascontiguousarray(x, dtype=np.float64), self.radius, origin, inv_block, bdims,
                            self.marked, self.occupied, ok)
        return ok


#: The block lattice of the water's paths has at most this many blocks (the block grows past it).
MAX_BLOCKS = 1 << 22
#: This share of the water, the rows with the longest paths in the frame (and only paths longer
#: than a block), is kept in every field instead of widening every point's reach by their length:
#: a few fast particles must not make every field the whole water.
LONG_PATH_SHARE = 1e-3
#: A field near points that would hold this share of the water holds all of it (a superset
#: gives the same samples, and saves picking the rows out).
WHOLE_SHARE = 0.9
#: Point-by-point marking while it touches at most this many blocks; block dilation past it.
MARK_BOXES_LIMIT = 1 << 23


class WaterBetween:
    """Water frames ``prev`` and ``next`` (foamfx.foam.water.WaterFrame) merged by id.

    Merged rows are [in both frames | in the first only | in the second only],
    each frame's rows in their own order; ``x0, v0, o0`` and ``x1, v1, o1``
    hold the two frames in that order (a frame's own arrays where its rows are
    already there), ``mode`` which frames a row is in. :meth:`field` gives the water at any frame fraction, all of it or
    only the rows that can come near a set of points.
    """

    def __init__(self, prev, next_, h, scratch=None):
        """scratch : None, or a dict of buffers to reuse (kept by the caller from frame to frame):
        the merge's copies and every :meth:`field` built with ``scratch=True`` write them (the
        previous such field is then overwritten: a frame's substeps need one at a time; so does
        a WaterBetween made later with the same dict)."""
        t0 = time.perf_counter()
        self._scratch = scratch
        self.h = float(h)
        self.time0 = float(prev.time)
        self.duration = float(next_.time) - float(prev.time)
        if not self.duration >= 0.0:
            raise CacheError(f"water frames {prev.frame} and {next_.frame}: out of order "
                             f"(t = {prev.time} s, then {next_.time} s)")
        try:
            both0, both1, only0, only1 = match_ids(prev.id, next_.id)
        except ValueError as e:
            raise CacheError(f"water frames {prev.frame} and {next_.frame}: {e}") from None
        self.counts = {"both": int(both0.size), "removed": int(only0.size), "born": int(only1.size)}
        none0 = np.full(only1.size, -1, dtype=np.int64)
        none1 = np.full(only0.size, -1, dtype=np.int64)
        r0 = np.concatenate([both0, only0, none0]) if only0.size or only1.size else both0
        r1 = np.concatenate([both1, none1, only1]) if only0.size or only1.size else both1
        self.mode = np.concatenate([np.zeros(both0.size, dtype=np.int8), np.ones(only0.size, dtype=np.int8),
                                    np.full(only1.size, 2, dtype=np.int8)])
        self.x0, self.v0, self.o0 = _in_merged_order(prev, r0, scratch, 0)
        self.x1, self.v1, self.o1 = _in_merged_order(next_, r1, scratch, 1)
        lo0, hi0, speed0 = prev.extent(self.h)
        lo1, hi1, speed1 = next_.extent(self.h)
        # the largest |v| + h |omega| of either frame: every merged row is a row of one of them
        self._max_speed = max(speed0, speed1)
        self._lower, self._upper = np.minimum(lo0, lo1), np.maximum(hi0, hi1)
        self._blocks = None
        self.match_seconds = time.perf_counter() - t0

    def __len__(self):
        return self.mode.shape[0]

    def max_speed(self):
        """Largest |v| + h |omega| of the water in either frame (m/s)."""
        return self._max_speed

    def _file_rows(self):
        """File every merged row under its path's block (once, on the first field near points)."""
        if self._blocks is not None:
            return self._blocks
        m = len(self)
        cell = self.h * (1.0 + hashgrid.CELL_MARGIN)
        extent = np.maximum(self._upper - self._lower, 0.0) if m else np.zeros(3)
        block = max(cell, float(np.prod(extent + cell) / MAX_BLOCKS) ** (1.0 / 3.0))
        bdims = np.maximum(np.ceil(extent / block).astype(np.int64) + 1, 1)
        origin = self._lower.copy() if m else np.zeros(3)
        keys = np.empty(m, dtype=np.int64)
        half = np.empty(m)
        water_reach.row_blocks(self.mode, self.x0, self.x1, self.v0, self.v1,
                               self.duration, origin, 1.0 / block, bdims, keys, half)
        longest = float(half.max()) if m else 0.0
        nblocks = int(np.prod(bdims))
        if longest > block:
            # the longest LONG_PATH_SHARE of the paths go into every field (key nblocks: always
            # marked) instead of widening every point's box by their length
            longest = max(block, float(np.quantile(half, 1.0 - LONG_PATH_SHARE)))
            keys[half > longest] = nblocks
        per_block = np.bincount(keys, minlength=nblocks + 1)
        self._blocks = ((origin, 1.0 / block, bdims), block, keys, longest, nblocks, per_block)
        return self._blocks

    def _near_rows(self, near):
        """The merged rows that can come within reach of the points ``near``, and the field's _Reach."""
        lattice, block, keys, longest, nblocks, per_block = self._file_rows()
        origin, inv_block, bdims = lattice
        # a foam-water pass reads the rows within one cell of the foam's half-cell (edge cell / 2):
        # 1.5 cells; two, for round-off. The row's path lies within ``longest`` of its anchor
        cell = self.h * (1.0 + hashgrid.CELL_MARGIN)
        radius = 2.0 * cell + longest
        marked = np.zeros(nblocks + 1, dtype=np.bool_)
        marked[nblocks] = True
        per_point = float(np.prod(np.minimum(2.0 * radius / block + 2.0, bdims)))
        occupied = None
        if near.shape[0] * per_point <= MARK_BOXES_LIMIT:
            water_reach.mark_boxes(near, radius, origin, inv_block, bdims, marked)
        else:
            occupied = water_reach.mark_dilated(near, int(radius / block) + 1, origin, inv_block, bdims, marked)
        if int(per_block[marked].sum()) >= WHOLE_SHARE * len(self):
            return None, None  # (nearly) every row: all of the water, without picking them out
        rows = np.flatnonzero(marked[keys])
        return rows, _Reach(lattice, marked, radius, occupied)

    def substep_levels(self, x, foam_speed, dx, params):
        """Substeps of the frame for each point of ``x`` (n, 3) m: int64 (n,).

        Point i gets the least n >= max(min_substeps, its own level) with every
        water row that it can meet during the frame, moving n cfl dx at most,
        at level <= n; a row's level is :func:`substep_count`'s rule for its own
        |v| + h |omega| (the larger of its two frames), a point's own level the
        rule for ``foam_speed`` (n,) m/s. "Can meet": the row's path comes
        within 2 cells of the point's reach (as :meth:`field` picks rows), so
        the n taken holds for the whole frame. Never more than the frame-wide
        count, :func:`substep_count` of the largest speed (docs/foam_motion.md,
        "Substeps per particle").
        """
        n = x.shape[0]
        cap = int(params.max_substeps)
        if n == 0 or self.duration <= 0.0 or len(self) == 0:
            return np.full(n, substep_count(float(foam_speed.max()) if n else 0.0, self.duration, dx, params),
                           dtype=np.int64)
        lattice, block, keys, longest, nblocks, _ = self._file_rows()
        origin, inv_block, bdims = lattice
        scale = self.duration / (float(params.cfl) * float(dx))
        levels = np.zeros(nblocks + 1, dtype=np.int32)
        row_level = np.empty(len(self), dtype=np.int32)
        water_reach.row_levels(self.mode, self.v0, self.o0, self.v1, self.o1, self.h, scale, cap + 1, row_level)
        water_reach.block_levels(keys, row_level, levels)
        long_rows = np.flatnonzero(keys == nblocks)
        if long_rows.size:
            water_reach.path_levels(long_rows, self.mode, self.x0, self.x1, self.v0, self.o0, self.v1, self.o1,
                                    self.duration, self.h, scale, cap + 1, origin, inv_block, bdims, levels)
        cube = levels[:-1].reshape(tuple(int(d) for d in bdims))
        other = np.empty_like(cube)
        point_keys = np.empty(n, dtype=np.int64)
        water_reach.point_blocks(np.ascontiguousarray(x, dtype=np.float64), origin, inv_block, bdims, point_keys)
        own = np.ceil(np.asarray(foam_speed, dtype=np.float64) * scale - 1e-9)
        chosen = np.zeros(n, dtype=np.int64)
        cell = self.h * (1.0 + hashgrid.CELL_MARGIN)
        reach0 = 2.0 * cell + longest
        rings_done = 0
        lo = int(params.min_substeps)
        for m in range(lo, cap + 1):
            rings = int(math.ceil((reach0 + m * float(params.cfl) * float(dx)) * inv_block))
            if rings > rings_done:
                for axis in range(3):
                    water_reach.dilate_max(cube, rings - rings_done, axis, other)
                    cube, other = other, cube
                rings_done = rings
            fits = (chosen == 0) & (own <= m) & (cube.reshape(-1)[point_keys] <= m)
            chosen[fits] = m
        chosen[chosen == 0] = cap
        return chosen

    def field(self, s, timings=None, near=None, scratch=False):
        """The :class:`WaterField` at frame fraction ``s`` in [0, 1] (time time0 + s duration).

        near : None for all of the water, or points (n, 3) m: then only the rows that can
        come within reach of them (the same result for those points, less work when they
        cover part of the water; :meth:`WaterField.served` tells which other points it serves).
        scratch : write the buffers of the constructor's ``scratch`` dict, overwriting the last
        field built so.
        """
        bufs = self._scratch if scratch else None
        t0 = time.perf_counter()
        s = float(min(max(s, 0.0), 1.0))
        reach = None
        rows = None
        if near is not None and len(self):
            near = np.ascontiguousarray(near, dtype=np.float64).reshape(-1, 3)
            rows, reach = self._near_rows(near)
        whole = rows is None
        if whole:
            rows = np.arange(len(self), dtype=np.int64)
        t1 = time.perf_counter()
        k = rows.shape[0]
        x = particles.scratch(bufs, "x", (k, 3), np.float64, len(self))
        partial = np.empty(((k + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK, 7))
        foam_water.interpolate_rows(rows, self.mode, self.x0, self.x1, self.v0, self.v1, s, self.duration,
                                    x, partial)
        lo, hi, bad = particles.box_result(partial)
        if bad:
            raise NumericalError("foam motion: interpolated water positions are NaN or Inf")
        t2 = time.perf_counter()
        # cells on a fixed lattice: the foam's half-cell order of the frame stays valid
        corners = (lo, hi) if k else None
        grid = hashgrid.build(x, self.h, snap=True, scratch=bufs, bounds=corners, sort_points=False)
        t3 = time.perf_counter()
        water = particles.scratch(bufs, "water", (k, foam_sample.WATER_COLS), np.float64, len(self))
        foam_water.gather_water(grid.order, x, rows, whole, self.mode, self.v0, self.v1, self.o0, self.o1,
                                s, self.h, water)
        grid.points_sorted = water[:, :3]  # the positions in grid order, as a view
        t4 = time.perf_counter()
        if timings is not None:
            timings["fields"] = timings.get("fields", 0) + 1
            timings["select"] = timings.get("select", 0.0) + (t1 - t0)
            timings["interpolate"] = timings.get("interpolate", 0.0) + (t2 - t1)
            timings["gather"] = timings.get("gather", 0.0) + (t4 - t3)
            timings["grid"] = timings.get("grid", 0.0) + (t3 - t2)
        return WaterField(grid, water, self.h, s, reach)


def substep_count(max_speed, duration, dx, params):
    """Substeps for one frame: nobody crosses more than ``params.cfl`` cells per substep.

    max_speed : m/s, the largest water or foam speed; duration : s; dx : m;
    params : MotionSection (cfl, min_substeps, max_substeps).
    """
    if duration <= 0.0 or not math.isfinite(max_speed):
        return params.min_substeps
    n = math.ceil(max_speed * duration / (params.cfl * dx) - 1e-9)
    return int(min(max(n, params.min_substeps), params.max_substeps))
