"""The FLIP/APIC water solver: a substep made of named stages.

``FlipSolver.advance_frame()`` runs CFL-sized substeps; each substep is::

    emit          emitters add water and drive the water inside them
    sort          counting-sort particles by cell (x slowest) for race-free P2G
    p2g           particles -> MAC faces (APIC affine or plain)
    classify      liquid level set from particles; fluid / air / solid cells
    forces        gravity and force fields on faces; solid face velocities
    pressure      ghost-fluid PCG projection
    density       (volume correction) particle density from P2G's weights, a second
                  solve on the pressure system; its gradient joins the advection
    extrapolate   velocities into air and solids
    g2p           faces -> particles: FLIP/PIC blend, affine matrices
    angular       torque, angular momentum, omega (paper Eqs. 11-13), optional
                  spin-flow exchange (feedback)
    advect        RK2 through the grid velocity (or Euler, or each particle by its own
                  velocity), push out of solids, clamp

Each stage is a call into a numba kernel module; this file only orders them and
keeps the per-stage timings the benchmark and the progress bar report. After
the frame's last substep every particle's acceleration over the whole frame,
d = |v(t_f) - v(t_f-1)| / frame dt, is what the cache stores for the foam pass.
"""

import math
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from foamfx.core.errors import NumericalError
from foamfx.core.grid import SOLID, MacGrid
from foamfx.kernels import forces as force_kernels
from foamfx.kernels import particles as pk
from foamfx.kernels import pressure_density as kpd
from foamfx.kernels import apic as transfer
from foamfx.kernels import p2g as p2g_kernels
from foamfx.kernels.angular_grid import CellSort
from foamfx.kernels.extrapolate import extrapolate_velocity, valid_faces
from foamfx.kernels.hashgrid import counting_sort
from foamfx.kernels.levelset import classify_cells, particle_levelset_sorted
from foamfx.solver.emitters import EmitterSet, seed_fluid_blocks
from foamfx.world.fields import ForceField
from foamfx.world.geometry import build_colliders
from foamfx.solver.pressure import PressureSolver
from foamfx.solver.state import Particles
from foamfx.solver.timestep import cells_per_substep, substeps_needed
from foamfx.core.constants import PARTICLES_PER_CELL


#: Cells this close (Chebyshev distance, cells) to an AIR cell are left to the pressure solve:
#: their density estimate reaches past the surface (kernels/pressure_density.py).
DENSITY_SURFACE_REACH = 2
#: Largest density deviation corrected in one substep.
DENSITY_LIMIT = 1.0
#: The density solve's PCG budget: at most this many iterations per substep (or until the
#: relative residual is 1e-4). Each substep corrects what the last one left, so a partial solve
#: keeps the volume as well as a converged one (3, 6 and 12-19 iterations all held the dam break
#: within 0.5 %) at a fraction of the cost; 8 also keeps the stirred tank's sideways angular
#: momentum below 0.3 % of its spin (3 let it reach 0.8 %).
DENSITY_TOLERANCE = 1e-4
DENSITY_MAX_ITERATIONS = 8
#: A cell holding more particles than this (twice the nominal 8) is spread apart after advection.
CLUMP_THRESHOLD = 16
#: Share of the density deviation the "divergence" correction removes per substep.
DIVERGENCE_RATE = 1.0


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
    """One substep: dt (s), the PCG's iterations, final relative residual and whether it
    met its tolerance, and seconds per stage."""

    dt: float
    pressure_iterations: int
    pressure_residual: float
    seconds: dict = field(default_factory=dict)
    pressure_converged: bool = True


@dataclass
class FrameStats:
    """One frame: its substeps, and what the CFL bound asked for.

    max_speed : m/s, the fastest particle at the start of the frame (the
    substep count is sized on it); substeps_needed : substeps the CFL bound
    asks for; max_substeps : the cap. Iterates (and ``len``) over the
    :class:`SubstepStats`.
    """

    substeps: list
    max_speed: float
    substeps_needed: int
    max_substeps: int
    cells_per_substep: float  # cells the fastest particle may cross per substep (<= cfl unless capped)

    def __iter__(self):
        return iter(self.substeps)

    def __len__(self):
        return len(self.substeps)

    @property
    def substeps_capped(self):
        """True when the frame needed more substeps than ``max_substeps`` allows."""
        return self.substeps_needed > self.max_substeps

    @property
    def pressure_unconverged(self):
        """Substeps whose pressure solve stopped at its iteration cap."""
        return sum(1 for s in self.substeps if not s.pressure_converged)


class FlipSolver:
    """Water simulation state plus the stages that advance it."""

    def __init__(self, scene):
        m = scene.model
        self.scene = scene
        self.params = m.solver
        self.grid = grid = make_grid(m.domain)
        self.planar = grid.is_2d
        self.fps = m.scene.fps
        self.particle_volume = grid.cell_volume / PARTICLES_PER_CELL  # 2 x 2 x 2 seeds per cell
        self.particle_mass = m.solver.density * self.particle_volume
        self.particle_radius = 0.25 * grid.dx  # half the spacing of 2x2x2 seeding
        # Union-of-spheres radius: half a cell diagonal, so every cell holding a
        # particle is liquid and no air pocket opens inside the water.
        self.levelset_radius = 0.5 * math.sqrt(3.0) * grid.dx
        self.forces = ForceField(m.solver.gravity, m.forces, self.planar)
        self.colliders = build_colliders(scene, grid)
        self.emitters = EmitterSet(m.emitters, grid, self.colliders, self.fps, m.scene.frames[0],
                                   self.particle_radius, m.solver.seed_jitter, scene=scene)
        self.pressure = PressureSolver(grid, tolerance=m.solver.pressure.tolerance,
                                       max_iterations=m.solver.pressure.max_iterations,
                                       preconditioner=m.solver.pressure.preconditioner)
        self.volume_correction = m.solver.volume_correction
        # the projection weights each face by the particles on it (P2G's weight sums)
        self.mass_weighted = m.solver.pressure.face_density == "particles"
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
        # P2G weights and solid face velocities are never needed at the same time,
        # unless the projection reads the weights
        self.face_den = [np.zeros(s) for s in (g.u_shape, g.v_shape, g.w_shape)]
        self.solid_faces = ([np.zeros(s) for s in (g.u_shape, g.v_shape, g.w_shape)] if self.mass_weighted
                            else self.face_den)
        self.valid = [np.zeros(s, dtype=np.uint8) for s in (g.u_shape, g.v_shape, g.w_shape)]
        self.phi = np.zeros(g.shape)
        self.solid_phi = np.full(g.shape, np.inf)
        self.cell_type = np.zeros(g.shape, dtype=np.int8)
        self.cell_start = np.zeros(g.nx * g.ny * g.nz + 1, dtype=np.int64)
        self._unused_affine = np.zeros((1, 3, 3), dtype=np.float32)
        # particle density - 1 per cell, the volume correction's input
        self.density_deviation = None
        if self.volume_correction != "none":
            self.density_deviation = np.zeros(g.shape)
            self._near_air = (np.zeros(g.shape, dtype=np.uint8), np.zeros(g.shape, dtype=np.uint8))
        self._spare = None  # velocity rows g2p writes into when the angular stage keeps the old ones
        self._density_shift = False  # particle advection: face_den holds this substep's density displacement

    def initialize(self):
        """Seed the scene's fluid blocks at t = 0."""
        from foamfx.solver.angular import scene_inertia

        where = getattr(self.scene, "label", "scene")
        self.emitters.check(where)
        new = seed_fluid_blocks(self.scene.model.fluids, self.grid, self.colliders, self.rng,
                                self.particle_radius, self.next_id,
                                inertia=scene_inertia(self.scene.model.angular, self.grid.dx,
                                                      self.particle_mass, self.planar),
                                jitter=self.params.seed_jitter, where=where)
        self.next_id += len(new)
        new.v_frame[...] = new.v
        self.particles.append(new)
        self._sort()

    # -- one frame --------------------------------------------------------------------------------

    def advance_frame(self):
        """Advance by one frame (1 / fps seconds) in CFL-sized substeps; returns FrameStats.

        Substeps are clamped to [min_substeps, max_substeps]; a capped frame
        runs anyway (the caller reports it: ``FrameStats.substeps_capped``).
        """
        p = self.params
        frame_dt = 1.0 / self.fps
        speed = pk.max_speed(self.particles.v)
        g = self.forces.gravity_magnitude
        needed = substeps_needed(speed, self.grid.dx, frame_dt, p.cfl, g)
        n = min(max(needed, p.min_substeps), p.max_substeps)
        t_end = self.time + frame_dt
        self._start_frame()
        stats = []
        for s in range(n):
            dt = frame_dt / n if s < n - 1 else t_end - self.time
            stats.append(self.substep(dt))
        self._finish_frame(frame_dt)
        return FrameStats(stats, speed, needed, p.max_substeps,
                          cells_per_substep(speed, self.grid.dx, frame_dt, n, g))

    def _start_frame(self):
        """Remember every particle's velocity: the frame's acceleration is measured from it."""
        p = self.particles
        p.v_frame[...] = p.v

    def _finish_frame(self, frame_dt):
        """d = |v(t_f) - v(t_f-1)| / frame_dt, after every stage of every substep (paper §3.1.1)."""
        p = self.particles
        pk.frame_acceleration(p.v, p.v_frame, frame_dt, p.d)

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
                p.v_frame[-added:] = p.v[-added:]  # born mid-frame: accelerates from its emission velocity
                self._sort()
            p = self.particles
        with self._stage("p2g", sec):
            self._transfer_to_grid()
        with self._stage("classify", sec):
            particle_levelset_sorted(p.x, self.cell_start, self.levelset_radius, g.origin_array, g.dx,
                                     self.phi)
            self.colliders.cell_phi(t + dt, out=self.solid_phi)
            classify_cells(self.phi, self.solid_phi, self.cell_type)
        if self.density_deviation is not None:
            with self._stage("density", sec):  # reads P2G's weight sums before forces reuse them
                scratch, surface = self._near_air
                kpd.near_air(self.cell_type, DENSITY_SURFACE_REACH, scratch, surface)
                kpd.density_deviation(*self.face_den, self.cell_type, surface, DENSITY_LIMIT,
                                      self.density_deviation)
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
            outflow = None
            if self.volume_correction == "divergence":  # restore the density within this substep
                outflow = self.density_deviation * (DIVERGENCE_RATE * g.dx / dt)
            pstats = self.pressure.project(*self.faces, self.cell_type, self.phi, dt,
                                           density=self.params.density, outflow=outflow,
                                           face_weights=self.face_den if self.mass_weighted else None)
        if self.volume_correction == "density":
            with self._stage("density", sec):
                self.density_stats = dstats = self.pressure.solve_potential(
                    self.density_deviation, DENSITY_TOLERANCE, DENSITY_MAX_ITERATIONS)
                # using up the budget is the plan (the next substep goes on); a CG breakdown is not
                if not dstats.converged and dstats.iterations < DENSITY_MAX_ITERATIONS:
                    warnings.warn(f"solver: density projection broke down after {dstats.iterations} "
                                  f"iterations at t = {t:.4f} s (residual {dstats.residual:.2e}); "
                                  f"its partial correction is applied", RuntimeWarning, stacklevel=2)
        with self._stage("extrapolate", sec):
            layers = int(math.ceil(self.params.cfl)) + 2
            for axis, face in enumerate(self.faces):
                valid_faces(self.cell_type, axis, self.valid[axis])
                if self.mass_weighted:  # a face holding particle mass keeps its own velocity
                    self.valid[axis] |= self.face_den[axis] > 0.0
                extrapolate_velocity(face, self.valid[axis], layers)
            # the solid face velocities of the forces stage still hold: re-impose them only
            self._enforce_solids(t + dt, refresh=False)
        with self._stage("g2p", sec):
            # a dropped C is a read-only view; g2p then writes nothing to its stand-in
            affine_out = self._unused_affine if p.affine_dropped else p.C
            v_before = p.v
            if self.angular is not None:  # the stage needs both: write the new v elsewhere
                p.v = self._spare_velocity(len(p))
            transfer.g2p(p.x, *self.faces, *self.faces_old, g.origin_array, g.dx, self.flip_ratio,
                         self.track_affine, self.planar, v_before, p.v, affine_out)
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
        if self.volume_correction == "density":
            self._correct_density(dt, sec)
        with self._stage("advect", sec):
            self._advect(dt, t + dt)
            self._check_finite("advect", "position", p.x)
        self.time = t + dt
        return SubstepStats(dt, int(pstats.iterations), float(pstats.residual), sec, bool(pstats.converged))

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
        del keys  # 8 B per particle less while the arrays are permuted below
        # the angular stage's spare velocity rows (free until g2p) take the permuted x, v, L
        # in turn: those rows are written into pages already mapped, not fresh ones. Without
        # them one fresh (n, 3) array takes that part and the last old one is let go: the
        # same peak as permuting each into a fresh array, a third of the fresh pages
        kept = self._spare is not None and self._spare.shape == p.v.shape
        spare = self._spare if kept else np.empty_like(p.v)
        left = p.reorder(order, spare)
        if kept:
            self._spare = left

    def _transfer_to_grid(self):
        g = self.grid
        p = self.particles
        # runs of face x-planes holding equal shares of the particles, one per thread;
        # p2g overwrites every face
        bounds = p2g_kernels.plane_blocks(self.cell_start, g.ny * g.nz, g.nx + 1)
        p2g_kernels.p2g(p.x, p.v, p.C, self.cell_start, bounds, self.affine, g.origin_array, g.dx,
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

    def _correct_density(self, dt, seconds):
        """Add the density projection's displacement -dx grad psi to this substep's advection.

        psi solves A psi = rho - 1 on this substep's pressure system (fluid cells,
        ghost-fluid surface where psi = 0, closed walls), so the displacement's net
        outflow from each cell is (rho - 1) dx^3: packed water spreads, rarefied
        water is filled in, and the free surface moves to where the volume says.
        Added to the advection faces as displacement / dt, it moves the particles
        in the advection pass they make anyway; their velocities (and d) are untouched.
        """
        g = self.grid
        with self._stage("density", seconds):
            disp = self.face_den  # free again: the solid face velocities were last needed in "extrapolate"
            self.pressure.potential_gradient(g.dx, *disp)
            for axis, (face, shift) in enumerate(zip(self.faces, disp)):
                if self.planar and axis == 2:
                    continue
                valid_faces(self.cell_type, axis, self.valid[axis])
                extrapolate_velocity(shift, self.valid[axis], 1)
                if self.params.advection != "particle":
                    kpd.add_scaled(shift, 1.0 / dt, face)
            # particle advection does not read the faces: it moves by ``disp`` itself
            self._density_shift = self.params.advection == "particle"

    def _advect(self, dt, t_new):
        g = self.grid
        p = self.particles
        if self.params.advection == "particle":
            if self._density_shift:  # the volume correction's displacement, sampled where the particle is
                transfer.advect_particles(p.x, *self.face_den, g.origin_array, g.dx, 1.0, False,
                                          self.planar)
                self._density_shift = False
            transfer.advect_with_velocity(p.x, p.v, dt, self.planar)
        else:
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
        and no second sort is paid for. Only the overfull cells' particles get a
        shift row (usually none, then nothing runs).
        """
        g = self.grid
        p = self.particles
        counts = np.diff(self.cell_start)
        cells = np.flatnonzero(counts > CLUMP_THRESHOLD).astype(np.int64)
        if cells.size == 0:
            return
        offsets = np.zeros(cells.size + 1, dtype=np.int64)
        np.cumsum(counts[cells], out=offsets[1:])
        shift = np.empty((offsets[-1], 3))
        pk.clump_shifts(p.x, self.cell_start, cells, offsets, g.nx, g.ny, g.nz, 0.5 * g.dx, shift)
        pk.apply_clump_shifts(p.x, self.cell_start, cells, shift, self.planar)

    def _check_finite(self, stage, name, array):
        bad = pk.count_nonfinite(array)
        if bad:
            raise NumericalError(f"solver: {stage}: {bad} NaN/Inf values in particle {name} at "
                                 f"t = {self.time:.4f} s; lower solver.cfl or raise max_substeps")

    # -- outputs ----------------------------------------------------------------------------------

    def omega(self, out=None):
        """Angular velocity (n, 3), rad/s, into ``out`` (float64 or float32) when given."""
        p = self.particles
        if self.angular is None:
            if out is None:
                return np.zeros_like(p.L)
            out[...] = 0.0
            return out
        return self.angular.omega(p.L, p.C, out=out)

    def frame_arrays(self, omega_out=None, acceleration_vector_out=None):
        """The cache attributes of the current state (cast to float32 by the writer);
        omega and the acceleration vector are computed into ``omega_out`` and
        ``acceleration_vector_out`` ((n, 3) float64 or float32) when given."""
        p = self.particles
        accel = acceleration_vector_out
        if accel is None:
            accel = np.empty_like(p.v)
        pk.frame_acceleration_vector(p.v, p.v_frame, self.fps, accel)
        return {"id": p.id, "position": p.x, "velocity": p.v, "omega": self.omega(omega_out),
                "angular_momentum": p.L, "acceleration": p.d, "acceleration_vector": accel}
