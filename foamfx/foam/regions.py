"""Candidate regions and their triangles (paper §3.1.2, Eqs. 6-8, 10; docs/methods.md §4).

Regions, on the nodes of the projective space::

    C  = {d > gamma}              (Eq. 6)  acceleration region
    C* = {d > gamma and f > beta} (Eq. 10) wave region, a part of C

``d`` is the acceleration map D (m/s^2) and ``f`` the curvature map F (1/m,
positive on crests, :mod:`foamfx.foam.curvature`). Foam is born in two
disjoint parts of C: wave foam in C*, surface foam in C minus C*.

Marching squares. A cell is the square between four neighbouring nodes. Each
region's inside part of a cell is the convex polygon of its inside corners and
the midpoints of the edges whose ends differ, listed counter-clockwise, and is
fan-triangulated from its first vertex (a full cell gives two triangles, a
single corner one). The two saddle cases (diagonally opposite corners inside)
are resolved by the cell centre: the corners are joined by a hexagon when the
centre belongs to the region, else they become two corner triangles. For C the
centre is in when the cell's mean d exceeds gamma; for its two parts
:func:`saddle_centres` decides so that the wave and surface triangles never
overlap and together are exactly C's triangles.

Back to 3D (Eqs. 7-8): a vertex at pixel ``(x_p, y_p)`` with projected depth
``z_p`` is ``Q ((-1 + 2 x_p / W) w, (-1 + 2 y_p / H) w, z_p, w)`` with
``w = (1 - q_43 z_p) / (q_41 (-1 + 2 x_p / W) + q_42 (-1 + 2 y_p / H) + q_44)``,
which makes the homogeneous coordinate 1 (no perspective divide on z).
"""

import numpy as np

from foamfx.core.jit import njit_inline, njit_parallel, prange

#: Node labels of the two birth regions: outside both, in C (acceleration, Eq. 6) only, in C* (Eq. 10).
OUTSIDE, IN_C, IN_C_STAR = 0, 1, 2
#: Counter-clockwise corners of a cell (di, dj) from its lower-left node, y up.
_CORNERS = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.int64)


def region_labels(D, F, gamma, beta):
    """(ny, nx) int8 labels: IN_C_STAR where d > gamma and f > beta, IN_C where only d > gamma."""
    labels = np.zeros(D.shape, dtype=np.int8)
    in_c = D > gamma
    labels[in_c] = IN_C
    labels[in_c & (F > beta)] = IN_C_STAR
    return labels


def saddle_centres(labels, D, F, gamma, beta):
    """{IN_C_STAR: (ny-1, nx-1) bool, IN_C: ...}: whether a region joins its saddle cells' diagonal.

    Only matters in cells where the region holds two opposite corners and not
    the other two. The other diagonal decides: both outside C -> join when the
    cell's mean d > gamma (as C's own triangulation does); one outside, one the
    other region -> join (C's polygon there is a pentagon containing the
    centre); both the other region -> the cell's mean f decides, wave when it
    is > beta, so exactly one of the two joins. The two regions' triangles then
    never overlap and together are C's triangulation.
    """
    corners = (labels[:-1, :-1], labels[:-1, 1:], labels[1:, 1:], labels[1:, :-1])  # BL, BR, TR, TL
    centre_d = 0.25 * sum(D[s] for s in ((slice(None, -1), slice(None, -1)), (slice(None, -1), slice(1, None)),
                                          (slice(1, None), slice(1, None)), (slice(1, None), slice(None, -1))))
    centre_f = 0.25 * (F[:-1, :-1] + F[:-1, 1:] + F[1:, 1:] + F[1:, :-1])
    out = {}
    for label, other in ((IN_C_STAR, IN_C), (IN_C, IN_C_STAR)):
        wins_tie = (centre_f > beta) if label == IN_C_STAR else (centre_f <= beta)
        join = np.zeros(centre_d.shape, dtype=bool)
        for p, q in ((0, 2), (1, 3)):  # the label's diagonal; (r, s) the other one
            r, t = (1, 3) if p == 0 else (0, 2)
            pair = (corners[p] == label) & (corners[q] == label) & (corners[r] != label) & (corners[t] != label)
            outside = (corners[r] == OUTSIDE) & (corners[t] == OUTSIDE)
            rival = (corners[r] == other) & (corners[t] == other)
            join |= pair & np.where(outside, centre_d > gamma, np.where(rival, wins_tie, True))
        out[label] = join
    return out


@njit_inline
def _cell_polygon(inside, ci, cj, centre_in, vx, vy, vnode, nx):
    """Vertices of one cell's inside polygon (CCW) into vx, vy (node coords), vnode (node index).

    Returns the vertex count and, for a split saddle, 6 means two triangles
    (vertices 0-2 and 3-5) rather than a hexagon: the sign is negative then.
    """
    c0 = inside[cj, ci]
    c1 = inside[cj, ci + 1]
    c2 = inside[cj + 1, ci + 1]
    c3 = inside[cj + 1, ci]
    corner_in = (c0, c1, c2, c3)
    saddle = (c0 and c2 and not c1 and not c3) or (c1 and c3 and not c0 and not c2)
    if saddle and not centre_in:
        # two corner triangles: each inside corner with the midpoints of its two edges
        k = 0
        for a in range(4):
            if corner_in[a]:
                b, z = (a + 1) % 4, (a + 3) % 4
                ai, aj = ci + _CORNERS[a, 0], cj + _CORNERS[a, 1]
                node = aj * nx + ai
                vx[k], vy[k], vnode[k] = ai, aj, node
                vx[k + 1] = 0.5 * (ai + ci + _CORNERS[b, 0])
                vy[k + 1] = 0.5 * (aj + cj + _CORNERS[b, 1])
                vx[k + 2] = 0.5 * (ai + ci + _CORNERS[z, 0])
                vy[k + 2] = 0.5 * (aj + cj + _CORNERS[z, 1])
                vnode[k + 1] = vnode[k + 2] = node
                k += 3
        return -6
    k = 0
    for a in range(4):
        b = (a + 1) % 4
        ai, aj = ci + _CORNERS[a, 0], cj + _CORNERS[a, 1]
        bi, bj = ci + _CORNERS[b, 0], cj + _CORNERS[b, 1]
        if corner_in[a]:
            vx[k], vy[k], vnode[k] = ai, aj, aj * nx + ai
            k += 1
        if corner_in[a] != corner_in[b]:
            vx[k], vy[k] = 0.5 * (ai + bi), 0.5 * (aj + bj)
            vnode[k] = aj * nx + ai if corner_in[a] else bj * nx + bi
            k += 1
    return k


@njit_inline
def _triangles_in(count):
    if count == -6:
        return 2
    return max(count - 2, 0)


@njit_parallel
def count_triangles(inside, centre_in, counts):
    """Triangles per cell row: counts (ny - 1,) int64; inside (ny, nx) bool, centre_in (ny-1, nx-1) bool."""
    ny, nx = inside.shape
    for cj in prange(ny - 1):
        vx = np.empty(6)
        vy = np.empty(6)
        vnode = np.empty(6, dtype=np.int64)
        total = 0
        for ci in range(nx - 1):
            total += _triangles_in(_cell_polygon(inside, ci, cj, centre_in[cj, ci], vx, vy, vnode, nx))
        counts[cj] = total


@njit_parallel
def fill_triangles(inside, centre_in, row_start, tri_xy, tri_node):
    """Triangles of every cell, row by row from ``row_start`` (prefix sums of :func:`count_triangles`).

    tri_xy : (T, 3, 2) float64 node coordinates (i, j), counter-clockwise;
    tri_node : (T, 3) int64, for each vertex the node whose depth and water it
    takes (itself for a corner, the inside end for an edge midpoint).
    """
    ny, nx = inside.shape
    for cj in prange(ny - 1):
        vx = np.empty(6)
        vy = np.empty(6)
        vnode = np.empty(6, dtype=np.int64)
        t = row_start[cj]
        for ci in range(nx - 1):
            k = _cell_polygon(inside, ci, cj, centre_in[cj, ci], vx, vy, vnode, nx)
            if k == -6:
                for s in range(2):
                    for v in range(3):
                        tri_xy[t, v, 0], tri_xy[t, v, 1] = vx[3 * s + v], vy[3 * s + v]
                        tri_node[t, v] = vnode[3 * s + v]
                    t += 1
                continue
            for f in range(1, k - 1):
                for v, src in enumerate((0, f, f + 1)):
                    tri_xy[t, v, 0], tri_xy[t, v, 1] = vx[src], vy[src]
                    tri_node[t, v] = vnode[src]
                t += 1


def triangulate(inside, centre_in):
    """Marching-squares triangles of the region ``inside`` (ny, nx) bool.

    centre_in : (ny - 1, nx - 1) bool, whether each cell's centre is in the
    region (decides the saddles). Returns (tri_xy (T, 3, 2) float64 in node
    coordinates, tri_node (T, 3) int64 linear node indices ``j * nx + i``).
    """
    inside = np.ascontiguousarray(inside, dtype=np.bool_)
    centre_in = np.ascontiguousarray(centre_in, dtype=np.bool_)
    ny, nx = inside.shape
    if ny < 2 or nx < 2:
        return np.zeros((0, 3, 2)), np.zeros((0, 3), dtype=np.int64)
    counts = np.empty(ny - 1, dtype=np.int64)
    count_triangles(inside, centre_in, counts)
    row_start = np.zeros(ny, dtype=np.int64)
    np.cumsum(counts, out=row_start[1:])
    total = int(row_start[-1])
    tri_xy = np.empty((total, 3, 2))
    tri_node = np.empty((total, 3), dtype=np.int64)
    fill_triangles(inside, centre_in, row_start, tri_xy, tri_node)
    return tri_xy, tri_node


def triangle_areas(tri_xy):
    """(T,) signed areas of triangles (T, 3, 2), positive counter-clockwise (node units)."""
    a, b, c = tri_xy[:, 0], tri_xy[:, 1], tri_xy[:, 2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def unproject(Q, width, height, xp, yp, zp):
    """Eqs. (7)-(8): world points (..., 3) float64 of pixels ``xp``, ``yp`` (px) at projected depth ``zp``."""
    xp, yp, zp = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (xp, yp, zp)))
    nx_ = -1.0 + 2.0 * xp / width
    ny_ = -1.0 + 2.0 * yp / height
    w = (1.0 - Q[3, 2] * zp) / (Q[3, 0] * nx_ + Q[3, 1] * ny_ + Q[3, 3])
    clip = np.stack([nx_ * w, ny_ * w, zp, w], axis=-1)
    world = clip @ Q.T
    return world[..., :3]
