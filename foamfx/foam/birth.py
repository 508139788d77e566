"""Foam birth (paper §3.1): one water frame in, new foam particles out.

:class:`Birth` runs, for one :class:`foamfx.foam.water.WaterFrame`::

    depth maps     Z, D (Eqs. 1-5)                        projection.py
    curvature      flow Eq. (9), F                         curvature.py
    regions        C (Eq. 6), C* (Eq. 10), triangles       regions.py
    back to 3D     Eqs. (7)-(8)                            regions.py
    emission       Weber-number counts, samples, ids      emission.py

It reads nothing but the frame it is given (and the thresholds it was built
with), never the solver. ``Birth.emit(water, ctx, rng, next_id, frame)`` is
the foam run loop's birth stage; :meth:`Birth.maps` gives the maps alone (the
``--maps`` diagnostics and the automatic thresholds use it).
"""

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from foamfx.core.errors import FoamfxError
from foamfx.core.paths import check_readable
from foamfx.foam import curvature, emission, projection, regions
from foamfx.foam.motion import foam_inertia
from foamfx.scene.foam import REFERENCE_ROWS
from foamfx.foam.projection import ProjectiveSpace
from foamfx.foam.state import FoamParticles


@dataclass
class BirthMaps:
    """Every map of one frame, (ny, nx), row 0 at the bottom of the picture.

    Z : clip depth (inf = background); distance : m, Z as distance in front of
    the camera; smoothed : m, distance after the curvature flow; F : 1/m mean
    curvature (crests > 0); D : m/s^2; nearest : int64 particle index (-1 none);
    labels : int8 regions.OUTSIDE / SURFACE / WAVE; gamma (m/s^2), beta (1/m):
    the thresholds the labels were made with.
    """

    space: ProjectiveSpace
    Z: np.ndarray
    distance: np.ndarray
    smoothed: np.ndarray
    F: np.ndarray
    D: np.ndarray
    nearest: np.ndarray
    labels: np.ndarray
    gamma: float
    beta: float

    @property
    def water(self):
        return self.nearest >= 0

    @property
    def C(self):
        return self.labels != regions.OUTSIDE

    @property
    def C_star(self):
        return self.labels == regions.IN_C_STAR


#: Most foam particles one frame may give birth to: each costs ~300 B over the pass and the
#: per-frame work; a whole production shot holds a few million at once.
MAX_BIRTHS_PER_FRAME = 5_000_000
#: Most pixels a mask image may have (a 8192 x 8192 PNG): resampled to at most 16384^2 nodes anyway.
MASK_MAX_PIXELS = 8192 * 8192
def depth_jump(birth, particle_radius, rows):
    """m: the depth step between neighbouring nodes that is an edge, for ``rows`` node rows.

    ``depth_jump`` water radii per 1/300 of the picture height: a slope in
    picture units, so the same surfaces count as edges at any node count (a
    fixed step per node would cut four times the slopes at half the node count).
    """
    return float(birth.depth_jump) * float(particle_radius) * REFERENCE_ROWS / float(rows)


def load_mask(path, nodes, where="mask"):
    """(ny, nx) float64 in 0..1 from a PNG (grey value, white = 1), resampled to the nodes.

    Row 0 of the result is the *bottom* of the picture (node rows count up).
    The file must be a regular file (foamfx.core.paths.check_readable: no FIFO,
    no link loop) of at most :data:`MASK_MAX_PIXELS`, checked from its header
    before the pixels are decoded.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    check_readable(path, key=where, missing="mask file not found")
    try:
        with Image.open(path) as img:
            if img.width * img.height > MASK_MAX_PIXELS:
                raise FoamfxError(f"{where}: {path}: {img.width} x {img.height} pixels, more than a mask may "
                                  f"have ({MASK_MAX_PIXELS:,})")
            img.load()
            grey = img.convert("L").resize((int(nodes[0]), int(nodes[1])), Image.BILINEAR)
    except Image.DecompressionBombError as e:  # a header claiming more pixels than PIL's own bound
        raise FoamfxError(f"{where}: {path}: more pixels than a mask may have ({str(e).splitlines()[0]})") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise FoamfxError(f"{where}: {path}: not a readable image ({str(e).splitlines()[0]})") from None
    return np.ascontiguousarray(np.asarray(grey, dtype=np.float64)[::-1] / 255.0)


class Birth:
    """The birth stage for one foam pass.

    ctx : :class:`foamfx.foam.context.FoamContext`; density : kg/m^3 of the
    water (for the Weber number); gamma, beta : the thresholds (default: the
    ``[foam.birth]`` values; the automatic mode passes its own); mask :
    (ny, nx) emission scale or None; keep_maps : keep the last frame's
    :class:`BirthMaps` in ``last_maps``.
    """

    def __init__(self, ctx, density=1000.0, gamma=None, beta=None, mask=None, keep_maps=False):
        self.params = ctx.params.birth
        self.nodes = tuple(ctx.params.nodes)
        self.spacing = ctx.params.spacing
        self.density = float(density)
        self.gamma = float(self.params.gamma if gamma is None else gamma)
        self.beta = float(self.params.beta if beta is None else beta)
        if mask is not None and mask.shape != (self.nodes[1], self.nodes[0]):
            raise ValueError(f"mask: shape {mask.shape}, expected {(self.nodes[1], self.nodes[0])}")
        self.mask = mask
        self.keep_maps = keep_maps
        self.last_maps: Optional[BirthMaps] = None

    def space(self, ctx, frame):
        """The projective space of ``frame`` (the camera may be keyframed)."""
        return ProjectiveSpace.from_camera(ctx.camera.at_frame(frame), self.nodes, self.spacing)

    def maps(self, water, ctx, seconds=None):
        """:class:`BirthMaps` of one water frame; ``seconds`` (dict) receives stage timings."""
        seconds = {} if seconds is None else seconds
        space = self.space(ctx, water.frame)
        radius = self.params.splat_radius * ctx.particle_radius
        depth = projection.depth_maps(space, water.x, water.acceleration, radius, seconds)
        t1 = time.perf_counter()
        distance = space.distance(depth.Z)
        jump = depth_jump(self.params, ctx.particle_radius, space.ny)
        iterations, tau = curvature.flow_schedule(self.params.curvature_smoothing * space.ny,
                                                  self.params.curvature_step)
        smoothed, F = curvature.curvature_flow(distance, space, iterations, tau, jump)
        t2 = time.perf_counter()
        labels = regions.region_labels(depth.D, F, self.gamma, self.beta)
        seconds["curvature"] = seconds.get("curvature", 0.0) + t2 - t1
        return BirthMaps(space, depth.Z, distance, smoothed, F, depth.D, depth.nearest, labels, self.gamma,
                         self.beta)

    def emit(self, water, ctx, rng, next_id, frame):
        """(born FoamParticles, stats dict): the foam born in ``water`` at ``frame``, ids from ``next_id``."""
        seconds = {}
        maps = self.maps(water, ctx, seconds)
        t0 = time.perf_counter()
        joins = regions.saddle_centres(maps.labels, maps.D, maps.F, self.gamma, self.beta)
        parts, stats = [], {"water_nodes": int(maps.water.sum()), "C_nodes": int(maps.C.sum()),
                            "C_star_nodes": int(maps.C_star.sum()), "gamma": self.gamma, "beta": self.beta}
        for label, kind in ((regions.IN_C_STAR, "wave"), (regions.IN_C, "surface")):  # C*, C minus C*
            t1 = time.perf_counter()
            tri_xy, tri_node = regions.triangulate(maps.labels == label, joins[label])
            seconds["triangulate"] = seconds.get("triangulate", 0.0) + time.perf_counter() - t1
            born = self._emit_triangles(maps, water, ctx, tri_xy, tri_node, kind, rng,
                                        next_id + sum(len(p) for p in parts), frame)
            stats[f"triangles_{kind}"] = int(len(tri_xy))
            stats[f"born_{kind}"] = len(born)
            parts.append(born)
        born = parts[0]
        born.append(parts[1])
        born.L[...] = foam_inertia(ctx) * born.omega  # L = I_f omega from birth on, as motion keeps it
        seconds["emission"] = time.perf_counter() - t0 - seconds["triangulate"]
        stats["born"] = len(born)
        stats["seconds"] = seconds
        if self.keep_maps:
            self.last_maps = maps
        return born, stats

    def _emit_triangles(self, maps, water, ctx, tri_xy, tri_node, kind, rng, next_id, frame):
        p = self.params
        space = maps.space
        if len(tri_xy) == 0:
            return FoamParticles.empty()
        particle = maps.nearest.reshape(-1)[tri_node]  # (T, 3) water particle seen by each vertex
        xp, yp = space.node_pixels(tri_xy[..., 0], tri_xy[..., 1])
        zp = maps.Z.reshape(-1)[tri_node]
        vertices = regions.unproject(space.Q, space.width, space.height, xp, yp, zp)
        vertex_v = water.v[particle]
        speed2 = np.einsum("tvk,tvk->t", vertex_v, vertex_v) / 3.0
        phi = emission.clamp_potential(emission.weber_number(speed2, self.density, p.weber_length,
                                                             p.surface_tension), p.weber_min, p.weber_max)
        footprint = space.node_scale * maps.distance.reshape(-1)[tri_node].mean(axis=1)  # m per node
        area = regions.triangle_areas(tri_xy) * footprint ** 2
        expected = p.rate * phi * area * ctx.frame_dt
        if self.mask is not None:
            expected *= self.mask.reshape(-1)[tri_node].mean(axis=1)
        total = float(expected.sum())
        if not total <= MAX_BIRTHS_PER_FRAME:  # bound before the particles are drawn and allocated
            raise FoamfxError(f"foam.birth.rate: {p.rate:g} would give birth to {total:.3g} foam particles in one "
                              f"frame (more than {MAX_BIRTHS_PER_FRAME:,}); lower foam.birth.rate")
        # a triangle across a depth jump (a silhouette over water behind it) would put foam in the air
        # between the two surfaces: its vertices' depths may differ by no more than an edge of the flow
        distance = maps.distance.reshape(-1)[tri_node]
        across = distance.max(axis=1) - distance.min(axis=1) > depth_jump(p, ctx.particle_radius, space.ny)
        expected[across] = 0.0
        counts = emission.stochastic_round(expected, rng)
        lifespan = (ctx.params.dissolution.lifespan_min, ctx.params.dissolution.lifespan_max)
        criterion = "wave" if kind == "wave" else "acceleration"
        return emission.births(vertices, vertex_v, water.omega[particle], phi, counts, criterion, rng, next_id,
                               frame, lifespan, ctx.params.motion.fast_speed)
