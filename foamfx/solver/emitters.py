"""Initial water (``[[fluids]]``) and sources (``[[emitters]]``).

An emitter is a volume that, on its frame range, refills every cell inside it
holding fewer than half the nominal 8 particles, and drives the water inside it
at its velocity. With a motion the volume moves and its velocity turns with it
(the paper's rotating emitter, Fig. 10).
"""

import numpy as np

from foamfx.core.errors import SceneError
from foamfx.world.colliders import Collider
from foamfx.world.geometry import make_body, make_shape
from foamfx.solver.seeding import cell_centers, cells_in_box, flat_index, samples_in_cells
from foamfx.solver.state import Particles

#: Cells seeded per batch when filling the initial water (8 samples each).
SEED_CHUNK_CELLS = 1 << 14


def _world_bounds(volume, t):
    """Axis-aligned box (lower, upper) enclosing a Collider-wrapped volume at time t."""
    center, radius, _ = np.split(volume.bound_row(t), [3, 4])
    return center - radius[0], center + radius[0]


def _new_particles(x, v, first_id, L=None):
    n = x.shape[0]
    p = Particles.empty(n)
    p.x[...] = x
    p.v[...] = v
    p.id[...] = np.arange(first_id, first_id + n, dtype=np.int64)
    if L is not None:
        p.L[...] = L
    return p


def _keep_clear_of_solids(points, colliders, radius, t=0.0):
    if len(colliders) == 0:
        return np.ones(points.shape[0], dtype=bool)
    return colliders.phi(points, t) > radius


def seed_fluid_blocks(blocks, grid, colliders, rng, radius, first_id, inertia, jitter, where="scene"):
    """Particles filling each ``[[fluids]]`` volume at t = 0 (outside solids).

    Cells are seeded in chunks so the temporaries stay small next to the
    particles themselves (a 128^3 dam break seeds 4 M particles). A block's
    ``omega`` sets L = inertia * omega (inertia: kg m^2, the angular stage's I).
    A block that seeds no particle at all (outside the domain, thinner than
    the seeding lattice, or entirely inside solids) is a SceneError naming
    ``where`` (the scene file) and the block's key.
    """
    out = Particles.empty()
    for i, block in enumerate(blocks):
        key = f"fluids.{i}.volume"
        volume = Collider(make_shape(block.volume, None, grid.dx, key=key))
        cells = cells_in_box(*_world_bounds(volume, 0.0), grid)
        chunks, inside = [], 0
        for start in range(0, cells.shape[0], SEED_CHUNK_CELLS):
            x = samples_in_cells(cells[start:start + SEED_CHUNK_CELLS], grid, rng, jitter)
            in_volume = volume.phi(x, 0.0) < 0.0
            inside += int(in_volume.sum())
            chunks.append(x[in_volume & _keep_clear_of_solids(x, colliders, radius)])
        del cells
        x = np.concatenate(chunks) if chunks else np.zeros((0, 3))
        del chunks
        if inside == 0:
            raise SceneError(f"{where}: {key}: holds no water: it lies outside the domain or is thinner "
                             f"than the seeding spacing dx/2 = {0.5 * grid.dx:g} m")
        if x.shape[0] == 0:
            raise SceneError(f"{where}: {key}: holds no water: it lies entirely inside the colliders")
        p = _new_particles(x, 0.0, first_id + len(out))
        center = np.asarray(block.volume.center)
        p.v[...] = np.asarray(block.velocity)
        if any(block.angular_velocity):
            p.v += np.cross(np.asarray(block.angular_velocity), p.x - center)
        if grid.is_2d:
            p.v[:, 2] = 0.0
        if block.omega is not None:
            p.L[...] = inertia * np.asarray(block.omega, dtype=np.float64)
        out.append(p)
    return out


class EmitterSet:
    """The scene's emitters; ``emit`` is called once per substep after the cell sort."""

    def __init__(self, emitters, grid, colliders, fps, frame_start, radius, jitter, scene=None):
        """``scene`` (a LoadedScene) resolves USD volumes' files and names the scene in their errors."""
        self.models = list(emitters)
        self.volumes = [Collider(*make_body(e.volume, e.motion, scene, grid.dx, key=f"emitters.{i}.volume",
                                            motion_key=f"emitters.{i}.motion"))
                        for i, e in enumerate(self.models)]
        self.grid = grid
        self.colliders = colliders
        self.fps = fps
        self.frame_start = frame_start
        self.radius = radius
        self.jitter = jitter

    def __len__(self):
        return len(self.models)

    def check(self, where="scene"):
        """SceneError if a still emitter covers no cell centre of the domain (it could never emit)."""
        for i, volume in enumerate(self.volumes):
            if volume.is_kinematic:
                continue  # it may move (or deform) into the domain
            cells = cells_in_box(*_world_bounds(volume, 0.0), self.grid)
            if not (volume.phi(cell_centers(cells, self.grid), 0.0) < 0.0).any():
                raise SceneError(f"{where}: emitters.{i}.volume: covers no cell centre of the domain: it lies "
                                 f"outside the domain or is smaller than a cell (dx = {self.grid.dx:g} m)")

    def frame_at(self, t):
        return self.frame_start + int(np.floor(t * self.fps + 1e-9))

    def _velocity(self, i, points, t):
        model, volume = self.models[i], self.volumes[i]
        v = np.broadcast_to(np.asarray(model.velocity, dtype=np.float64), points.shape).copy()
        if volume.motion is not None:
            v = v @ volume.motion.rotation_at(t).T + volume.motion.velocity(points, t)
        if self.grid.is_2d:
            v[:, 2] = 0.0
        return v

    def emit(self, t, particles, cell_start, rng, next_id):
        """Refill and drive the active emitters at time ``t``; returns the number added.

        ``particles`` must be sorted by cell with ``cell_start`` matching; new
        particles are appended (the caller re-sorts).
        """
        frame = self.frame_at(t)
        added = 0
        for i, model in enumerate(self.models):
            if not (model.frames[0] <= frame <= model.frames[1]):
                continue
            volume = self.volumes[i]
            cells = cells_in_box(*_world_bounds(volume, t), self.grid)
            if cells.shape[0] == 0:
                continue
            cells = cells[volume.phi(cell_centers(cells, self.grid), t) < 0.0]
            flat = flat_index(cells, self.grid)
            counts = cell_start[flat + 1] - cell_start[flat]
            # drive the water already inside the volume
            members = np.repeat(cell_start[flat], counts) + (
                np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
            if members.size:
                inside = members[volume.phi(particles.x[members], t) < 0.0]
                particles.v[inside] = self._velocity(i, particles.x[inside], t)
                if not particles.affine_dropped:
                    particles.C[inside] = 0.0
            # refill cells that ran dry
            x = samples_in_cells(cells[counts < 4], self.grid, rng, self.jitter)
            x = x[(volume.phi(x, t) < 0.0) & _keep_clear_of_solids(x, self.colliders, self.radius, t)]
            if x.shape[0]:
                particles.append(_new_particles(x, self._velocity(i, x, t), next_id + added))
                added += x.shape[0]
        return added
