"""Uniform-grid neighbour search for particles (water, and later foam querying water).

Points are binned into cubic cells whose edge is the search radius, then
sorted by cell with a stable counting sort, so a cell's points are one
contiguous run of :attr:`HashGrid.order`. A query within ``radius`` visits the
3 x 3 x 3 block of cells around it (more rings if it asks for a larger radius
than the grid was built for) and tests the distance of each point found.

Two layouts, chosen by :func:`build`:

- **dense**: one slot per cell of the points' bounding box, used when the box
  has at most ``max(n, 2**20)`` cells (memory: 8 bytes per cell). A cell's key
  is its linear index ``(i * ny + j) * nz + k``.
- **hashed**: a spatial hash table of fixed size (the next power of two
  >= n, at least 1024) when the box would be too large (a few spray particles
  far from the splash). A cell's key is ``(73856093 i ^ 19349663 j ^ 83492791 k)
  mod table_size``; several cells may share a slot, the distance test removes
  the strangers and a query never visits one slot twice.

"Within radius" means ``|q - p| < radius`` (strict). The cell edge is the
radius enlarged by one part in a million, so round-off at cell borders can
never hide a neighbour. Everything is deterministic: the same points give the
same order and the same neighbour lists, whatever the thread count.
"""

import math

import numpy as np

from foamfx.core.jit import njit_inline, njit_parallel, prange
from foamfx.kernels.particles import bounds as point_bounds, gather_rows, scratch as scratch_array
from foamfx.kernels.sorting import counting_sort  # noqa: F401  (the solver imports it from here)

#: A dense layout is used while the bounding box has at most max(n, this) cells.
DENSE_MIN_CELLS = 1 << 20
#: Smallest hash table.
MIN_TABLE_SIZE = 1024
#: Relative enlargement of the cell edge over the radius (round-off margin).
CELL_MARGIN = 1e-6
#: half_cell_order sorts in one pass while its buckets are at most max(4 n, this).
ONE_SORT_BUCKETS = 1 << 23
#: Queries are processed in blocks of this many (one scratch array per block).
QUERY_BLOCK = 1024

_P1, _P2, _P3 = 73856093, 19349663, 83492791
#: Cell coordinates are clipped to +-this (a point far outside gets a far, finite cell).
COORD_CLIP = float(1 << 40)


class HashGrid:
    """A built neighbour grid over ``points``; see :func:`build`.

    Attributes
    ----------
    cell_size : float, m (search radius times 1 + 1e-6)
    origin : (3,) float64, m -- lower corner of cell (0, 0, 0)
    dims : (3,) int64 -- cells per axis of the bounding box (dense layout)
    table_size : int -- hash slots, 0 for the dense layout
    cell_start : (nkeys + 1,) int64 -- points of key ``c`` are
        ``order[cell_start[c]:cell_start[c + 1]]``
    order : (n,) int64 -- point indices sorted by key (stable)
    points_sorted : (n, 3) float64, m -- ``points[order]``, for cache-friendly queries
    """

    def __init__(self, cell_size, origin, dims, table_size, cell_start, order, points_sorted):
        self.cell_size = float(cell_size)
        self.origin = origin
        self.dims = dims
        self.table_size = int(table_size)
        self.cell_start = cell_start
        self.order = order
        self.points_sorted = points_sorted

    @property
    def hashed(self):
        return self.table_size > 0

    @property
    def n(self):
        return self.order.shape[0]

    def kernel_args(self):
        """The arrays and scalars every query kernel takes, in order."""
        return (self.cell_start, self.order, self.points_sorted, self.origin,
                1.0 / self.cell_size, self.dims, self.table_size)

    def rings(self, radius):
        """Cells to visit on each side of the query's cell for ``radius``."""
        return max(1, int(math.ceil(radius / self.cell_size)))

    def __repr__(self):
        layout = f"hashed({self.table_size})" if self.hashed else f"dense{tuple(self.dims)}"
        return f"HashGrid(n={self.n}, cell_size={self.cell_size:.6g}, {layout})"


# -- building -----------------------------------------------------------------


@njit_inline
def cell_coord(x, origin, inv_cell):
    """Integer cell coordinate of one float coordinate (clipped far outside)."""
    c = (x - origin) * inv_cell
    if c > COORD_CLIP:
        c = COORD_CLIP
    elif c < -COORD_CLIP:
        c = -COORD_CLIP
    return np.int64(math.floor(c))


@njit_inline
def cell_key(i, j, k, dims, table_size):
    """Key of cell (i, j, k): dense linear index, hash slot, or -1 if outside the dense box."""
    if table_size > 0:
        h = (i * _P1) ^ (j * _P2) ^ (k * _P3)
        return h & (table_size - 1)
    if i < 0 or j < 0 or k < 0 or i >= dims[0] or j >= dims[1] or k >= dims[2]:
        return -1
    return (i * dims[1] + j) * dims[2] + k


@njit_parallel
def point_keys(points, origin, inv_cell, dims, table_size, keys_out):
    """Cell key of every point.

    points : (n, 3) float64, m; origin : (3,) float64, m; inv_cell : 1/m;
    dims : (3,) int64; table_size : int (0 = dense); keys_out : (n,) int64.
    """
    for p in prange(points.shape[0]):
        i = cell_coord(points[p, 0], origin[0], inv_cell)
        j = cell_coord(points[p, 1], origin[1], inv_cell)
        k = cell_coord(points[p, 2], origin[2], inv_cell)
        keys_out[p] = cell_key(i, j, k, dims, table_size)


def build(points, radius, mode="auto", snap=False, scratch=None, bounds=None, sort_points=True):
    """Build a neighbour grid over ``points`` for searches within ``radius``.

    Parameters
    ----------
    points : (n, 3) float64, m
    radius : float, m, > 0 -- the cell edge (the search radius queries use most)
    mode : "auto" (dense when the bounding box has at most max(n, 2**20)
        cells, hashed otherwise), "dense" or "hashed"
    snap : bool -- put the origin on the lattice of multiples of the cell edge
        (instead of the points' lower corner), so grids built over moving
        points keep the same cell boundaries and a sort by cell made on one
        stays a sort by cell on the next
    scratch : None, or a dict whose arrays the grid reuses (grown as needed): a
        series of grids over large point sets then writes the same memory
        instead of fresh pages each time; a grid built with it is overwritten
        by the next one built with the same dict
    bounds : None, or the points' (lower (3,), upper (3,)) when the caller has them
        (finite points only: they are not checked again)
    sort_points : False leaves ``points_sorted`` None (the caller writes the
        points in grid order itself)

    Returns
    -------
    HashGrid
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    radius = float(radius)
    if not (radius > 0.0 and math.isfinite(radius)):
        raise ValueError(f"hashgrid: radius must be a positive finite number, got {radius}")
    if mode not in ("auto", "dense", "hashed"):
        raise ValueError(f"hashgrid: unknown mode {mode!r}")
    n = points.shape[0]
    if bounds is None:
        lo, hi, bad = point_bounds(points)
        if bad:
            raise ValueError("hashgrid: points contain NaN or Inf")
    else:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    if not n:
        lo, hi = np.zeros(3), np.zeros(3)
    cell = radius * (1.0 + CELL_MARGIN)
    origin = lo.astype(np.float64)
    if snap:
        origin = np.floor(origin / cell) * cell
        # round-off: every point must lie at or above the origin
        origin = np.where(origin > lo, origin - cell, origin)
    # the same rounding as point_keys, and monotone, so every point's cell is inside dims
    dims = np.array([cell_coord(hi[a], origin[a], 1.0 / cell) + 1 for a in range(3)],
                    dtype=np.int64)
    if mode == "auto":
        cells = float(np.prod(dims.astype(np.float64)))
        mode = "dense" if cells <= max(n, DENSE_MIN_CELLS) else "hashed"
    if mode == "dense":
        table_size, nkeys = 0, int(np.prod(dims))
    else:
        table_size = max(MIN_TABLE_SIZE, 1 << max(0, n - 1).bit_length())
        nkeys = table_size
    keys = scratch_array(scratch, "grid_keys", (n,), np.int64)
    point_keys(points, origin, 1.0 / cell, dims, table_size, keys)
    cell_start = np.empty(nkeys + 1, dtype=np.int64)
    order = scratch_array(scratch, "grid_order", (n,), np.int64)
    counting_sort(keys, nkeys, cell_start, order)
    points_sorted = None
    if sort_points:
        points_sorted = scratch_array(scratch, "grid_points_sorted", (n, 3), np.float64)
        gather_rows(points, order, points_sorted)
    return HashGrid(cell, origin, dims, table_size, cell_start, order, points_sorted)


# -- half-cells (foamfx.kernels.foam_sample's runs) ---------------------------


@njit_inline
def half_cell_coord(x, origin, inv_cell):
    """Integer half-cell coordinate (cells of edge cell / 2) of one float coordinate.

    floor(2 t) with t = (x - origin) inv_cell clipped as in :func:`cell_coord`, so
    ``half_cell_coord >> 1`` is :func:`cell_coord` of the same x (the doubling is exact).
    """
    c = (x - origin) * inv_cell
    if c > COORD_CLIP:
        c = COORD_CLIP
    elif c < -COORD_CLIP:
        c = -COORD_CLIP
    return np.int64(math.floor(2.0 * c))


@njit_parallel
def half_cell_keys(x, origin, inv_cell, dims, table_size, keys_out):
    """Sort keys that put points of one half-cell together, cells in memory order.

    x : (n, 3) float64, m; a grid's origin, inv_cell, dims, table_size.
    keys_out : (n,) int64, written: 8 * cell + octant, where ``cell`` is the
    dense index of the point's cell in the grid box padded by one cell on every
    side, or (hashed grid) its hash slot, and ``octant`` (0-7) its half-cell
    within the cell. Points farther out of a dense box get 8 * (padded cell
    count): no grid point lies within one cell edge of them.
    """
    ny, nz = dims[1] + 2, dims[2] + 2
    far = 8 * (dims[0] + 2) * ny * nz
    for p in prange(x.shape[0]):
        hi = half_cell_coord(x[p, 0], origin[0], inv_cell)
        hj = half_cell_coord(x[p, 1], origin[1], inv_cell)
        hk = half_cell_coord(x[p, 2], origin[2], inv_cell)
        octant = (hi & 1) * 4 + (hj & 1) * 2 + (hk & 1)
        ci, cj, ck = hi >> 1, hj >> 1, hk >> 1
        if table_size > 0:
            keys_out[p] = 8 * cell_key(ci, cj, ck, dims, table_size) + octant
        elif ci < -1 or cj < -1 or ck < -1 or ci > dims[0] or cj > dims[1] or ck > dims[2]:
            keys_out[p] = far
        else:
            keys_out[p] = 8 * (((ci + 1) * ny + cj + 1) * nz + ck + 1) + octant


def half_cell_order(grid, x):
    """An order of the points ``x`` (n, 3) by :func:`half_cell_keys` (int64 (n,), stable).

    One counting sort over the keys while its buckets (8 per padded cell) stay
    within max(4 n, ONE_SORT_BUCKETS); past that two stable ones (octant, then cell), with
    buckets for the cells only.
    """
    n = x.shape[0]
    keys = np.empty(n, dtype=np.int64)
    half_cell_keys(x, grid.origin, 1.0 / grid.cell_size, grid.dims, grid.table_size, keys)
    nkeys = int(keys.max()) + 1 if n else 1
    order = np.empty(n, dtype=np.int64)
    if nkeys <= max(4 * n, ONE_SORT_BUCKETS):
        counting_sort(keys, nkeys, np.empty(nkeys + 1, dtype=np.int64), order)
        return order
    cells = keys >> 3
    counting_sort(keys & 7, 8, np.empty(9, dtype=np.int64), order)
    by_cell = np.empty(n, dtype=np.int64)
    counting_sort(cells[order], (nkeys >> 3) + 1, np.empty((nkeys >> 3) + 2, dtype=np.int64), by_cell)
    return order[by_cell]


# -- querying -----------------------------------------------------------------


@njit_inline
def block_keys(i0, j0, k0, i1, j1, k1, dims, table_size, keys_out):
    """Distinct keys of the cells (i, j, k) with i0 <= i <= i1, j0 <= j <= j1, k0 <= k <= k1.

    Writes them to ``keys_out`` (at least the block's cell count, int64) and
    returns how many. Dense: only cells inside the box. Hashed: each slot at most once.
    """
    count = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for k in range(k0, k1 + 1):
                key = cell_key(i, j, k, dims, table_size)
                if key < 0:
                    continue
                if table_size > 0:
                    seen = False
                    for m in range(count):
                        if keys_out[m] == key:
                            seen = True
                            break
                    if seen:
                        continue
                keys_out[count] = key
                count += 1
    return count


@njit_inline
def stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys_out):
    """Distinct keys of the cells within ``rings`` cells of a query point.

    Writes them to ``keys_out`` ((2 rings + 1)**3,) int64 and returns how many.
    Dense: only cells inside the box. Hashed: each slot at most once.
    A non-finite query gets no cells.
    """
    if not (math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz)):
        return 0
    ci = cell_coord(qx, origin[0], inv_cell)
    cj = cell_coord(qy, origin[1], inv_cell)
    ck = cell_coord(qz, origin[2], inv_cell)
    return block_keys(ci - rings, cj - rings, ck - rings, ci + rings, cj + rings, ck + rings,
                      dims, table_size, keys_out)


@njit_inline
def _count_one(qx, qy, qz, r2, cell_start, points_sorted, nkeys_found, keys):
    count = 0
    for m in range(nkeys_found):
        key = keys[m]
        for s in range(cell_start[key], cell_start[key + 1]):
            dx = qx - points_sorted[s, 0]
            dy = qy - points_sorted[s, 1]
            dz = qz - points_sorted[s, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                count += 1
    return count


@njit_parallel
def count_kernel(queries, radius, rings, cell_start, order, points_sorted, origin, inv_cell,
                 dims, table_size, counts_out):
    """Number of points within ``radius`` (strict) of each query.

    queries : (m, 3) float64, m; radius : m; rings : cells per side to visit;
    the grid arrays as from :meth:`HashGrid.kernel_args`; counts_out : (m,) int64.
    """
    nq = queries.shape[0]
    r2 = radius * radius
    side = 2 * rings + 1
    nblocks = (nq + QUERY_BLOCK - 1) // QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for q in range(b * QUERY_BLOCK, min(nq, (b + 1) * QUERY_BLOCK)):
            qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
            nk = stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys)
            counts_out[q] = _count_one(qx, qy, qz, r2, cell_start, points_sorted, nk, keys)


@njit_parallel
def fill_kernel(queries, radius, rings, cell_start, order, points_sorted, origin, inv_cell,
                dims, table_size, offsets, indices_out):
    """Write the neighbour indices of each query into its CSR row.

    offsets : (m + 1,) int64 from the counts; indices_out : (offsets[-1],) int64,
    row q = ``indices_out[offsets[q]:offsets[q + 1]]`` in ascending point index.
    """
    nq = queries.shape[0]
    r2 = radius * radius
    side = 2 * rings + 1
    nblocks = (nq + QUERY_BLOCK - 1) // QUERY_BLOCK
    for b in prange(nblocks):
        keys = np.empty(side * side * side, dtype=np.int64)
        for q in range(b * QUERY_BLOCK, min(nq, (b + 1) * QUERY_BLOCK)):
            qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
            nk = stencil_keys(qx, qy, qz, origin, inv_cell, dims, table_size, rings, keys)
            w = offsets[q]
            for m in range(nk):
                key = keys[m]
                for s in range(cell_start[key], cell_start[key + 1]):
                    dx = qx - points_sorted[s, 0]
                    dy = qy - points_sorted[s, 1]
                    dz = qz - points_sorted[s, 2]
                    if dx * dx + dy * dy + dz * dz < r2:
                        indices_out[w] = order[s]
                        w += 1
            indices_out[offsets[q]:w].sort()


def _queries(queries):
    return np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)


def count_neighbours(grid, queries, radius):
    """Number of grid points within ``radius`` of each query point.

    grid : HashGrid; queries : (m, 3) float64, m (need not be grid points; a
    grid point queried counts itself); radius : m. Returns (m,) int64.
    """
    queries = _queries(queries)
    counts = np.zeros(queries.shape[0], dtype=np.int64)
    if grid.n:
        count_kernel(queries, float(radius), grid.rings(radius), *grid.kernel_args(), counts)
    return counts


def neighbour_pairs(grid, queries, radius):
    """CSR neighbour lists: ``(offsets (m+1,) int64, indices (nnz,) int64)``.

    The neighbours of query ``q`` are ``indices[offsets[q]:offsets[q+1]]``,
    ascending point indices into the points the grid was built from.
    """
    queries = _queries(queries)
    counts = count_neighbours(grid, queries, radius)
    offsets = np.zeros(queries.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    indices = np.empty(int(offsets[-1]), dtype=np.int64)
    if grid.n and indices.size:
        fill_kernel(queries, float(radius), grid.rings(radius), *grid.kernel_args(),
                    offsets, indices)
    return offsets, indices
