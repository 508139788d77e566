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
velocity, omega, ... of the water seen at the node) are read.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from foamfx._jit import njit_inline, njit_parallel, prange

#: Node rows per band of the parallel depth-buffer pass (each band is written by one thread).
BAND_ROWS = 16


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
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        xc = P[0, 0] * px + P[0, 1] * py + P[0, 2] * pz + P[0, 3]
        yc = P[1, 0] * px + P[1, 1] * py + P[1, 2] * pz + P[1, 3]
        zc = P[2, 0] * px + P[2, 1] * py + P[2, 2] * pz + P[2, 3]
        w = P[3, 0] * px + P[3, 1] * py + P[3, 2] * pz + P[3, 3]
        xp = width * (0.5 + 0.5 * xc / w) if w > 0.0 else 0.0
        yp = height * (0.5 + 0.5 * yc / w) if w > 0.0 else 0.0
        rp = radius * width * row0 / w if w > 0.0 else -1.0
        out[p, 0], out[p, 1], out[p, 2], out[p, 3] = xp, yp, zc, rp
        if (w <= 0.0 or zc < -w or zc > w or not (rp > 0.0) or xp + rp < 0.0 or xp - rp > width
                or yp + rp < 0.0 or yp - rp > height):
            out[p, 3] = -1.0


@njit_parallel
def band_lists(proj, spacing, band_rows, nbands, start_out):
    """Particles listed under every row band their footprint touches (so each band sees only its own).

    proj : (n, 4) from :func:`project_particles`; start_out : (nbands + 1,)
    int64, written: band b's entries are ``entries[start_out[b]:start_out[b + 1]]``.
    Returns entries (m,) int64 particle indices, in particle order within a band.
    Parallel over fixed chunks of particles (count per chunk and band, prefix
    sums in band-then-chunk order, fill), so the lists are those of a serial
    pass whatever the thread count.
    """
    n = proj.shape[0]
    nchunks = max(1, min(256, n // 16384))
    size = (n + nchunks - 1) // nchunks
    counts = np.zeros((nchunks, nbands), dtype=np.int64)
    for c in prange(nchunks):
        for p in range(c * size, min((c + 1) * size, n)):
            if proj[p, 3] >= 0.0:
                lo, hi = _band_span(proj[p, 1], proj[p, 3], spacing, band_rows, nbands)
                for b in range(lo, hi + 1):
                    counts[c, b] += 1
    cursor = np.empty((nchunks, nbands), dtype=np.int64)
    total = 0
    for b in range(nbands):
        start_out[b] = total
        for c in range(nchunks):
            cursor[c, b] = total
            total += counts[c, b]
    start_out[nbands] = total
    entries = np.empty(total, dtype=np.int64)
    for c in prange(nchunks):
        for p in range(c * size, min((c + 1) * size, n)):
            if proj[p, 3] >= 0.0:
                lo, hi = _band_span(proj[p, 1], proj[p, 3], spacing, band_rows, nbands)
                for b in range(lo, hi + 1):
                    entries[cursor[c, b]] = p
                    cursor[c, b] += 1
    return entries


@njit_inline
def _band_span(yp, rp, spacing, band_rows, nbands):
    """First and last row band of the node rows within ``rp`` of ``yp`` (clamped to the map)."""
    inv = 1.0 / spacing
    lo = int(math.floor((yp - rp) * inv - 0.5)) // band_rows
    hi = int(math.floor((yp + rp) * inv - 0.5)) // band_rows
    return min(max(lo, 0), nbands - 1), min(max(hi, 0), nbands - 1)


@njit_parallel
def gather_entries(proj, entries, out):
    """``out[q] = proj[entries[q]]``: each band's particles contiguous in memory."""
    for q in prange(entries.shape[0]):
        p = entries[q]
        for c in range(4):
            out[q, c] = proj[p, c]


@njit_parallel
def depth_buffer(proj_listed, entries, r_z, spacing, band_start, band_rows, z_out, nearest_out):
    """Eqs. (4)-(5): the depth-buffer minimum over every particle's footprint.

    proj_listed : (m, 4) projected particles as listed per band
    (:func:`band_lists`, :func:`gather_entries`); entries : (m,) their particle
    indices; r_z : clip-z radius of Eq. (3); band_start : (nbands + 1,).
    z_out : (ny, nx) float64, filled with +inf by the caller; nearest_out :
    (ny, nx) int64, filled with -1. Each band of rows is written by one
    iteration only and ties go to the smaller particle index, so the result does
    not depend on the thread count.
    """
    ny, nx = z_out.shape
    nbands = band_start.shape[0] - 1
    inv = 1.0 / spacing
    for b in prange(nbands):
        row_lo = b * band_rows
        row_hi = min(row_lo + band_rows, ny)
        for q in range(band_start[b], band_start[b + 1]):
            xp, yp, zp, rp = proj_listed[q, 0], proj_listed[q, 1], proj_listed[q, 2], proj_listed[q, 3]
            j0 = max(int(math.ceil((yp - rp) * inv - 0.5)), row_lo)
            j1 = min(int(math.floor((yp + rp) * inv - 0.5)), row_hi - 1)
            i0 = max(int(math.ceil((xp - rp) * inv - 0.5)), 0)
            i1 = min(int(math.floor((xp + rp) * inv - 0.5)), nx - 1)
            p = entries[q]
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


@njit_parallel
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

    ``seconds`` (dict), when given, receives the time of each step: project,
    sort (particles into row bands), depth (Eqs. 4-5), gather (D).
    """
    clock = [time.perf_counter()]

    def lap(name):
        clock.append(time.perf_counter())
        if seconds is not None:
            seconds[name] = seconds.get(name, 0.0) + clock[-1] - clock[-2]

    proj = project(space, x, radius)
    lap("project")
    nbands = max(1, -(-space.ny // BAND_ROWS))
    start = np.empty(nbands + 1, dtype=np.int64)
    entries = band_lists(proj, space.spacing, BAND_ROWS, nbands, start)
    proj_listed = np.empty((entries.shape[0], 4))
    gather_entries(proj, entries, proj_listed)
    lap("sort")
    r_z = float(radius) * float(np.linalg.norm(space.P[2, :3]))
    Z = np.full((space.ny, space.nx), np.inf)
    nearest = np.full((space.ny, space.nx), -1, dtype=np.int64)
    depth_buffer(proj_listed, entries, r_z, space.spacing, start, BAND_ROWS, Z, nearest)
    lap("depth")
    D = np.empty_like(Z)
    gather_scalar(np.ascontiguousarray(acceleration, dtype=np.float64), nearest, 0.0, D)
    lap("gather")
    return DepthMaps(Z, nearest, D)
