"""Solids and emitter volumes from USD mesh prims: static, moved by their transforms, or deforming.

A ``{ shape = "usd", file = ..., prim = ... }`` entry names a UsdGeom.Mesh.
What the file holds decides how it moves (:func:`usd_body`):

- **static**: neither its points nor any transform above it change over the
  scene's frames. Its world-space triangles (metres, y up) at the first
  frame become one SDF grid, as a mesh file's do.
- **rigid**: the transforms change, the points do not, and every sample's
  world transform is the first frame's times a rotation and a translation.
  The first frame's triangles make the SDF grid once; a
  :class:`UsdRigidMotion` moves it like a scene ``motion`` does.
- **deforming**: the points are time-sampled with different values (or a
  transform scales or shears over time). :class:`DeformingUsdMesh` rebuilds
  its SDF grid and a velocity grid (the velocity of each node's closest
  surface point) at every new time the solver asks for; the last two times
  are kept, so a substep, which asks at its start and end, costs one rebuild.

Time: scene time t (s after ``scene.frames[0]``) reads time code
``(frames[0] / fps + t) * timeCodesPerSecond`` (foamfx/io/usd_stage.py); between
samples USD's own interpolation applies (linear for points and transform
operations). A rigid motion's velocities are differences of its (float64)
transforms over ``VELOCITY_STEP`` time codes kept inside one sample
interval; a deforming mesh's point velocities are the differences of the
two samples around t (USD points are float32: a short difference would be
round-off), exact for their linear interpolation. Either way a solid moving
linearly between its samples gets its exact velocity.
"""

import math

import numpy as np

from foamfx.core.errors import FoamfxError, SceneError
from foamfx.kernels import sdf as sdf_kernels
from foamfx.world import meshes
from foamfx.world.colliders import TriangleMesh, _positive

#: Time codes between the two evaluations of a finite-difference velocity (inside one sample interval).
VELOCITY_STEP = 1e-3
#: Largest |Q^T Q - I| of a relative transform still taken as a rotation (rigid motion).
RIGID_TOLERANCE = 1e-6
#: Times (time codes) whose deforming grids are kept.
KEPT_TIMES = 2
#: Nodes around a deforming mesh's surface with exact distances (a still mesh has 4): the
#: exact band is most of a rebuild's cost, and push-out and the solid cells need only the
#: first cell or two; beyond the band distances are swept (foamfx/world/meshes.py).
DEFORMING_BAND_CELLS = 2


def polar_rotation(m):
    """The rotation (3, 3) closest to ``m`` (its polar factor, det +1)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    if np.linalg.det(r) < 0.0:
        u[:, -1] = -u[:, -1]
        r = u @ vt
    return r


def rotation_vector(r):
    """Axis * angle (3,) rad of rotation matrix ``r`` (angle in [0, pi])."""
    skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = 0.5 * np.linalg.norm(skew)
    c = 0.5 * (np.trace(r) - 1.0)
    angle = math.atan2(s, c)
    if s < 1e-12:
        return 0.5 * skew  # angle ~ 0: sin(angle) ~ angle
    return skew * (0.5 * angle / s)


class UsdMeshSource:
    """One Mesh prim of a USD stage, read in foamfx units and axes at scene times.

    ``label`` is the scene file, ``key`` the entry's dotted key: every error is
    one line ``label: key.file|prim: ...``. ``fps`` and ``frame_start`` map
    scene time to time codes.
    """

    def __init__(self, path, prim_path, fps, frame_start, label, key):
        from foamfx.io import usd_stage

        self.path = str(path)
        self.prim_path = str(prim_path)
        self.key = key
        try:
            stage = usd_stage.open_stage(path)
            usd_stage.check_units(stage, path)
        except FoamfxError as e:
            raise SceneError(f"{label}: {key}.file: {e}") from None
        self.where = f"{label}: {key}.prim: {self.path}: {self.prim_path}"
        try:
            self.mesh = usd_stage.mesh_prim(stage, self.prim_path, f"{label}: {key}.prim: {self.path}")
        except FoamfxError as e:
            raise SceneError(str(e)) from None
        self.stage = stage  # the prim needs its stage alive
        self.prim = self.mesh.GetPrim()
        self.axes = usd_stage.stage_axes(stage)
        self.tcps = float(stage.GetTimeCodesPerSecond())
        self.start_seconds = float(frame_start) / float(fps)
        self._world_transform = usd_stage.world_transform
        self._points = usd_stage.mesh_points
        for name in ("faceVertexCounts", "faceVertexIndices"):
            if len(self.prim.GetAttribute(name).GetTimeSamples()) > 1:
                raise SceneError(f"{self.where}: {name}: time-sampled topology (points added or removed) "
                                 "is not supported; only the points may be animated")
        rest = self.time_code(0.0)
        try:
            local = self._points(self.mesh, rest, self.where)
            tris = usd_stage.mesh_triangles(self.mesh, rest, local.shape[0], self.where)
        except FoamfxError as e:
            raise SceneError(str(e)) from None
        self.n_points = local.shape[0]
        self.point_times = list(self.mesh.GetPointsAttr().GetTimeSamples())
        self.xform_times = usd_stage.xform_time_samples(self.prim)
        self.knots = np.array(sorted(set(self.point_times) | set(self.xform_times)), dtype=np.float64)
        rest_world = self.world_points(rest)
        # weld once at rest: the same vertex map serves every time (the topology is fixed)
        self.weld_first, inverse = meshes.weld_map(rest_world)
        self.triangles = inverse[tris]
        self.triangles = self.triangles[meshes.nonzero_area(rest_world[self.weld_first], self.triangles)]
        if self.triangles.shape[0] == 0:
            raise SceneError(f"{self.where}: mesh has no triangles with non-zero area")
        self.rest_points = rest_world[self.weld_first]

    def time_code(self, t):
        """Time code (float) of scene time t s."""
        return (self.start_seconds + float(t)) * self.tcps

    def transform(self, tc):
        """(L (3, 3), T (3,)) local-to-world of the prim at time code tc, in foamfx."""
        return self._world_transform(self.prim, tc, self.axes)

    def world_points(self, tc):
        """(n, 3) float64 world points (m, y up) of the mesh at time code tc (every point, unwelded)."""
        local = self._points(self.mesh, tc, self.where)
        if local.shape[0] != self.n_points:
            raise SceneError(f"{self.where}: points: {local.shape[0]} points at time code {tc:g}, "
                             f"{self.n_points} at the first frame (the topology must not change)")
        rot, shift = self.transform(tc)
        return local @ rot.T + shift

    def interval(self, tc):
        """(lo, hi): the sample times around tc (the one starting at tc when tc is a sample; +-inf outside)."""
        k = self.knots
        lo, hi = -math.inf, math.inf
        if k.size:
            i = int(np.searchsorted(k, tc, side="right"))
            lo = k[i - 1] if i > 0 else -math.inf
            hi = k[i] if i < k.size else math.inf
        return lo, hi

    def bracket(self, tc):
        """(tc1, tc2): the finite-difference pair around tc, inside one sample interval (right one at a sample)."""
        lo, hi = self.interval(tc)
        return max(tc - VELOCITY_STEP, lo), min(tc + VELOCITY_STEP, hi)

    def motion_kind(self):
        """``"static"``, ``"rigid"`` or ``"deforming"`` over the stage's samples."""
        if len(self.point_times) > 1:
            # DCCs often write a sample per frame for a mesh that does not move: compare them
            first = np.asarray(self.mesh.GetPointsAttr().Get(self.point_times[0]), dtype=np.float64)
            for tc in self.point_times[1:]:
                pts = np.asarray(self.mesh.GetPointsAttr().Get(tc), dtype=np.float64).reshape(-1, 3)
                if pts.shape[0] != self.n_points:
                    raise SceneError(f"{self.where}: points: {pts.shape[0]} points at time code {tc:g}, "
                                     f"{self.n_points} at the first frame (the topology must not change)")
                if not np.isfinite(pts).all():
                    raise SceneError(f"{self.where}: points: NaN or Inf at time code {tc:g}")
                if not np.array_equal(pts, first):
                    return "deforming"
        if len(self.xform_times) < 2:
            return "static"
        l0, t0 = self.transform(self.time_code(0.0))
        inv0 = np.linalg.inv(l0)
        moving = False
        for tc in self.xform_times:
            rot, shift = self.transform(tc)
            q = rot @ inv0
            if np.abs(q.T @ q - np.eye(3)).max() > RIGID_TOLERANCE or np.linalg.det(q) < 0.0:
                return "deforming"  # a transform that scales or shears over time
            moving |= not (np.allclose(q, np.eye(3), rtol=0.0, atol=1e-12)
                           and np.allclose(shift, t0, rtol=0.0, atol=1e-12 * (1.0 + np.abs(t0).max())))
        return "rigid" if moving else "static"


class UsdRigidMotion:
    """The rigid motion of a USD prim's transforms, relative to its pose at scene time 0.

    Duck-types :class:`foamfx.world.colliders.Motion`: a body point at rest
    (time 0) ``x0`` is at ``R(t) x0 + T(t) - R(t) T0``, where ``L(t) = R(t) L0``
    with R the rotation nearest ``L(t) L0^-1`` (USD interpolates matrix
    operations entry by entry; the polar factor keeps the body rigid) and T(t)
    the prim's origin. The body point at x moves at ``v + w x (x - T(t))``.
    """

    pivot = None

    def __init__(self, source, key="motion"):
        self.source = source
        self.key = key
        l0, self.t0 = source.transform(source.time_code(0.0))
        self.inv0 = np.linalg.inv(l0)

    is_moving = True

    def with_pivot(self, default_pivot):
        return self

    def _pose(self, tc):
        rot, shift = self.source.transform(tc)
        return polar_rotation(rot @ self.inv0), shift

    def rotation_at(self, t):
        return self._pose(self.source.time_code(t))[0]

    def transform(self, t):
        """(R (3, 3), translation (3,)): a body point at rest x0 is at R @ x0 + translation."""
        r, shift = self._pose(self.source.time_code(t))
        return r, shift - r @ self.t0

    def velocities(self, t):
        """(linear (3,) m/s, angular (3,) rad/s, pivot (3,) m) at time t."""
        src = self.source
        tc = src.time_code(t)
        tc1, tc2 = src.bracket(tc)
        r1, s1 = self._pose(tc1)
        r2, s2 = self._pose(tc2)
        seconds = (tc2 - tc1) / src.tcps
        _, pivot = src.transform(tc)
        return (s2 - s1) / seconds, rotation_vector(r2 @ r1.T) / seconds, pivot

    def velocity(self, points, t):
        v, w, pivot = self.velocities(t)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return v + np.cross(w, pts - pivot)


class DeformingUsdMesh(TriangleMesh):
    """A USD mesh whose points (or scaling transforms) change: SDF and velocity grids per time.

    World frame (identity placement). At each new time code the world
    triangles are rebuilt into an SDF grid of spacing ``resolution`` m
    (:func:`meshes.build_sdf_grid`), and each node gets the velocity of its
    closest surface point (the triangle corners' velocities, barycentric;
    :func:`foamfx.kernels.sdf.closest_point_velocity`). The last
    ``KEPT_TIMES`` builds are kept. A :class:`TriangleMesh` whose grids
    :meth:`at` replaces (its packing and bounds are the mesh's).
    """

    time_varying = True

    def __init__(self, source, resolution, band_cells=DEFORMING_BAND_CELLS):
        self.source = source
        self.resolution = _positive(resolution, f"{source.key}: SDF resolution")
        self.band_cells = int(band_cells)
        self.grad_step = 0.5 * self.resolution
        self.builds = 0  # SDF rebuilds so far (benchmarks and tests read it)
        self._kept = {}
        self._tc = None
        self.at(0.0)

    def _build(self, tc):
        src = self.source
        first = src.weld_first
        pts = src.world_points(tc)[first]
        # points are float32 in USD: difference the samples around tc (exact for their linear
        # interpolation), not two nearby interpolated values; outside the samples nothing moves
        tc1, tc2 = src.interval(tc)
        if math.isfinite(tc1) and math.isfinite(tc2):
            vel = (src.world_points(tc2)[first] - src.world_points(tc1)[first]) * (src.tcps / (tc2 - tc1))
        else:
            vel = np.zeros_like(pts)
        tris = src.triangles[meshes.nonzero_area(pts, src.triangles)]
        if tris.shape[0] == 0:
            raise SceneError(f"{src.where}: mesh has no triangles with non-zero area at time code {tc:g}")
        phi, origin, closest, oriented = meshes.build_sdf_grid(pts, tris, self.resolution, self.band_cells,
                                                               name=src.where, with_closest=True)
        velocity = np.empty(phi.shape + (3,))
        sdf_kernels.closest_point_velocity(np.ascontiguousarray(pts[oriented]), np.ascontiguousarray(vel[oriented]),
                                           origin, self.resolution, closest, velocity)
        self.builds += 1
        return phi, origin, velocity, pts.min(axis=0), pts.max(axis=0)

    def geometry_time(self, tc):
        """The time code whose geometry tc shows: after the last sample the last one, before the
        first one a time just before it (points held, nothing moving), else tc itself."""
        knots = self.source.knots
        if knots.size and tc >= knots[-1]:
            return float(knots[-1])
        if knots.size and tc < knots[0]:
            return float(knots[0]) - 1.0
        return tc

    def at(self, t):
        tc = self.geometry_time(self.source.time_code(t))  # a solid at rest is not rebuilt
        if tc == self._tc:
            return False
        if tc not in self._kept:
            if len(self._kept) >= KEPT_TIMES:
                self._kept.pop(next(iter(self._kept)))
            self._kept[tc] = self._build(tc)
        self.phi_grid, self.grid_origin, self.velocity_grid, self.lo, self.hi = self._kept[tc]
        self._tc = tc
        self.version += 1
        self.__dict__.pop("_packs", None)
        return True

    def velocity_data(self):
        return self.velocity_grid.reshape(-1)


def usd_body(model, scene, dx, key, has_motion=False):
    """(shape, motion or None) of a scene ``UsdShape`` table; SceneError naming the scene and ``key``.

    ``has_motion``: the entry also has a scene ``motion`` (allowed only on a
    prim the file does not animate).
    """
    label = getattr(scene, "label", None) or getattr(scene, "path", "scene")
    m = scene.model
    source = UsdMeshSource(scene.resolve(model.file), model.prim, m.scene.fps, m.scene.frames[0], label, key)
    kind = source.motion_kind()
    if kind != "static" and has_motion:
        raise SceneError(f"{label}: {key}: {source.path}: {source.prim_path} is animated in the file "
                         f"({kind}); remove the entry's motion")
    if kind == "deforming":
        return DeformingUsdMesh(source, dx), None
    shape = TriangleMesh(source.rest_points, source.triangles, dx, name=source.where, key=key)
    return shape, (UsdRigidMotion(source, key=key) if kind == "rigid" else None)


def usd_mesh_volume(model, scene, key):
    """(volume m^3 the USD mesh encloses at scene time 0, its depth in z m)."""
    label = getattr(scene, "label", None) or getattr(scene, "path", "scene")
    m = scene.model
    source = UsdMeshSource(scene.resolve(model.file), model.prim, m.scene.fps, m.scene.frames[0], label, key)
    a, b, c = (source.rest_points[source.triangles[:, i]] for i in range(3))
    depth = float(np.ptp(source.rest_points[:, 2]))
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0), depth
