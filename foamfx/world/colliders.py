"""Solids for the FLIP solver: shapes, rigid motion, colliders and collider sets.

Everything is in world metres and seconds. A shape is defined in its local
frame (centred, axis-aligned) and placed by a rest transform; a :class:`Motion`
then moves the whole body rigidly. Signed distances are negative inside the
solid. Rotations given as Euler angles are XYZ degrees: first about the world
X axis, then world Y, then world Z (``R = Rz @ Ry @ Rx``).

The numeric work happens in :mod:`foamfx.kernels.sdf`; this module only packs
parameters into arrays for it.
"""

import math

import numpy as np

from foamfx.core.errors import SceneError
from foamfx.kernels import sdf as sdf_kernels
from foamfx.world import meshes


def _vec3(value, field):
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise SceneError(f"{field}: expected three finite numbers, got {value!r}")
    return a


def _positive(value, field):
    v = float(value)
    if not (v > 0.0 and math.isfinite(v)):
        raise SceneError(f"{field}: must be a positive number, got {value!r}")
    return v


def euler_xyz_matrix(rotation_deg):
    """Rotation matrix (3, 3) for Euler XYZ degrees: X first, then Y, then Z."""
    ax, ay, az = np.radians(_vec3(rotation_deg, "rotation_deg"))
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def axis_angle_matrix(axis, angle):
    """Rodrigues rotation (3, 3) by ``angle`` radians about unit ``axis``."""
    kx, ky, kz = axis
    k = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


class Shape:
    """Base: local SDF plus the rest transform ``world = rotation @ local + translation``."""

    kind = -1
    rotation = np.eye(3)
    translation = np.zeros(3)
    grad_step = 1e-5  # m, central-difference step for push-out normals
    #: True for shapes whose geometry changes with time (a deforming mesh): they have ``at(t)``.
    time_varying = False
    #: Bumped by ``at`` each time the geometry changes (who packed the shape knows when to repack).
    version = 0

    def params(self):
        return np.zeros(sdf_kernels.N_PARAMS)

    def grid_data(self):
        """Flattened SDF grid (mesh shapes) and its (nx, ny, nz), else None."""
        return None

    def velocity_data(self):
        """Flattened (nx, ny, nz, 3) solid velocity grid on the SDF grid's nodes (m/s), else None."""
        return None

    def at(self, t):
        """Bring a time-varying shape to time t s; True if its geometry changed (others: False)."""
        return False

    def local_bound(self):
        """Bounding sphere in the local frame: centre (3,) m, radius m."""
        raise NotImplementedError

    @property
    def center(self):
        """World centre at rest (default pivot of a Motion), (3,) m."""
        c, _ = self.local_bound()
        return self.rotation @ c + self.translation

    def sdf_local(self, points_local):
        """SDF at points in the shape's local frame: (n, 3) m -> (n,) float64 m."""
        pts = np.ascontiguousarray(points_local, dtype=np.float64).reshape(-1, 3)
        phi, _ = self.solo_pack(False).phi_points(pts, _identity_frames(1))
        return phi

    def solo_pack(self, invert):
        """Kernel arrays for this shape alone (built once per invert flag)."""
        cache = self.__dict__.setdefault("_packs", {})
        if invert not in cache:
            cache[invert] = _Pack([self], [invert])
        return cache[invert]


class Box(Shape):
    """Box of full ``size`` (3,) m centred at ``center``, rotated by Euler XYZ degrees.

    ``key`` names the shape in error messages (the scene's dotted key, e.g.
    ``fluids.0.volume``), as in every shape and motion below.
    """

    kind = sdf_kernels.BOX

    def __init__(self, center, size, rotation_deg=(0.0, 0.0, 0.0), key="box"):
        self.translation = _vec3(center, f"{key}.center")
        self.size = _vec3(size, f"{key}.size")
        if (self.size <= 0).any():
            raise SceneError(f"{key}.size: must be positive, got {tuple(self.size)}")
        self.rotation_deg = _vec3(rotation_deg, f"{key}.rotation")
        self.rotation = euler_xyz_matrix(self.rotation_deg)
        self.grad_step = 1e-6 * max(1.0, self.size.max())

    def params(self):
        p = super().params()
        p[:3] = 0.5 * self.size
        return p

    def local_bound(self):
        return np.zeros(3), float(np.linalg.norm(0.5 * self.size))


class Sphere(Shape):
    """Sphere of ``radius`` m at ``center``."""

    kind = sdf_kernels.SPHERE

    def __init__(self, center, radius, key="sphere"):
        self.translation = _vec3(center, f"{key}.center")
        self.radius = _positive(radius, f"{key}.radius")
        self.grad_step = 1e-6 * max(1.0, self.radius)

    def params(self):
        p = super().params()
        p[0] = self.radius
        return p

    def local_bound(self):
        return np.zeros(3), self.radius


class Cylinder(Shape):
    """Capped cylinder: ``radius`` and full ``height`` m along ``axis`` through ``center``."""

    kind = sdf_kernels.CYLINDER

    def __init__(self, center, radius, height, axis=(0.0, 1.0, 0.0), key="cylinder"):
        self.translation = _vec3(center, f"{key}.center")
        self.radius = _positive(radius, f"{key}.radius")
        self.height = _positive(height, f"{key}.height")
        a = _vec3(axis, f"{key}.axis")
        norm = np.linalg.norm(a)
        if norm == 0.0:
            raise SceneError(f"{key}.axis: must not be zero")
        self.axis = a / norm
        y = np.array([0.0, 1.0, 0.0])  # local axis; rotate it onto self.axis
        cross = np.cross(y, self.axis)
        s = np.linalg.norm(cross)
        if s < 1e-12:
            self.rotation = np.eye(3) if self.axis[1] > 0 else np.diag([1.0, -1.0, -1.0])
        else:
            self.rotation = axis_angle_matrix(cross / s, math.atan2(s, self.axis[1]))
        self.grad_step = 1e-6 * max(1.0, self.radius, self.height)

    def params(self):
        p = super().params()
        p[0] = self.radius
        p[1] = 0.5 * self.height
        return p

    def local_bound(self):
        return np.zeros(3), math.hypot(self.radius, 0.5 * self.height)


class TriangleMesh(Shape):
    """Triangles in the shape's local frame, converted once to an SDF grid.

    vertices (v, 3) float64 m, triangles (t, 3) int64 (closed or nearly
    closed; orientation is fixed by :func:`meshes.build_sdf_grid`).
    ``resolution`` is the SDF grid spacing in m (pass the simulation dx;
    default: 1/64 of the mesh's largest extent). ``band_cells`` nodes around
    the surface get exact distances. ``name`` labels errors.
    """

    kind = sdf_kernels.MESH

    def __init__(self, vertices, triangles, resolution=None, band_cells=4, name="mesh", key="mesh"):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.lo = self.vertices.min(axis=0)
        self.hi = self.vertices.max(axis=0)
        if resolution is None:
            resolution = max((self.hi - self.lo).max(), 1e-6) / 64.0
        self.resolution = _positive(resolution, f"{key}: SDF resolution")
        self.band_cells = int(band_cells)
        self.phi_grid, self.grid_origin = meshes.build_sdf_grid(
            self.vertices, self.triangles, self.resolution, self.band_cells, name=name)
        self.grad_step = 0.5 * self.resolution

    def params(self):
        p = super().params()
        p[:3] = self.grid_origin
        p[3] = self.resolution
        return p

    def grid_data(self):
        return self.phi_grid.reshape(-1), self.phi_grid.shape

    def local_bound(self):
        return 0.5 * (self.lo + self.hi), 0.5 * float(np.linalg.norm(self.hi - self.lo))


class Mesh(TriangleMesh):
    """Triangle mesh file (OBJ / STL / PLY), converted once to an SDF grid.

    Placement: ``world = R(rotate_deg) @ (scale * file_point) + translate``.
    ``resolution`` and ``band_cells`` as in :class:`TriangleMesh`.
    """

    def __init__(self, path, translate=(0.0, 0.0, 0.0), rotate_deg=(0.0, 0.0, 0.0), scale=1.0,
                 resolution=None, band_cells=4, key=None):
        self.path = str(path)
        key = key or f"{path}: mesh"
        self.translation = _vec3(translate, f"{key}.translate")
        self.rotate_deg = _vec3(rotate_deg, f"{key}.rotate")
        self.rotation = euler_xyz_matrix(self.rotate_deg)
        self.scale = _positive(scale, f"{key}.scale")
        points, triangles = meshes.read_triangles(path)
        super().__init__(points * self.scale, triangles, resolution, band_cells,  # local = scaled file frame
                         name=self.path if key.startswith(str(path)) else f"{key} ({self.path})", key=key)


class Motion:
    """Rigid motion: linear velocity (m/s) and angular velocity (rad/s, axis * rate).

    The body rotates about ``pivot`` (m; inside a Collider, None means the
    shape centre, on its own the origin), which itself moves with the linear
    velocity. Speeds are zero before ``start_time`` and from ``end_time`` on
    (the body stays where it is), and ramp linearly from 0 to full over
    ``ramp_time`` s after ``start_time``. Positions use the exact integral of
    the ramped speed, so they do not depend on the time step. ``key`` names it in errors.
    """

    def __init__(self, linear_velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), pivot=None,
                 ramp_time=0.0, start_time=0.0, end_time=math.inf, key="motion"):
        self.key = key
        self.linear_velocity = _vec3(linear_velocity, f"{key}.linear_velocity")
        self.angular_velocity = _vec3(angular_velocity, f"{key}.angular_velocity")
        self.pivot = None if pivot is None else _vec3(pivot, f"{key}.pivot")
        self.ramp_time = float(ramp_time)
        self.start_time = float(start_time)
        self.end_time = float(end_time)
        if not (self.ramp_time >= 0.0 and math.isfinite(self.ramp_time)):
            raise SceneError(f"{key}.ramp_time: must be >= 0 s, got {ramp_time!r}")
        if not (math.isfinite(self.start_time) and self.end_time >= self.start_time):
            raise SceneError(f"{key}.end_time: must be >= start_time ({start_time!r}), got {end_time!r}")

    def with_pivot(self, default_pivot):
        """A copy whose pivot is ``default_pivot`` if none was given."""
        if self.pivot is not None:
            return self
        return Motion(self.linear_velocity, self.angular_velocity, default_pivot,
                      self.ramp_time, self.start_time, self.end_time, key=self.key)

    @property
    def is_moving(self):
        return bool(np.any(self.linear_velocity != 0.0) or np.any(self.angular_velocity != 0.0))

    def speed_factor(self, t):
        """Fraction (0..1) of the full speeds at time t s."""
        if t < self.start_time or t >= self.end_time:
            return 0.0
        tau = t - self.start_time
        return 1.0 if self.ramp_time <= 0.0 or tau >= self.ramp_time else tau / self.ramp_time

    def travel_time(self, t):
        """Integral of speed_factor from start_time to t (s): distance = speed * this."""
        tau = min(t, self.end_time) - self.start_time
        if tau <= 0.0:
            return 0.0
        r = self.ramp_time
        if r <= 0.0:
            return tau
        return tau * tau / (2.0 * r) if tau <= r else tau - 0.5 * r

    def angle(self, t):
        """Rotation angle (rad) about the angular-velocity axis at time t."""
        return float(np.linalg.norm(self.angular_velocity)) * self.travel_time(t)

    def pivot_at(self, t):
        p0 = np.zeros(3) if self.pivot is None else self.pivot
        return p0 + self.linear_velocity * self.travel_time(t)

    def rotation_at(self, t):
        rate = np.linalg.norm(self.angular_velocity)
        if rate == 0.0:
            return np.eye(3)
        return axis_angle_matrix(self.angular_velocity / rate, self.angle(t))

    def transform(self, t):
        """(R (3, 3), translation (3,)): a body point at rest x0 is at R @ x0 + translation."""
        r = self.rotation_at(t)
        p0 = np.zeros(3) if self.pivot is None else self.pivot
        return r, self.pivot_at(t) - r @ p0

    def velocities(self, t):
        """(linear (3,) m/s, angular (3,) rad/s, pivot (3,) m) at time t."""
        s = self.speed_factor(t)
        return s * self.linear_velocity, s * self.angular_velocity, self.pivot_at(t)

    def velocity(self, points, t):
        """Velocity (n, 3) m/s of body points at world positions (n, 3) m: v + w x (x - pivot)."""
        v, w, pivot = self.velocities(t)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return v + np.cross(w, pts - pivot)


class Collider:
    """A shape, optionally moving, as a solid for the fluid.

    ``invert=True`` makes it a container (solid outside the shape).
    ``friction`` is the Coulomb coefficient used by push-out (0 = free slip).
    """

    def __init__(self, shape, motion=None, invert=False, friction=0.0, name=""):
        if not isinstance(shape, Shape):
            raise SceneError(f"{name or 'collider'}.solid: not a shape ({type(shape).__name__})")
        self.shape = shape
        self.motion = None if motion is None else motion.with_pivot(shape.center)
        self.invert = bool(invert)
        self.friction = float(friction)
        if not (self.friction >= 0.0 and math.isfinite(self.friction)):
            raise SceneError(f"{name or 'collider'}.friction: must be >= 0, got {friction!r}")
        self.name = name

    @property
    def is_kinematic(self):
        """True when the solid moves or deforms (its SDF depends on time)."""
        return self.shape.time_varying or (self.motion is not None and self.motion.is_moving)

    def transform(self, t):
        """Shape local -> world at time t: (R (3, 3), translation (3,)), world = R @ local + T."""
        r, tr = (np.eye(3), np.zeros(3)) if self.motion is None else self.motion.transform(t)
        return r @ self.shape.rotation, r @ self.shape.translation + tr

    def frame_row(self, t):
        """Packed world-to-local frame (12,) for the kernels."""
        r, tr = self.transform(t)
        return np.concatenate([r.T.reshape(-1), tr])

    def motion_row(self, t):
        """Packed (linear velocity, angular velocity, pivot) (9,) at time t."""
        if self.motion is None:
            return np.zeros(9)
        return np.concatenate(self.motion.velocities(t))

    def bound_row(self, t):
        """Packed world bounding sphere (centre, radius; -1 when inverted) and gradient step."""
        self.shape.at(t)
        c, radius = self.shape.local_bound()
        r, tr = self.transform(t)
        return np.concatenate([r @ c + tr, [-1.0 if self.invert else radius, self.shape.grad_step]])

    def phi(self, points, t):
        """World SDF (n,) float64 m at world points (n, 3) m and time t s."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if self.shape.at(t):
            self.shape.__dict__.pop("_packs", None)
        phi, _ = self.shape.solo_pack(self.invert).phi_points(pts, self.frame_row(t)[None])
        return phi

    def velocity(self, points, t):
        """Solid velocity (n, 3) float64 m/s at world points (n, 3) m and time t s."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if not self.shape.time_varying:
            return np.zeros_like(pts) if self.motion is None else self.motion.velocity(pts, t)
        if self.shape.at(t):
            self.shape.__dict__.pop("_packs", None)
        pack = self.shape.solo_pack(self.invert)
        out = np.empty_like(pts)
        sdf_kernels.collider_velocity_points(0, pts, pack.params, pack.meta, pack.data, self.frame_row(t)[None],
                                             self.motion_row(t)[None], out)
        return out


def _identity_frames(m):
    return np.tile(np.concatenate([np.eye(3).reshape(-1), np.zeros(3)]), (m, 1))


class _Pack:
    """Kernel arrays for a list of shapes (mesh and velocity grids concatenated into ``data``).

    With ``data`` and ``meta`` given (rows of another pack's), the pack is a
    view of that pack's shapes and shares its data.
    """

    def __init__(self, shapes, inverts, data=None, meta=None):
        m = len(shapes)
        self.kinds = np.array([s.kind for s in shapes], dtype=np.int64)
        self.params = np.zeros((m, sdf_kernels.N_PARAMS))
        self.inverts = np.array(inverts, dtype=np.bool_).reshape(m)
        for c, shape in enumerate(shapes):
            self.params[c] = shape.params()
        if data is not None:
            self.meta = np.ascontiguousarray(meta, dtype=np.int64).reshape(m, 5)
            self.data = data
            return
        self.meta = np.zeros((m, 5), dtype=np.int64)
        self.meta[:, 4] = -1
        chunks, offset = [], 0
        for c, shape in enumerate(shapes):
            grid = shape.grid_data()
            if grid is not None:
                flat, dims = grid
                self.meta[c, :4] = (offset, *dims)
                chunks.append(flat)
                offset += flat.size
                velocity = shape.velocity_data()
                if velocity is not None:
                    self.meta[c, 4] = offset
                    chunks.append(velocity)
                    offset += velocity.size
        self.data = np.concatenate(chunks) if chunks else np.zeros(1)

    def phi_points(self, points, frames):
        n = points.shape[0]
        phi = np.empty(n)
        index = np.empty(n, dtype=np.int64)
        sdf_kernels.colliders_phi_points(points, self.kinds, self.params, self.meta, self.data,
                                         np.ascontiguousarray(frames), self.inverts, phi, index)
        return phi, index


class ColliderSet:
    """All colliders of a scene on one MAC grid (domain walls are not included)."""

    def __init__(self, colliders, grid):
        self.colliders = list(colliders)
        self.grid = grid
        self._static_ids = [i for i, c in enumerate(self.colliders) if not c.is_kinematic]
        self._moving_ids = [i for i, c in enumerate(self.colliders) if c.is_kinematic]
        self._deforming = [c.shape for c in self.colliders if c.shape.time_varying]
        self._pack()
        self._frictions = np.array([c.friction for c in self.colliders], dtype=np.float64)
        self._static_cell_phi = None
        #: SDF value given to cells when no collider is near: larger than the domain.
        self.far_value = float(np.linalg.norm(grid.size)) + grid.dx

    def _pack(self):
        self._versions = [shape.version for shape in self._deforming]
        self._all = _Pack([c.shape for c in self.colliders], [c.invert for c in self.colliders])
        self._static = self._subset(self._static_ids)
        self._moving = self._subset(self._moving_ids)

    def _subset(self, ids):
        return _Pack([self.colliders[i].shape for i in ids], [self.colliders[i].invert for i in ids],
                     data=self._all.data, meta=self._all.meta[ids])

    def _sync(self, t):
        """Bring deforming solids to time t; repack the kernel arrays when one changed.

        A deforming mesh rebuilds its SDF and velocity grids once per new time
        (foamfx/world/usd_solids.py); the static meshes' grids are copied
        into the new pack (a memory copy, small next to the rebuild).
        """
        for shape in self._deforming:
            shape.at(t)
        versions = [shape.version for shape in self._deforming]
        if versions != self._versions:  # also when someone else moved a shape (Collider.phi)
            self._pack()

    def __len__(self):
        return len(self.colliders)

    def __iter__(self):
        return iter(self.colliders)

    @property
    def is_empty(self):
        return not self.colliders

    def _frames(self, ids, t):
        if not ids:
            return np.zeros((0, 12))
        return np.stack([self.colliders[i].frame_row(t) for i in ids])

    def _rows(self, t):
        ids = range(len(self.colliders))
        frames = self._frames(list(ids), t)
        motions = np.stack([self.colliders[i].motion_row(t) for i in ids]) if ids else np.zeros((0, 9))
        bounds = np.stack([self.colliders[i].bound_row(t) for i in ids]) if ids else np.zeros((0, 5))
        return frames, motions, bounds

    def _fill_cells(self, pack, ids, t, out):
        g = self.grid
        sdf_kernels.colliders_phi_cells(g.origin_array, float(g.dx), pack.kinds, pack.params, pack.meta,
                                        pack.data, self._frames(ids, t), pack.inverts, out)

    def cell_phi(self, t, out=None):
        """Min collider SDF at cell centres, (nx, ny, nz) float64 m (far_value where none).

        Static colliders are evaluated once and cached.
        """
        self._sync(t)
        if self._static_cell_phi is None:
            static = np.full(self.grid.shape, self.far_value)
            if self._static_ids:
                self._fill_cells(self._static, self._static_ids, 0.0, static)
            self._static_cell_phi = static
        if out is None:
            out = np.empty(self.grid.shape)
        out[...] = self._static_cell_phi
        if self._moving_ids:
            self._fill_cells(self._moving, self._moving_ids, t, out)
        return out

    def face_velocities(self, t, cell_phi, u_s, v_s, w_s):
        """Write solid normal velocities (m/s) on faces next to solid cells (cell_phi < 0).

        u_s (nx+1, ny, nz), v_s (nx, ny+1, nz), w_s (nx, ny, nz+1) float64,
        updated in place; other faces are left untouched. Each face takes the
        velocity of the collider with the smallest SDF at the face centre.
        """
        if self.is_empty:
            return
        self._sync(t)
        frames, motions, _ = self._rows(t)
        p, g = self._all, self.grid
        for axis, face in enumerate((u_s, v_s, w_s)):
            sdf_kernels.solid_face_velocity(axis, cell_phi, g.origin_array, float(g.dx), p.kinds, p.params,
                                            p.meta, p.data, frames, p.inverts, motions, face)

    def push_out(self, x, v, radius, t, dim, friction=None):
        """Move particles closer than ``radius`` m to a solid back to SDF = radius, in place.

        x (n, 3) float64 m, v (n, 3) float64 m/s. Removes the inward normal
        part of v - v_solid and applies Coulomb friction to the tangential
        part (``friction`` overrides every collider's own coefficient). With
        dim == 2 the z components of x and v are never changed.
        """
        if self.is_empty or x.shape[0] == 0:
            return
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        self._sync(t)
        frames, motions, bounds = self._rows(t)
        p = self._all
        mu = -1.0 if friction is None else float(friction)
        sdf_kernels.push_out_particles(x, v, float(radius), int(dim), mu, p.kinds, p.params, p.meta, p.data,
                                       frames, p.inverts, motions, bounds, self._frictions)

    def phi(self, points, t):
        """Min collider SDF (n,) m at world points (n, 3) m (far_value where none)."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if self.is_empty:
            return np.full(pts.shape[0], self.far_value)
        self._sync(t)
        phi, _ = self._all.phi_points(pts, self._rows(t)[0])
        return phi
