"""Base advection's water: two cached frames merged by id, at any time between them.

The foam follows the water particles themselves (Kim and Lee; Ihmsen et al.
2012, methods.md §1.2, §2.5): the velocity at a foam particle is the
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
"""

import math
import time

import numpy as np

from foamfx.errors import CacheError, NumericalError
from foamfx.kernels import foam_sample, foam_water, hashgrid

MODE_BOTH, MODE_REMOVED, MODE_BORN = 0, 1, 2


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


def _largest_speed(v, omega, h):
    if not v.shape[0]:
        return 0.0
    return float((np.sqrt((v * v).sum(axis=1)) + h * np.sqrt((omega * omega).sum(axis=1))).max())


class WaterField:
    """The water at one instant, ready for the foam-water pass.

    grid : HashGrid over the water positions (cell = h); water : (nw,
    foam_sample.WATER_COLS) float64, the packed rows the pass reads, in the
    grid's sorted order: position (m), velocity (m/s), omega (rad/s), presence
    weight, |v| + h |omega| (m/s); wv, womega, wpresence, wspeed are views of
    its columns; h : m.
    """

    def __init__(self, grid, water, h):
        self.grid = grid
        self.water = water
        self.wv = water[:, 3:6]
        self.womega = water[:, 6:9]
        self.wpresence = water[:, 9]
        self.wspeed = water[:, 10]
        self.h = float(h)

    def visit_order(self, x):
        """An order of the points ``x`` (n, 3) by the half-cell they fall in (int64 (n,)).

        Foam of one half-cell shares one gathered list of water candidates in
        :func:`foamfx.kernels.foam_sample.sample_water`, and cells follow each
        other in memory order, so consecutive queries find their water in
        cache. Points with no water within h (beyond the padded box) go last.
        """
        return hashgrid.half_cell_order(self.grid, x)


class WaterBetween:
    """Water frames ``prev`` and ``next`` (foamfx.foam.water.WaterFrame) merged by id."""

    def __init__(self, prev, next_, h, box=None):
        """``box``: None for all of the water, or a function of the water's largest speed
        (:meth:`max_speed`, m/s) returning (lower, upper) (m): only the water inside that box
        at either frame is merged (the foam's reach, foamfx.foam.motion.reach)."""
        t0 = time.perf_counter()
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
        # the largest |v| + h |omega| of either frame: every merged row is a row of one of them
        self._max_speed = max(_largest_speed(prev.v, prev.omega, self.h), _largest_speed(next_.v, next_.omega, self.h))
        if box is not None:
            lower, upper = box(self._max_speed)
            if all(x.shape[0] == 0 or ((x.min(axis=0) >= lower).all() and (x.max(axis=0) <= upper).all())
                   for x in (prev.x, next_.x)):
                box = None  # the foam's reach covers all of the water: nothing to leave out
        if box is not None:

            def inside(x):
                return ((x >= lower) & (x <= upper)).all(axis=1)

            near = inside(prev.x[both0]) | inside(next_.x[both1])
            both0, both1 = both0[near], both1[near]
            only0, only1 = only0[inside(prev.x[only0])], only1[inside(next_.x[only1])]
        parts0 = (both0, only0, only1)

        def merged(a0, a1):
            # rows: [in both | first frame only | second frame only]; a missing side copies the other
            return (np.concatenate([a0[both0], a0[only0], a1[only1]]),
                    np.concatenate([a1[both1], a0[only0], a1[only1]]))

        self.x0, self.x1 = merged(prev.x, next_.x)
        self.v0, self.v1 = merged(prev.v, next_.v)
        self.o0, self.o1 = merged(prev.omega, next_.omega)
        self.mode = np.concatenate([np.full(p.size, m, dtype=np.int8)
                                    for p, m in zip(parts0, (MODE_BOTH, MODE_REMOVED, MODE_BORN))])
        m = self.mode.shape[0]
        self._x = np.empty((m, 3))
        self._water = np.empty((m, foam_sample.WATER_COLS))
        self.match_seconds = time.perf_counter() - t0

    def __len__(self):
        return self.mode.shape[0]

    def max_speed(self):
        """Largest |v| + h |omega| of the water in either frame (m/s), all of it (``box`` or not)."""
        return self._max_speed

    def field(self, s, timings=None):
        """The :class:`WaterField` at frame fraction ``s`` in [0, 1] (time time0 + s duration)."""
        t0 = time.perf_counter()
        s = float(min(max(s, 0.0), 1.0))
        foam_water.interpolate_positions(self.x0, self.x1, self.v0, self.v1, self.mode, s,
                                          self.duration, self._x)
        t1 = time.perf_counter()
        if len(self) and not np.isfinite(self._x).all():
            raise NumericalError("foam motion: interpolated water positions are NaN or Inf")
        # cells on a fixed lattice: the foam's half-cell order of the frame stays valid
        grid = hashgrid.build(self._x, self.h, snap=True)
        t2 = time.perf_counter()
        foam_water.gather_water(grid.order, grid.points_sorted, self.v0, self.v1, self.o0, self.o1,
                                self.mode, s, self.h, self._water)
        t3 = time.perf_counter()
        if timings is not None:
            timings["interpolate"] = timings.get("interpolate", 0.0) + (t1 - t0) + (t3 - t2)
            timings["grid"] = timings.get("grid", 0.0) + (t2 - t1)
        return WaterField(grid, self._water, self.h)


def substep_count(max_speed, duration, dx, params):
    """Substeps for one frame: nobody crosses more than ``params.cfl`` cells per substep.

    max_speed : m/s, the largest water or foam speed; duration : s; dx : m;
    params : MotionSection (cfl, min_substeps, max_substeps).
    """
    if duration <= 0.0 or not math.isfinite(max_speed):
        return params.min_substeps
    n = math.ceil(max_speed * duration / (params.cfl * dx) - 1e-9)
    return int(min(max(n, params.min_substeps), params.max_substeps))
