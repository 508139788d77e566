"""Signed distance kernels for solids (colliders): negative inside, metres.

Shapes are evaluated in their *local* frame, where a box is centred on the
origin and axis-aligned, a capped cylinder runs along local y, and a mesh is a
sampled SDF grid. A collider set is handed to the kernels as packed arrays, one
row per collider (built by ``foamfx.world.colliders``):

- ``kinds`` (m,) int64: :data:`BOX`, :data:`SPHERE`, :data:`CYLINDER`, :data:`MESH`.
- ``params`` (m, 8) float64: box half sizes (3); sphere radius; cylinder
  radius and half height; mesh grid origin (3) and spacing (all m).
- ``meta`` (m, 5) int64: mesh grid offset into ``data``, its (nx, ny, nz), and
  the offset of its velocity grid (-1: none; a deforming mesh has one).
- ``data`` (k,) float64: all mesh SDF grids, C order, concatenated (m), and
  the velocity grids, (nx, ny, nz, 3) C order in the shape's local axes (m/s).
- ``frames`` (m, 12) float64: world-to-local rotation (row-major 3x3) then the
  local origin in world (3): ``local = Rinv @ (x - origin)``.
- ``inverts`` (m,) bool: container shapes (solid outside).
- ``motions`` (m, 9) float64: linear velocity (m/s), angular velocity (rad/s)
  and pivot (m) at the current time: ``v(x) = v + w x (x - pivot)``; a
  deforming mesh adds its velocity grid's trilinear sample.
- ``bounds`` (m, 5) float64: world bounding-sphere centre (3), radius (m; < 0
  means "no bound", e.g. inverted shapes) and the central-difference step (m).
- ``frictions`` (m,) float64: Coulomb friction coefficient (dimensionless).

The rest of the module builds mesh SDF grids: exact point-triangle distances in
a narrow band with an angle-weighted pseudonormal sign, a flood fill of the
far regions whose sign comes from the generalized winding number, and sweeps
that carry each node's closest triangle outwards beyond the band.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange

BOX = 0
SPHERE = 1
CYLINDER = 2
MESH = 3

N_PARAMS = 8


# --------------------------------------------------------------------------- shapes


@njit_inline
def box_sdf(px, py, pz, hx, hy, hz):
    """Box centred at the origin with half sizes (hx, hy, hz); scalars in m."""
    qx = abs(px) - hx
    qy = abs(py) - hy
    qz = abs(pz) - hz
    ox = max(qx, 0.0)
    oy = max(qy, 0.0)
    oz = max(qz, 0.0)
    return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)


@njit_inline
def capped_cylinder_sdf(px, py, pz, radius, half_height):
    """Capped cylinder along local y, centred at the origin; scalars in m."""
    dr = math.sqrt(px * px + pz * pz) - radius
    dy = abs(py) - half_height
    a = max(dr, 0.0)
    b = max(dy, 0.0)
    return math.sqrt(a * a + b * b) + min(max(dr, dy), 0.0)


@njit_inline
def grid_sdf(px, py, pz, c, params, meta, data):
    """Trilinear sample of mesh SDF grid ``c``; outside its box, box distance + border value.

    params[c, 0:3] grid origin (m), params[c, 3] spacing (m); meta[c] =
    (offset, nx, ny, nz). Rows are indexed, never sliced: slicing in a
    parallel loop costs an atomic reference count per call.
    """
    h = params[c, 3]
    off = meta[c, 0]
    nx = meta[c, 1]
    ny = meta[c, 2]
    nz = meta[c, 3]
    gx = (px - params[c, 0]) / h
    gy = (py - params[c, 1]) / h
    gz = (pz - params[c, 2]) / h
    cx = min(max(gx, 0.0), nx - 1.0)
    cy = min(max(gy, 0.0), ny - 1.0)
    cz = min(max(gz, 0.0), nz - 1.0)
    outside = h * math.sqrt((gx - cx) ** 2 + (gy - cy) ** 2 + (gz - cz) ** 2)
    i = min(int(cx), nx - 2)
    j = min(int(cy), ny - 2)
    k = min(int(cz), nz - 2)
    fx = cx - i
    fy = cy - j
    fz = cz - k
    value = 0.0
    for di in range(2):
        wx = fx if di else 1.0 - fx
        for dj in range(2):
            wy = fy if dj else 1.0 - fy
            base = off + ((i + di) * ny + (j + dj)) * nz + k
            value += wx * wy * ((1.0 - fz) * data[base] + fz * data[base + 1])
    return value + outside


@njit_inline
def shape_sdf(c, kinds, params, meta, data, px, py, pz):
    """SDF of shape row ``c`` at a local point (m)."""
    kind = kinds[c]
    if kind == BOX:
        return box_sdf(px, py, pz, params[c, 0], params[c, 1], params[c, 2])
    if kind == SPHERE:
        return math.sqrt(px * px + py * py + pz * pz) - params[c, 0]
    if kind == CYLINDER:
        return capped_cylinder_sdf(px, py, pz, params[c, 0], params[c, 1])
    return grid_sdf(px, py, pz, c, params, meta, data)


@njit_inline
def collider_phi(c, x, y, z, kinds, params, meta, data, frames, inverts):
    """World SDF of collider ``c`` at world point (x, y, z), m."""
    dx = x - frames[c, 9]
    dy = y - frames[c, 10]
    dz = z - frames[c, 11]
    lx = frames[c, 0] * dx + frames[c, 1] * dy + frames[c, 2] * dz
    ly = frames[c, 3] * dx + frames[c, 4] * dy + frames[c, 5] * dz
    lz = frames[c, 6] * dx + frames[c, 7] * dy + frames[c, 8] * dz
    d = shape_sdf(c, kinds, params, meta, data, lx, ly, lz)
    return -d if inverts[c] else d


@njit_inline
def rigid_velocity(c, x, y, z, motions):
    """Velocity (m/s) of the body point of collider ``c`` at world (x, y, z)."""
    rx = x - motions[c, 6]
    ry = y - motions[c, 7]
    rz = z - motions[c, 8]
    return (motions[c, 0] + motions[c, 4] * rz - motions[c, 5] * ry,
            motions[c, 1] + motions[c, 5] * rx - motions[c, 3] * rz,
            motions[c, 2] + motions[c, 3] * ry - motions[c, 4] * rx)


@njit_inline
def grid_velocity(px, py, pz, c, params, meta, data):
    """Trilinear sample (clamped to the grid) of collider ``c``'s velocity grid at a local point (m).

    Returns (vx, vy, vz) m/s in the local axes; the grid shares the SDF grid's
    nodes (params[c, 0:4], meta[c, 1:4]) and starts at data[meta[c, 4]].
    """
    h = params[c, 3]
    off = meta[c, 4]
    nx = meta[c, 1]
    ny = meta[c, 2]
    nz = meta[c, 3]
    cx = min(max((px - params[c, 0]) / h, 0.0), nx - 1.0)
    cy = min(max((py - params[c, 1]) / h, 0.0), ny - 1.0)
    cz = min(max((pz - params[c, 2]) / h, 0.0), nz - 1.0)
    i = min(int(cx), nx - 2)
    j = min(int(cy), ny - 2)
    k = min(int(cz), nz - 2)
    fx = cx - i
    fy = cy - j
    fz = cz - k
    vx = 0.0
    vy = 0.0
    vz = 0.0
    for di in range(2):
        wx = fx if di else 1.0 - fx
        for dj in range(2):
            wy = fy if dj else 1.0 - fy
            for dk in range(2):
                w = wx * wy * (fz if dk else 1.0 - fz)
                base = off + (((i + di) * ny + (j + dj)) * nz + k + dk) * 3
                vx += w * data[base]
                vy += w * data[base + 1]
                vz += w * data[base + 2]
    return vx, vy, vz


@njit_inline
def solid_velocity(c, x, y, z, params, meta, data, frames, motions):
    """Velocity (m/s) of collider ``c``'s solid at world (x, y, z): rigid part plus its velocity grid."""
    vx, vy, vz = rigid_velocity(c, x, y, z, motions)
    if meta[c, 4] < 0:
        return vx, vy, vz
    dx = x - frames[c, 9]
    dy = y - frames[c, 10]
    dz = z - frames[c, 11]
    lx = frames[c, 0] * dx + frames[c, 1] * dy + frames[c, 2] * dz
    ly = frames[c, 3] * dx + frames[c, 4] * dy + frames[c, 5] * dz
    lz = frames[c, 6] * dx + frames[c, 7] * dy + frames[c, 8] * dz
    gx, gy, gz = grid_velocity(lx, ly, lz, c, params, meta, data)
    # local -> world: the transpose of the world-to-local rotation
    return (vx + frames[c, 0] * gx + frames[c, 3] * gy + frames[c, 6] * gz,
            vy + frames[c, 1] * gx + frames[c, 4] * gy + frames[c, 7] * gz,
            vz + frames[c, 2] * gx + frames[c, 5] * gy + frames[c, 8] * gz)


# --------------------------------------------------------------------------- collider sets


@njit_parallel
def colliders_phi_points(points, kinds, params, meta, data, frames, inverts, phi, index):
    """Min over colliders of the world SDF at points.

    points (n, 3) float64 m -> phi (n,) float64 m (+inf when m == 0) and
    index (n,) int64, the collider giving the minimum (-1 when none).
    """
    for p in prange(points.shape[0]):
        best = np.inf
        which = -1
        for c in range(kinds.shape[0]):
            d = collider_phi(c, points[p, 0], points[p, 1], points[p, 2],
                             kinds, params, meta, data, frames, inverts)
            if d < best:
                best = d
                which = c
        phi[p] = best
        index[p] = which


@njit_parallel
def colliders_phi_cells(origin, dx, kinds, params, meta, data, frames, inverts, phi):
    """phi[i, j, k] = min(phi[i, j, k], collider SDFs at the cell centre).

    origin (3,) m, dx m; phi (nx, ny, nz) float64 m, updated in place.
    """
    nx, ny, nz = phi.shape
    for i in prange(nx):
        x = origin[0] + (i + 0.5) * dx
        for j in range(ny):
            y = origin[1] + (j + 0.5) * dx
            for k in range(nz):
                z = origin[2] + (k + 0.5) * dx
                best = phi[i, j, k]
                for c in range(kinds.shape[0]):
                    d = collider_phi(c, x, y, z, kinds, params, meta, data, frames, inverts)
                    best = min(best, d)
                phi[i, j, k] = best


@njit_parallel
def solid_face_velocity(axis, cell_phi, origin, dx, kinds, params, meta, data, frames,
                        inverts, motions, face):
    """Solid normal velocity on the faces normal to ``axis`` next to a solid cell.

    cell_phi (nx, ny, nz) float64 m (solid where < 0); face: u (nx+1, ny, nz),
    v (nx, ny+1, nz) or w (nx, ny, nz+1) float64 m/s, written only where a
    neighbouring cell is solid, with the velocity component ``axis`` of the
    collider whose SDF is smallest at the face centre.
    """
    fx, fy, fz = face.shape
    nx, ny, nz = cell_phi.shape
    ox = 0.0 if axis == 0 else 0.5
    oy = 0.0 if axis == 1 else 0.5
    oz = 0.0 if axis == 2 else 0.5
    for pi in prange(fx):
        i = np.int64(pi)
        for j in range(fy):
            for k in range(fz):
                lo_i = i - 1 if axis == 0 else i
                lo_j = j - 1 if axis == 1 else j
                lo_k = k - 1 if axis == 2 else k
                solid = False
                if lo_i >= 0 and lo_j >= 0 and lo_k >= 0 and cell_phi[lo_i, lo_j, lo_k] < 0.0:
                    solid = True
                if i < nx and j < ny and k < nz and cell_phi[i, j, k] < 0.0:
                    solid = True
                if not solid:
                    continue
                x = origin[0] + (i + ox) * dx
                y = origin[1] + (j + oy) * dx
                z = origin[2] + (k + oz) * dx
                best = np.inf
                which = 0
                for c in range(kinds.shape[0]):
                    d = collider_phi(c, x, y, z, kinds, params, meta, data, frames, inverts)
                    if d < best:
                        best = d
                        which = c
                vel = solid_velocity(which, x, y, z, params, meta, data, frames, motions)
                face[i, j, k] = vel[axis]


@njit_parallel
def collider_velocity_points(c, points, params, meta, data, frames, motions, out):
    """Solid velocity of collider row ``c`` at world points (n, 3) m -> out (n, 3) float64 m/s."""
    for p in prange(points.shape[0]):
        v = solid_velocity(c, points[p, 0], points[p, 1], points[p, 2], params, meta, data, frames, motions)
        out[p, 0] = v[0]
        out[p, 1] = v[1]
        out[p, 2] = v[2]


@njit_inline
def _nearest_collider(x, y, z, limit, kinds, params, meta, data, frames, inverts, bounds):
    """(collider index or -1, its SDF) of the collider with the smallest SDF below ``limit``."""
    best = limit
    which = -1
    for c in range(kinds.shape[0]):
        r = bounds[c, 3]
        if r >= 0.0:
            ddx = x - bounds[c, 0]
            ddy = y - bounds[c, 1]
            ddz = z - bounds[c, 2]
            if ddx * ddx + ddy * ddy + ddz * ddz > (r + limit) ** 2:
                continue
        d = collider_phi(c, x, y, z, kinds, params, meta, data, frames, inverts)
        if d < best:
            best = d
            which = c
    return which, best


@njit_parallel
def push_out_particles(x, v, radius, dim, friction, kinds, params, meta, data, frames,
                       inverts, motions, bounds, frictions):
    """Project particles closer than ``radius`` to a solid back to SDF = radius.

    x (n, 3) float64 m, v (n, 3) float64 m/s, updated in place; radius m;
    dim 2 leaves the z components alone; friction < 0 uses each collider's
    own coefficient. The position moves along the SDF gradient (central
    differences); then the inward normal part of v - v_solid is removed and the
    tangential part is reduced by friction * |removed normal speed| (Coulomb,
    clamped at sticking). Up to two more passes (for particles still below
    0.99 * radius) settle particles in corners between colliders.
    """
    for p in prange(x.shape[0]):
        for it in range(3):
            limit = radius if it == 0 else 0.99 * radius  # later passes: corners only
            c, phi = _nearest_collider(x[p, 0], x[p, 1], x[p, 2], limit,
                                       kinds, params, meta, data, frames, inverts, bounds)
            if c < 0:
                break
            h = bounds[c, 4]
            gx = 0.0
            gy = 0.0
            gz = 0.0
            for e in range(2 * dim):  # central differences, one inlined SDF call
                s = 1.0 - 2.0 * (e & 1)
                a = e >> 1
                d = collider_phi(c, x[p, 0] + (a == 0) * s * h, x[p, 1] + (a == 1) * s * h,
                                 x[p, 2] + (a == 2) * s * h, kinds, params, meta, data, frames, inverts)
                if a == 0:
                    gx += s * d
                elif a == 1:
                    gy += s * d
                else:
                    gz += s * d
            g = math.sqrt(gx * gx + gy * gy + gz * gz)
            if g < 1e-12:
                break
            nx = gx / g
            ny = gy / g
            nz = gz / g
            step = radius - phi
            x[p, 0] += step * nx
            x[p, 1] += step * ny
            if dim == 3:
                x[p, 2] += step * nz
            vs = solid_velocity(c, x[p, 0], x[p, 1], x[p, 2], params, meta, data, frames, motions)
            rx = v[p, 0] - vs[0]
            ry = v[p, 1] - vs[1]
            rz = v[p, 2] - vs[2] if dim == 3 else 0.0
            vn = rx * nx + ry * ny + rz * nz
            if vn >= 0.0:
                continue
            tx = rx - vn * nx
            ty = ry - vn * ny
            tz = rz - vn * nz
            mu = friction if friction >= 0.0 else frictions[c]
            keep = 1.0
            if mu > 0.0:
                t = math.sqrt(tx * tx + ty * ty + tz * tz)
                keep = max(0.0, 1.0 + mu * vn / t) if t > 0.0 else 0.0
            v[p, 0] = vs[0] + keep * tx
            v[p, 1] = vs[1] + keep * ty
            if dim == 3:
                v[p, 2] = vs[2] + keep * tz


# --------------------------------------------------------------------------- mesh SDF grids


@njit_inline
def closest_point_on_triangle(px, py, pz, tri):
    """Closest point of triangle tri (3, 3) m to p and its feature.

    Feature: 0 face, 1/2/3 vertex a/b/c, 4/5/6 edge ab/bc/ca (Ericson's regions).
    """
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    abx, aby, abz = tri[1, 0] - ax, tri[1, 1] - ay, tri[1, 2] - az
    acx, acy, acz = tri[2, 0] - ax, tri[2, 1] - ay, tri[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1
    bpx, bpy, bpz = px - tri[1, 0], py - tri[1, 1], pz - tri[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return tri[1, 0], tri[1, 1], tri[1, 2], 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        s = d1 / (d1 - d3)
        return ax + s * abx, ay + s * aby, az + s * abz, 4
    cpx, cpy, cpz = px - tri[2, 0], py - tri[2, 1], pz - tri[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return tri[2, 0], tri[2, 1], tri[2, 2], 3
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        s = d2 / (d2 - d6)
        return ax + s * acx, ay + s * acy, az + s * acz, 6
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        s = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return (tri[1, 0] + s * (tri[2, 0] - tri[1, 0]), tri[1, 1] + s * (tri[2, 1] - tri[1, 1]),
                tri[1, 2] + s * (tri[2, 2] - tri[1, 2]), 5)
    denom = 1.0 / (va + vb + vc)
    s = vb * denom
    w = vc * denom
    return ax + s * abx + w * acx, ay + s * aby + w * acy, az + s * abz + w * acz, 0


@njit
def mesh_band_distance(triangles, pseudonormals, origin, h, band, dist2, closest, sign):
    """Exact squared distance and pseudonormal sign at grid nodes within ``band``.

    triangles (t, 3, 3) float64 m; pseudonormals (t, 7, 3) float64 (face,
    vertices a b c, edges ab bc ca: angle-weighted, not normalised); node
    (i, j, k) at origin + (i, j, k) * h. dist2 (nx, ny, nz) float64 m^2, start
    at +inf; closest (nx, ny, nz) int64 nearest triangle, start at -1; sign
    (nx, ny, nz) int8 (+1 outside, -1 inside); all three updated.
    Serial: triangles scatter into overlapping node boxes.
    """
    nx, ny, nz = dist2.shape
    for t in range(triangles.shape[0]):
        tri = triangles[t]
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        dims = (nx, ny, nz)
        for a in range(3):
            vmin = min(tri[0, a], min(tri[1, a], tri[2, a])) - band
            vmax = max(tri[0, a], max(tri[1, a], tri[2, a])) + band
            lo[a] = max(0, int(math.ceil((vmin - origin[a]) / h)))
            hi[a] = min(dims[a] - 1, int(math.floor((vmax - origin[a]) / h)))
        for i in range(lo[0], hi[0] + 1):
            px = origin[0] + i * h
            for j in range(lo[1], hi[1] + 1):
                py = origin[1] + j * h
                for k in range(lo[2], hi[2] + 1):
                    pz = origin[2] + k * h
                    qx, qy, qz, feature = closest_point_on_triangle(px, py, pz, tri)
                    d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
                    if d2 < dist2[i, j, k]:
                        dist2[i, j, k] = d2
                        closest[i, j, k] = t
                        n = pseudonormals[t, feature]
                        s = (px - qx) * n[0] + (py - qy) * n[1] + (pz - qz) * n[2]
                        sign[i, j, k] = 1 if s >= 0.0 else -1


@njit_parallel
def closest_point_velocity(triangles, corner_velocities, origin, h, closest, out):
    """Velocity of each node's closest surface point: its triangle's corner velocities, barycentric.

    triangles (t, 3, 3) float64 m; corner_velocities (t, 3, 3) float64 m/s
    (per triangle, per corner); nodes at origin + (i, j, k) * h (m); closest
    (nx, ny, nz) int64 from the SDF build (-1: none, velocity 0) -> out
    (nx, ny, nz, 3) float64 m/s.
    """
    nx, ny, nz = closest.shape
    for i in prange(nx):
        px = origin[0] + i * h
        for j in range(ny):
            py = origin[1] + j * h
            for k in range(nz):
                pz = origin[2] + k * h
                t = closest[i, j, k]
                if t < 0:
                    out[i, j, k, 0] = 0.0
                    out[i, j, k, 1] = 0.0
                    out[i, j, k, 2] = 0.0
                    continue
                tri = triangles[t]
                qx, qy, qz, _ = closest_point_on_triangle(px, py, pz, tri)
                # barycentric coordinates of q (Ericson, Real-Time Collision Detection 3.4)
                v0x, v0y, v0z = tri[1, 0] - tri[0, 0], tri[1, 1] - tri[0, 1], tri[1, 2] - tri[0, 2]
                v1x, v1y, v1z = tri[2, 0] - tri[0, 0], tri[2, 1] - tri[0, 1], tri[2, 2] - tri[0, 2]
                v2x, v2y, v2z = qx - tri[0, 0], qy - tri[0, 1], qz - tri[0, 2]
                d00 = v0x * v0x + v0y * v0y + v0z * v0z
                d01 = v0x * v1x + v0y * v1y + v0z * v1z
                d11 = v1x * v1x + v1y * v1y + v1z * v1z
                d20 = v2x * v0x + v2y * v0y + v2z * v0z
                d21 = v2x * v1x + v2y * v1y + v2z * v1z
                denom = d00 * d11 - d01 * d01
                b = (d11 * d20 - d01 * d21) / denom if denom > 0.0 else 0.0
                g = (d00 * d21 - d01 * d20) / denom if denom > 0.0 else 0.0
                a = 1.0 - b - g
                for e in range(3):
                    out[i, j, k, e] = (a * corner_velocities[t, 0, e] + b * corner_velocities[t, 1, e]
                                       + g * corner_velocities[t, 2, e])


@njit
def label_regions(blocked, labels):
    """Label the 6-connected regions of nodes where ``blocked`` is False.

    blocked (nx, ny, nz) bool; labels (nx, ny, nz) int32, set to the region
    number (0, 1, ...) or -1 on blocked nodes. Returns (k,) int64 flat index of
    one node per region.
    """
    nx, ny, nz = blocked.shape
    labels[:] = -1
    stack = np.empty(nx * ny * nz, np.int64)
    seeds = np.empty(nx * ny * nz, np.int64)
    count = 0
    for start in range(nx * ny * nz):
        si, rest = divmod(start, ny * nz)
        sj, sk = divmod(rest, nz)
        if blocked[si, sj, sk] or labels[si, sj, sk] >= 0:
            continue
        seeds[count] = start
        labels[si, sj, sk] = count
        top = 1
        stack[0] = start
        while top > 0:
            top -= 1
            i, rest = divmod(stack[top], ny * nz)
            j, k = divmod(rest, nz)
            for d in range(6):
                a = i + (d == 0) - (d == 1)
                b = j + (d == 2) - (d == 3)
                e = k + (d == 4) - (d == 5)
                if a < 0 or b < 0 or e < 0 or a >= nx or b >= ny or e >= nz:
                    continue
                if blocked[a, b, e] or labels[a, b, e] >= 0:
                    continue
                labels[a, b, e] = count
                stack[top] = (a * ny + b) * nz + e
                top += 1
        count += 1
    return seeds[:count].copy()


@njit
def winding_numbers(points, triangles, out):
    """Generalized winding number of a triangle soup at points.

    points (n, 3) float64 m, triangles (t, 3, 3) float64 m -> out (n,)
    float64: ~1 inside a closed outward-oriented surface, ~0 outside, and
    graceful in between for surfaces with holes (sum of signed solid angles
    over 4 pi, van Oosterom-Strackee formula).
    """
    for p in range(points.shape[0]):
        total = 0.0
        for t in range(triangles.shape[0]):
            a = triangles[t, 0] - points[p]
            b = triangles[t, 1] - points[p]
            c = triangles[t, 2] - points[p]
            la = math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
            lb = math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)
            lc = math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
            det = (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                   + a[2] * (b[0] * c[1] - b[1] * c[0]))
            ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
            bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2]
            ca = c[0] * a[0] + c[1] * a[1] + c[2] * a[2]
            total += 2.0 * math.atan2(det, la * lb * lc + ab * lc + bc * la + ca * lb)
        out[p] = total / (4.0 * math.pi)


@njit
def sweep_distance(triangles, origin, h, dist2, closest, frozen):
    """Fill distances away from the band by sweeping closest triangles outwards.

    triangles (t, 3, 3) float64 m; nodes at origin + (i, j, k) * h (m);
    dist2 (nx, ny, nz) float64 m^2 (+inf where unknown) and closest
    (nx, ny, nz) int64 triangle index (-1 where unknown), updated in place;
    frozen (nx, ny, nz) bool marks exact band nodes. Each node tries its
    upwind neighbours' closest triangles and keeps the nearest, in eight sweep
    directions, so distances are exact to some triangle (nearly always the
    nearest one).
    """
    nx, ny, nz = dist2.shape
    for sweep in range(8):
        di = 1 if sweep & 1 == 0 else -1
        dj = 1 if sweep & 2 == 0 else -1
        dk = 1 if sweep & 4 == 0 else -1
        for ii in range(nx):
            i = ii if di > 0 else nx - 1 - ii
            for jj in range(ny):
                j = jj if dj > 0 else ny - 1 - jj
                for kk in range(nz):
                    k = kk if dk > 0 else nz - 1 - kk
                    if frozen[i, j, k]:
                        continue
                    for n in range(3):
                        a = i - di if n == 0 else i
                        b = j - dj if n == 1 else j
                        e = k - dk if n == 2 else k
                        if a < 0 or b < 0 or e < 0 or a >= nx or b >= ny or e >= nz:
                            continue
                        t = closest[a, b, e]
                        if t < 0 or t == closest[i, j, k]:
                            continue
                        px = origin[0] + i * h
                        py = origin[1] + j * h
                        pz = origin[2] + k * h
                        qx, qy, qz, _ = closest_point_on_triangle(px, py, pz, triangles[t])
                        d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
                        if d2 < dist2[i, j, k]:
                            dist2[i, j, k] = d2
                            closest[i, j, k] = t
