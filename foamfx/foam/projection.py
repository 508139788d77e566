"""Projection maps of the water (paper §3.1.1, Eqs. 1-5): depth map Z and acceleration map D.

The projective space is the image plane of one camera sampled by ``N_x x N_y``
nodes at a spacing of ``h`` pixels (paper: 400 x 300, h = 2), so the image is
``W x H = N_x h x N_y h`` pixels. Node ``(i, j)`` sits at the pixel
``((i + 1/2) h, (j + 1/2) h)``, the centre of its h x h block; ``j`` counts
upwards like OpenGL's window y (row 0 of a map is the bottom of the picture).

Each water particle ``x`` is projected with the 4x4 matrix P (Eq. 1), divided
by ``w`` on x and y only (Eq. 2): ``x_p = W (1/2 + x'/2w)``, ``y_p = H (1/2 +
y'/2w)``, ``z_p = z'``. With OpenGL's projection ``z' = a d + b`` is an affine
function of the distance ``d = w`` in front of the camera (``a ~ 1``), so Z is
in metres up to that offset (:meth:`ProjectiveSpace.distance`). Its radius
``r`` projects with Eq. (3): ``r_p = r W |P_1,1:3| / w`` pixels (the paper's
formula: with W rather than W/2 it is the projected *diameter*, so neighbouring
splats overlap and the map has no holes) and ``r_z = r |P_3,1:3|`` in depth.
Every node within ``r_p`` of ``(x_p, y_p)`` takes the depth-buffer minimum of
Eq. (4), ``z_ij <- min(z_ij, z_p - r_z h_ij)`` with ``h_ij = sqrt(1 - rho^2 /
r_p^2)`` (Eq. 5), and the index of the particle that won, from which D (and the
velocity, omega, ... of the water seen at the node) are read. Threads rasterise
contiguous blocks of particles into maps of their own, merged afterwards; the
minimum is exact and ties go to the lower index, so the maps are the same for
any number of threads.
"""

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange

@dataclass(frozen=True)
class ProjectiveSpace:
    """The node grid of one camera: P and Q = P^-1 (Eqs. 1, 7), image and node sizes.

    P, Q : (4, 4) float64           world -> clip and back (OpenGL conventions)
    nx, ny : int                    nodes across and up
    spacing : float, px             h, pixels between nodes
    width, height : float, px       W = nx h, H = ny h
    focal_x, focal_y : float        the projection's 1 / (aspect tan(fov / 2)), 1 / tan(fov / 2)
    """

    P: np.ndarray
    Q: np.ndarray
    nx: int
    ny: int
    spacing: float
    focal_x: float
    focal_y: float

    @classmethod
    def from_camera(cls, camera, nodes, spacing):
        """The projective space of ``camera`` with ``nodes`` = (N_x, N_y) at ``spacing`` px."""
        nx, ny = int(nodes[0]), int(nodes[1])
        width, height = nx * spacing, ny * spacing
        P = camera.projection(width, height)
        eye = camera.projection_matrix(width / height)
        return cls(P, np.linalg.inv(P), nx, ny, float(spacing), float(eye[0, 0]), float(eye[1, 1]))

    @property
    def width(self):
        return self.nx * self.spacing

    @property
    def height(self):
        return self.ny * self.spacing

    @property
    def node_scale(self):
        """Metres per node per metre of distance: a node at distance d spans ``node_scale * d`` m."""
        return 2.0 / (self.ny * self.focal_y)

    def node_slopes(self):
        """(sx (nx,), sy (ny,)) float64: eye-space x / d and y / d of every node's view ray."""
        sx = (2.0 * (np.arange(self.nx) + 0.5) / self.nx - 1.0) / self.focal_x
        sy = (2.0 * (np.arange(self.ny) + 0.5) / self.ny - 1.0) / self.focal_y
        return sx, sy

    def node_pixels(self, i, j):
        """Pixel coordinates (x_p, y_p) of node coordinates ``i``, ``j`` (arrays or floats)."""
        return (np.asarray(i) + 0.5) * self.spacing, (np.asarray(j) + 0.5) * self.spacing

    def depth_coefficients(self):
        """(a, b) with ``z' = a d + b`` for a point at distance ``d`` in front of the camera."""
        # P = proj @ view: row 3 is -(view row 2) (w = d) and row 2 = a * row 3 + (0, 0, 0, proj[2, 3])
        a = float(self.P[3, :3] @ self.P[2, :3]) / float(self.P[3, :3] @ self.P[3, :3])
        b = float(self.P[2, 3] - a * self.P[3, 3])
        return a, b

    def distance(self, z):
        """Distance in front of the camera (m) of projected depths ``z`` (any shape; inf stays inf)."""
        a, b = self.depth_coefficients()
        return (np.asarray(z, dtype=np.float64) - b) / a


@dataclass
class DepthMaps:
    """The maps of one frame, all (ny, nx), row j = node row j (bottom first).

    Z : float64, clip z (Eq. 4); +inf where no water projects
    nearest : int64, index into the frame's particles of the node's front particle; -1 = none
    D : float64, m/s^2, the acceleration d of that particle (0 where none)
    """

    Z: np.ndarray
    nearest: np.ndarray
    D: np.ndarray

    @property
    def water(self):
        """(ny, nx) bool: nodes some water projects onto."""
        return self.nearest >= 0


@njit_inline
def _project_one(x, p, P, width, height, radius, row0):
    """Eqs. (1)-(3) for particle p: (x_p, y_p, z_p, r_p); r_p = -1 when it cannot touch the image."""
    px, py, pz = x[p, 0], x[p, 1], x[p, 2]
    xc = P[0, 0] * px + P[0, 1] * py + P[0, 2] * pz + P[0, 3]
    yc = P[1, 0] * px + P[1, 1] * py + P[1, 2] * pz + P[1, 3]
    zc = P[2, 0] * px + P[2, 1] * py + P[2, 2] * pz + P[2, 3]
    w = P[3, 0] * px + P[3, 1] * py + P[3, 2] * pz + P[3, 3]
    if not (w > 0.0) or zc < -w or zc > w:  # behind the near plane or past the far plane
        return 0.0, 0.0, zc, -1.0
    xp = width * (0.5 + 0.5 * xc / w)
    yp = height * (0.5 + 0.5 * yc / w)
    rp = radius * width * row0 / w
    if not (rp > 0.0) or xp + rp < 0.0 or xp - rp > width or yp + rp < 0.0 or yp - rp > height:
        rp = -1.0
    return xp, yp, zc, rp


@njit_parallel
def project_particles(x, P, width, height, radius, out):
    """Eqs. (1)-(3) for every particle.

    x : (n, 3) float64, m; P : (4, 4) float64; width, height : px; radius : m.
    out : (n, 4) float64 written: x_p, y_p (px), z_p (clip z), r_p (px); r_p = -1
    marks a particle that cannot touch the image (behind the near plane, past
    the far plane, or its footprint outside the picture).
    """
    row0 = math.sqrt(P[0, 0] ** 2 + P[0, 1] ** 2 + P[0, 2] ** 2)
    for p in prange(x.shape[0]):
        out[p, 0], out[p, 1], out[p, 2], out[p, 3] = _project_one(x, p, P, width, height, radius, row0)


@njit_parallel
def depth_buffer(x, P, width, height, radius, spacing, z_maps, near_maps):
    """Eqs. (1)-(5): every particle projected and its footprint's depth-buffer minimum taken.

    x : (n, 3) float64, m; P : (4, 4); width, height : px; radius : r of Eq. (3), m;
    spacing : h, px. z_maps, near_maps : (G, ny, nx) float64 / int64, filled
    with +inf / -1 by the caller: group g of G takes the g-th contiguous block
    of particles into its own maps (no two threads write one map). The groups
    are merged by :func:`merge_depth`; ties go to the smaller particle index,
    so the result is the same for any G and any thread count.
    """
    groups, ny, nx = z_maps.shape
    n = x.shape[0]
    size = (n + groups - 1) // groups
    row0 = math.sqrt(P[0, 0] ** 2 + P[0, 1] ** 2 + P[0, 2] ** 2)
    r_z = radius * math.sqrt(P[2, 0] ** 2 + P[2, 1] ** 2 + P[2, 2] ** 2)
    inv = 1.0 / spacing
    for g in prange(groups):
        z_out = z_maps[g]
        nearest_out = near_maps[g]
        for p in range(g * size, min((g + 1) * size, n)):
            xp, yp, zp, rp = _project_one(x, p, P, width, height, radius, row0)
            if rp < 0.0:
                continue
            j0 = max(int(math.ceil((yp - rp) * inv - 0.5)), 0)
            j1 = min(int(math.floor((yp + rp) * inv - 0.5)), ny - 1)
            i0 = max(int(math.ceil((xp - rp) * inv - 0.5)), 0)
            i1 = min(int(math.floor((xp + rp) * inv - 0.5)), nx - 1)
            inv_r2 = 1.0 / (rp * rp)
            z_front = zp - r_z
            for j in range(j0, j1 + 1):
                dy = (j + 0.5) * spacing - yp
                for i in range(i0, i1 + 1):
                    dx = (i + 0.5) * spacing - xp
                    s = 1.0 - (dx * dx + dy * dy) * inv_r2
                    if s < 0.0 or z_front > z_out[j, i]:
                        continue  # outside the footprint, or even its front is behind the node's depth
                    z = zp - r_z * math.sqrt(s)
                    if z < z_out[j, i] or (z == z_out[j, i] and p < nearest_out[j, i]):
                        z_out[j, i] = z
                        nearest_out[j, i] = p


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def merge_depth(z_maps, near_maps, z_out, nearest_out):
    """The per-group maps of :func:`depth_buffer` merged: least depth, ties to the smaller index."""
    groups, ny, nx = z_maps.shape
    for j in prange(ny):
        for i in range(nx):
            best, who = z_maps[0, j, i], near_maps[0, j, i]
            for g in range(1, groups):
                z, k = z_maps[g, j, i], near_maps[g, j, i]
                if k >= 0 and (who < 0 or z < best or (z == best and k < who)):
                    best, who = z, k
            z_out[j, i], nearest_out[j, i] = best, who


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def gather_scalar(values, nearest, background, out):
    """``out[j, i] = values[nearest[j, i]]`` (``background`` where nearest < 0); (ny, nx) float64."""
    ny, nx = nearest.shape
    for j in prange(ny):
        for i in range(nx):
            k = nearest[j, i]
            out[j, i] = values[k] if k >= 0 else background


def project(space, x, radius):
    """(n, 4) projected particles: x_p, y_p, z_p, r_p (-1 = off the picture); Eqs. (1)-(3)."""
    proj = np.empty((x.shape[0], 4))
    project_particles(np.ascontiguousarray(x, dtype=np.float64), space.P, space.width, space.height,
                      float(radius), proj)
    return proj


def depth_maps(space, x, acceleration, radius, seconds=None):
    """:class:`DepthMaps` of particles ``x`` (n, 3) m with accelerations (n,) m/s^2, radius r (m).

    ``seconds`` (dict), when given, receives the time of each step: depth
    (Eqs. 1-5, per thread group), merge (the groups' maps), gather (D).
    """
    clock = [time.perf_counter()]

    def lap(name):
        clock.append(time.perf_counter())
        if seconds is not None:
            seconds[name] = seconds.get(name, 0.0) + clock[-1] - clock[-2]

    x = np.ascontiguousarray(x, dtype=np.float64)
    groups = max(1, min(numba.get_num_threads(), x.shape[0] // 4096))
    z_maps = np.full((groups, space.ny, space.nx), np.inf)
    near_maps = np.full((groups, space.ny, space.nx), -1, dtype=np.int64)
    depth_buffer(x, space.P, space.width, space.height, float(radius), space.spacing, z_maps, near_maps)
    lap("depth")
    Z = np.empty((space.ny, space.nx))
    nearest = np.empty((space.ny, space.nx), dtype=np.int64)
    merge_depth(z_maps, near_maps, Z, nearest)
    lap("merge")
    D = np.empty_like(Z)
    gather_scalar(np.ascontiguousarray(acceleration, dtype=np.float64), nearest, 0.0, D)
    lap("gather")
    return DepthMaps(Z, nearest, D)
