"""The FLIP/APIC water solver: a substep made of named stages.

``FlipSolver.advance_frame()`` runs CFL-sized substeps; each substep is::

    emit          emitters add water and drive the water inside them
    sort          counting-sort particles by cell (x slowest) for race-free P2G
    p2g           particles -> MAC faces (APIC affine or plain)
    classify      liquid level set from particles; fluid / air / solid cells
    forces        gravity and force fields on faces; solid face velocities
    pressure      ghost-fluid PCG projection
    extrapolate   velocities into air and solids
    g2p           faces -> particles: FLIP/PIC blend, affine matrices, d
    angular       torque, angular momentum, omega (paper Eqs. 11-13), optional
                  spin-flow exchange (feedback)
    advect        RK2 through the grid velocity, push out of solids, clamp

Each stage is a call into a numba kernel module; this file only orders them and
keeps the per-stage timings the benchmark and the progress bar report.
"""

import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from foamfx.errors import NumericalError
from foamfx.grid import SOLID, MacGrid
from foamfx.kernels import forces as force_kernels
from foamfx.kernels import particles as pk
from foamfx.kernels import transfer
from foamfx.kernels.angular_grid import CellSort
from foamfx.kernels.extrapolate import extrapolate_velocity, valid_faces
from foamfx.kernels.hashgrid import counting_sort
from foamfx.kernels.levelset import classify_cells, particle_levelset_sorted
from foamfx.solver.emitters import EmitterSet, seed_fluid_blocks
from foamfx.fields import ForceField
from foamfx.solids.geometry import build_colliders
from foamfx.solver.pressure import PressureSolver
from foamfx.solver.state import Particles
from foamfx.solver.timestep import substep_count


def make_grid(domain):
    """MAC grid of a scene's ``[domain]``: ``resolution`` cells along the longest side."""
    size = np.asarray(domain.size, dtype=np.float64)
    longest = size[:2].max() if domain.dim == 2 else size.max()
    dx = float(longest / domain.resolution)
    shape = [max(1, int(round(s / dx))) for s in size]
    if domain.dim == 2:
        shape[2] = 1
    return MacGrid(tuple(shape), dx, tuple(float(o) for o in domain.origin))


@dataclass
class SubstepStats:
    dt: float
    pressure_iterations: int
    pressure_residual: float
    seconds: dict = field(default_factory=dict)


class FlipSolver:
    """Water simulation state plus the stages that advance it."""

    def __init__(self, scene):
        m = scene.model
        self.scene = scene
        self.params = m.solver
        self.grid = grid = make_grid(m.domain)
        self.planar = grid.is_2d
        self.fps = m.scene.fps
        self.particle_volume = grid.cell_volume / 8.0  # 2 x 2 x 2 seeds per cell
        self.particle_mass = m.solver.density * self.particle_volume
        self.particle_radius = 0.25 * grid.dx  # half the spacing of 2x2x2 seeding
        # Union-of-spheres radius: half a cell diagonal, so every cell holding a
        # particle is liquid and no air pocket opens inside the water.
        self.levelset_radius = 0.5 * math.sqrt(3.0) * grid.dx
        self.forces = ForceField(m.solver.gravity, m.forces, self.planar)
        self.colliders = build_colliders(scene, grid)
        self.emitters = EmitterSet(m.emitters, grid, self.colliders, self.fps, m.scene.frames[0],
                                   self.particle_radius, m.solver.seed_jitter)
        self.pressure = PressureSolver(grid, tolerance=m.solver.pressure.tolerance,
                                       max_iterations=m.solver.pressure.max_iterations,
                                       preconditioner=m.solver.pressure.preconditioner)
        a = m.angular
        self.angular = None
        if a.enabled:
            from foamfx.solver.angular import AngularMomentumStage

            self.angular = AngularMomentumStage(grid.dx, self.particle_mass, source=a.source,
                                                support=a.support, method=a.method, inertia=a.inertia,
                                                inertia_factor=a.inertia_factor, damping=a.damping,
                                                feedback=a.feedback, feedback_rate=a.feedback_rate,
                                                planar=self.planar)
        self.affine = m.solver.transfer == "apic"
        self.track_affine = self.affine or (a.enabled and a.source == "apic")
        # flip_ratio blends FLIP's incremental update into either transfer:
        # apic + 0 is pure APIC, flip + 0 is plain PIC.
        self.flip_ratio = m.solver.flip_ratio
        self.particles = Particles.empty()
        self.time = 0.0
        self.next_id = 0
        self.rng = np.random.default_rng(m.scene.seed)
        self._allocate_grid()

    # -- set-up -----------------------------------------------------------------------------------

    def _allocate_grid(self):
        g = self.grid
        self.faces = [np.zeros(s) for s in (g.u_shape, g.v_shape, g.w_shape)]
        # the pre-force velocities are only needed for FLIP's increment
        self.faces_old = ([np.zeros(s) for s in (g.u_shape, g.v_shape, g.w_shape)] if self.flip_ratio > 0
                          else self.faces)
        # P2G weights and solid face velocities are never needed at the same time
        self.face_den = [np.zeros(s) for s in (g.u_shape, g.v_shape, g.w_shape)]
        self.solid_faces = self.face_den
        self.valid = [np.zeros(s, dtype=np.uint8) for s in (g.u_shape, g.v_shape, g.w_shape)]
        self.phi = np.zeros(g.shape)
        self.solid_phi = np.full(g.shape, np.inf)
        self.cell_type = np.zeros(g.shape, dtype=np.int8)
        self.cell_start = np.zeros(g.nx * g.ny * g.nz + 1, dtype=np.int64)
        self._unused_affine = np.zeros((1, 3, 3), dtype=np.float32)
        self._spare = None  # velocity rows g2p writes into when the angular stage keeps the old ones

    def initialize(self):
        """Seed the scene's fluid blocks at t = 0."""
        from foamfx.solver.angular import scene_inertia

        new = seed_fluid_blocks(self.scene.model.fluids, self.grid, self.colliders, self.rng,
                                self.particle_radius, self.next_id,
                                inertia=scene_inertia(self.scene.model.angular, self.grid.dx,
                                                      self.particle_mass, self.planar),
                                jitter=self.params.seed_jitter)
        self.next_id += len(new)
        self.particles.append(new)
        self._sort()

    # -- one frame --------------------------------------------------------------------------------

    def substeps_for_next_frame(self):
        frame_dt = 1.0 / self.fps
        return substep_count(pk.max_speed(self.particles.v), self.grid.dx, frame_dt, self.params.cfl,
                             self.params.min_substeps, self.params.max_substeps,
                             self.forces.gravity_magnitude)

    def advance_frame(self):
        """Advance by one frame (1 / fps seconds); returns the list of SubstepStats."""
        n = self.substeps_for_next_frame()
        frame_dt = 1.0 / self.fps
        t_end = self.time + frame_dt
        stats = []
        for s in range(n):
            dt = frame_dt / n if s < n - 1 else t_end - self.time
            stats.append(self.substep(dt))
        return stats

    # -- one substep ------------------------------------------------------------------------------

    @contextmanager
    def _stage(self, name, seconds):
        t0 = time.perf_counter()
        yield
        seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - t0

    def substep(self, dt):
        sec = {}
        t = self.time
        g = self.grid
        p = self.particles
        with self._stage("sort", sec):
            self._sort()
        with self._stage("emit", sec):
            added = self.emitters.emit(t, p, self.cell_start, self.rng, self.next_id)
            if added:
                self.next_id += added
                self._sort()
            p = self.particles
        with self._stage("p2g", sec):
            self._transfer_to_grid()
        with self._stage("classify", sec):
            particle_levelset_sorted(p.x, self.cell_start, self.levelset_radius, g.origin_array, g.dx,
                                     self.phi)
            self.colliders.cell_phi(t + dt, out=self.solid_phi)
            classify_cells(self.phi, self.solid_phi, self.cell_type)
        with self._stage("forces", sec):
            if self.flip_ratio > 0.0:
                for cur, old in zip(self.faces, self.faces_old):
                    old[...] = cur
            rows = self.forces.tornado_rows(t)
            for axis, face in enumerate(self.faces):
                if not (self.planar and axis == 2):
                    force_kernels.apply_body_forces(face, axis, self.forces.gravity, rows, g.origin_array,
                                                    g.dx, dt)
            self._enforce_solids(t + dt)
        with self._stage("pressure", sec):
            pstats = self.pressure.project(*self.faces, self.cell_type, self.phi, dt,
                                           density=self.params.density)
        with self._stage("extrapolate", sec):
            layers = int(math.ceil(self.params.cfl)) + 2
            for axis, face in enumerate(self.faces):
                valid_faces(self.cell_type, axis, self.valid[axis])
                extrapolate_velocity(face, self.valid[axis], layers)
            # the solid face velocities of the forces stage still hold: re-impose them only
            self._enforce_solids(t + dt, refresh=False)
        with self._stage("g2p", sec):
            # a dropped C is a read-only view; g2p then writes nothing to its stand-in
            affine_out = self._unused_affine if p.affine_dropped else p.C
            v_before = p.v
            if self.angular is not None:  # the stage needs both: write the new v elsewhere
                p.v = self._spare_velocity(len(p))
            transfer.g2p(p.x, *self.faces, *self.faces_old, g.origin_array, g.dx, dt, self.flip_ratio,
                         self.track_affine, self.planar, v_before, p.v, affine_out, p.d)
            self._check_finite("g2p", "velocity", p.v)
        with self._stage("angular", sec):
            if self.angular is not None:
                if rows.shape[0]:  # force fields vary in space: per particle
                    dv_ext = np.empty_like(p.v)
                    force_kernels.body_force_velocity_change(p.x, self.forces.gravity, rows, dt,
                                                             self.planar, dv_ext)
                else:  # gravity alone is one vector
                    dv_ext = self.forces.gravity * dt
                # p.x is still in this substep's cell order: the grid method reuses it
                cells = CellSort(self.cell_start, g.origin_array, g.dx, g.shape)
                self.angular.step(p.x, v_before, p.v, dv_ext, dt, p.L, p.C, cells)
                # spin and flow trade angular momentum (off by default); after the torque,
                # so this velocity change is in no substep's force
                self.angular.exchange(p.x, p.v, p.L, dt, self.planar)
                self._spare = v_before  # next substep's g2p output: no fresh pages to fault in
                del dv_ext
            del v_before
        with self._stage("advect", sec):
            self._advect(dt, t + dt)
            self._check_finite("advect", "position", p.x)
        self.time = t + dt
        return SubstepStats(dt, int(pstats.iterations), float(pstats.residual), sec)

    # -- stage helpers ----------------------------------------------------------------------------

    def resort(self):
        """Re-sort particles by cell (after restoring or editing particles)."""
        self._sort()

    def _sort(self):
        g = self.grid
        p = self.particles
        if not self.track_affine and not p.affine_dropped and len(p):
            p.drop_affine()  # nothing reads C: do not store or permute it
        keys = np.empty(len(p), dtype=np.int64)
        pk.cell_index(p.x, g.origin_array, g.dx, g.nx, g.ny, g.nz, keys)
        order = np.empty(len(p), dtype=np.int64)
        counting_sort(keys, g.nx * g.ny * g.nz, self.cell_start, order)
        p.reorder(order)

    def _slab_start(self):
        g = self.grid
        cells_per_slab = 2 * g.ny * g.nz
        nslabs = (g.nx + 1) // 2
        idx = np.minimum(np.arange(nslabs + 1) * cells_per_slab, g.nx * g.ny * g.nz)
        return self.cell_start[idx].copy()

    def _transfer_to_grid(self):
        g = self.grid
        p = self.particles
        for num, den in zip(self.faces, self.face_den):
            num[...] = 0.0
            den[...] = 0.0
        slabs = self._slab_start()
        for colour in (0, 1):
            transfer.p2g(p.x, p.v, p.C, slabs, colour, self.affine, g.origin_array, g.dx,
                         self.faces[0], self.face_den[0], self.faces[1], self.face_den[1],
                         self.faces[2], self.face_den[2])
        for num, den, valid in zip(self.faces, self.face_den, self.valid):
            transfer.normalise_faces(num, den, num)
            # faces no particle reached get their neighbours' velocity, so the
            # liquid's rim does not start the step at rest (free fall stays free)
            np.greater(den, 0.0, out=valid, casting="unsafe")
            extrapolate_velocity(num, valid, 2)
        if self.planar:
            self.faces[2][...] = 0.0

    def _spare_velocity(self, n):
        """An (n, 3) float64 array g2p can write the new velocities into."""
        spare = self._spare
        if spare is None or spare.shape[0] != n:
            spare = np.empty((n, 3))
        self._spare = None
        return spare

    def _enforce_solids(self, t, refresh=True):
        """Set faces touching solid cells to the solids' velocity at ``t`` (computed when ``refresh``)."""
        if refresh:
            self.colliders.face_velocities(t, self.solid_phi, *self.solid_faces)
        for axis, face in enumerate(self.faces):
            force_kernels.enforce_solid_faces(face, axis, self.cell_type, self.solid_faces[axis], SOLID)

    def _advect(self, dt, t_new):
        g = self.grid
        p = self.particles
        transfer.advect_particles(p.x, *self.faces, g.origin_array, g.dx, dt,
                                  self.params.advection == "rk2", self.planar)
        if self.params.separation:
            self._separate_clumps()
        if len(self.colliders):
            self.colliders.push_out(p.x, p.v, self.particle_radius, t_new, 2 if self.planar else 3)
        margin = np.full(3, self.particle_radius)
        lower = g.origin_array + margin
        upper = g.upper - margin
        if self.planar:
            lower[2] = upper[2] = g.mid_plane_z()
        pk.reflect_into_box(p.x, p.v, lower, upper)

    def _separate_clumps(self):
        """Spread particles packed above twice the nominal 8 per cell (positions only).

        Uses this substep's cell sort: clumps sit in slow water, so the cells
        found before advection still hold each clumped particle's neighbours,
        and no second sort is paid for.
        """
        g = self.grid
        p = self.particles
        shift = np.empty_like(p.x)
        pk.separate_clumps(p.x, self.cell_start, g.nx, g.ny, g.nz, 16, 0.5 * g.dx, shift)
        if self.planar:
            shift[:, 2] = 0.0
        p.x += shift

    def _check_finite(self, stage, name, array):
        bad = pk.count_nonfinite(array)
        if bad:
            raise NumericalError(f"solver: {stage}: {bad} NaN/Inf values in particle {name} at "
                                 f"t = {self.time:.4f} s; lower solver.cfl or raise max_substeps")

    # -- outputs ----------------------------------------------------------------------------------

    def omega(self):
        p = self.particles
        if self.angular is None:
            return np.zeros_like(p.L)
        return self.angular.omega(p.L, p.C)

    def frame_arrays(self):
        """The cache attributes of the current state (cast to float32 by the writer)."""
        p = self.particles
        return {"id": p.id, "position": p.x, "velocity": p.v, "omega": self.omega(),
                "angular_momentum": p.L, "acceleration": p.d}
