"""Triangle meshes for colliders: reading (meshio) and conversion to an SDF grid.

:func:`read_triangles` loads OBJ / STL / PLY (anything meshio reads), fan
triangulates quads and polygons, welds duplicate vertices (STL stores every
triangle separately) and drops degenerate triangles. :func:`build_sdf_grid`
samples the signed distance on a regular node grid around the mesh:

1. exact point-triangle distance on every node within ``band_cells`` nodes of
   the surface, signed with angle-weighted pseudonormals (Baerentzen and
   Aanaes 2005) of the closest face, edge or vertex;
2. the nodes beyond the band form connected regions; each region takes the
   sign of the generalized winding number (Jacobson et al. 2013) at one of its
   nodes, so small holes in the mesh do not flip the inside;
3. beyond the band, sweeps pass each node's closest triangle on to its
   neighbours, so distances there are exact to a nearby triangle too.
"""

from pathlib import Path

import numpy as np

from foamfx.core.errors import SceneError
from foamfx.kernels import sdf as sdf_kernels

#: Largest SDF grid a mesh may ask for (nodes); a finer one is a scene error.
MAX_GRID_NODES = 32_000_000


def read_triangles(path):
    """Read a mesh file; returns vertices (v, 3) float64 and triangles (t, 3) int64.

    Raises SceneError (one line, naming the file) when the file is missing,
    unreadable, or holds no triangles with area.
    """
    import meshio

    from foamfx.core.models import MAX_COORD
    from foamfx.core.paths import check_readable

    path = Path(path)
    check_readable(path, error=SceneError, missing="mesh file not found")
    try:
        mesh = meshio.read(str(path))
    except Exception as exc:  # meshio raises many types for corrupt files
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise SceneError(f"{path}: cannot read mesh: {reason}") from None
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] == 0:
        raise SceneError(f"{path}: mesh has no vertices")
    if points.shape[1] < 3:
        points = np.hstack([points, np.zeros((points.shape[0], 3 - points.shape[1]))])
    points = points[:, :3]
    faces = []
    for block in mesh.cells:
        data = np.asarray(block.data)
        if block.type in ("triangle", "quad") or block.type.startswith("polygon"):
            if data.ndim == 2 and data.shape[1] >= 3:
                for corner in range(1, data.shape[1] - 1):  # fan triangulation
                    faces.append(data[:, [0, corner, corner + 1]])
    if not faces:
        raise SceneError(f"{path}: mesh has no triangles (found: "
                         f"{', '.join(b.type for b in mesh.cells) or 'no cells'})")
    tris = np.concatenate(faces).astype(np.int64)
    if tris.min() < 0 or tris.max() >= points.shape[0] or not np.isfinite(points).all():
        raise SceneError(f"{path}: mesh has invalid vertex indices or coordinates")
    return clean_triangles(points, tris, path)


def clean_triangles(points, tris, name):
    """Weld duplicate vertices and drop zero-area triangles: (points (v, 3), tris (t, 3) int64).

    SceneError naming ``name`` when no triangle with area is left, or when a vertex lies
    beyond the scene's coordinate bound (+-MAX_COORD m: the SDF grid could not hold it).
    """
    from foamfx.core.models import MAX_COORD

    reach = float(np.abs(points).max(initial=0.0))
    if not reach <= MAX_COORD:
        raise SceneError(f"{name}: vertices: coordinates reach {reach:.3g} (limit +-{MAX_COORD:g} m)")
    points, tris = weld_vertices(points, tris)
    tris = tris[nonzero_area(points, tris)]
    if tris.shape[0] == 0:
        raise SceneError(f"{name}: mesh has no triangles with non-zero area")
    return points, tris


def nonzero_area(points, tris):
    """(t,) bool: triangles whose area is above round-off of the mesh's extent."""
    a, b, c = (points[tris[:, i]] for i in range(3))
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    extent = np.ptp(points, axis=0).max()
    return area2 > 1e-12 * max(extent, 1e-300) ** 2


def weld_vertices(points, tris, rel_tol=1e-7):
    """Merge vertices closer than rel_tol * bounding-box diagonal; returns (points, tris)."""
    first, inverse = weld_map(points, rel_tol)
    return points[first], inverse[tris]


def weld_map(points, rel_tol=1e-7):
    """(first (w,), inverse (v,)) int64: kept vertex of each weld group, and each vertex's group."""
    diag = np.linalg.norm(np.ptp(points, axis=0))
    tol = rel_tol * diag if diag > 0 else 1.0
    keys = np.round((points - points.min(axis=0)) / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def orient_outward(points, tris):
    """Flip all triangles when the enclosed signed volume is negative (inward normals)."""
    a, b, c = (points[tris[:, i]] for i in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    return tris[:, [0, 2, 1]] if volume < 0.0 else tris


def pseudonormals(points, tris):
    """Angle-weighted pseudonormals per triangle: (t, 7, 3) float64.

    Rows: face normal, vertex a, b, c, edge ab, bc, ca (the feature codes of
    :func:`foamfx.kernels.sdf.closest_point_on_triangle`).
    """
    corners = [points[tris[:, i]] for i in range(3)]
    face = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    face /= np.linalg.norm(face, axis=1)[:, None]
    vertex = np.zeros_like(points)
    for i in range(3):
        e1 = corners[(i + 1) % 3] - corners[i]
        e2 = corners[(i + 2) % 3] - corners[i]
        angle = np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=1), np.einsum("ij,ij->i", e1, e2))
        np.add.at(vertex, tris[:, i], angle[:, None] * face)
    edges = np.sort(np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1), axis=2)
    _, edge_id = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
    edge_id = edge_id.reshape(-1, 3)
    edge = np.zeros((edge_id.max() + 1, 3))
    for i in range(3):
        np.add.at(edge, edge_id[:, i], face)
    out = np.empty((tris.shape[0], 7, 3))
    out[:, 0] = face
    for i in range(3):
        out[:, 1 + i] = vertex[tris[:, i]]
        out[:, 4 + i] = edge[edge_id[:, i]]
    return out


def build_sdf_grid(points, tris, resolution, band_cells=4, name="mesh", with_closest=False):
    """Signed distance grid of a closed (or nearly closed) triangle mesh.

    points (v, 3) float64 m, tris (t, 3) int64, resolution node spacing m.
    The grid covers the mesh bounding box padded by band_cells + 2 nodes.
    Returns (phi (nx, ny, nz) float64 m, negative inside; origin (3,) m of
    node (0, 0, 0)), and with ``with_closest`` also each node's closest
    triangle (nx, ny, nz) int64 (row of ``tris``, -1 where none) and the
    triangles as oriented (t, 3) int64. ``name`` only labels errors.
    """
    h = float(resolution)
    tris = orient_outward(points, tris)
    lo = points.min(axis=0)
    hi = points.max(axis=0)
    pad = (band_cells + 2) * h
    origin = lo - pad
    dims = np.ceil((hi - lo + 2.0 * pad) / h).astype(np.int64) + 1
    if int(np.prod(dims)) > MAX_GRID_NODES:
        raise SceneError(f"{name}: resolution: {h:g} m gives a {dims[0]}x{dims[1]}x{dims[2]} "
                         f"SDF grid (limit {MAX_GRID_NODES} nodes); use a coarser resolution")
    triangles = np.ascontiguousarray(points[tris])
    dist2 = np.full(tuple(dims), np.inf)
    closest = np.full(tuple(dims), -1, dtype=np.int64)
    sign = np.ones(tuple(dims), dtype=np.int8)
    band = band_cells * h
    sdf_kernels.mesh_band_distance(triangles, pseudonormals(points, tris), origin, h, band, dist2,
                                   closest, sign)
    in_band = dist2 <= band * band
    labels = np.empty(tuple(dims), dtype=np.int32)
    seeds = sdf_kernels.label_regions(in_band, labels)
    if seeds.size:
        seed_points = origin + np.stack(np.unravel_index(seeds, tuple(dims)), axis=1) * h
        winding = np.empty(seeds.size)
        sdf_kernels.winding_numbers(seed_points, triangles, winding)
        region_sign = np.where(winding > 0.5, -1, 1).astype(np.int8)
        far = labels >= 0
        sign[far] = region_sign[labels[far]]
    dist2[~in_band] = np.inf
    closest[~in_band] = -1
    sdf_kernels.sweep_distance(triangles, origin, h, dist2, closest, in_band)
    if with_closest:
        return sign * np.sqrt(dist2), origin, closest, tris
    return sign * np.sqrt(dist2), origin
