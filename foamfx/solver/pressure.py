"""Pressure projection of the FLIP water solver (orchestration of foamfx.kernels.pressure*).

:class:`PressureSolver` makes the face velocities discrete-divergence-free in
every FLUID cell, with Neumann walls/solids and a ghost-fluid free surface
(``p = 0`` at the ``phi = 0`` crossing). :meth:`PressureSolver.solve_potential`
solves the same system again for another right-hand side (the density
projection of the volume correction). See docs/pressure.md.
"""

import time
from dataclasses import dataclass

import numpy as np

from foamfx.core.errors import NumericalError
from foamfx.kernels import pressure as kp
from foamfx.kernels.particles import count_nonfinite
from foamfx.kernels import pressure_pcg as pcg
from foamfx.kernels.multigrid import Hierarchy

PRECONDITIONERS = ("mg", "mic0", "jacobi")
#: MIC(0) modification weight and pivot safety (Bridson's values).
MIC_TUNING = 0.97
MIC_SAFETY = 0.25
#: Smallest ghost-fluid fraction; caps the surface diagonal at 1/THETA_MIN.
THETA_MIN = 1e-2
#: P2G weight sum of a face in water at rest density (8 particles per cell).
REST_FACE_WEIGHT = 8.0
#: Face density floor of face_density = "particles", in P2G weight (rho / 16): a face
#: one particle barely reaches would otherwise take an unbounded pressure impulse.
FACE_WEIGHT_MIN = 0.5


@dataclass
class PressureStats:
    """What one projection did.

    iterations : PCG iterations run (0 when the warm start already met the tolerance).
    residual : final max|r| / max|b| (0 when b == 0).
    pressure : (nx, ny, nz) float64, Pa, view of the solver's pressure (0 outside FLUID);
        overwritten by the next call, copy it to keep it.
    converged : False when max_iterations was hit (or CG broke down) first.
    fluid_cells : number of unknowns.
    singular_regions : FLUID regions without any AIR face (pressure mean fixed to 0).
    setup_seconds, solve_seconds, update_seconds : wall time of system build, PCG, face update.
    """

    iterations: int
    residual: float
    pressure: np.ndarray
    converged: bool = True
    fluid_cells: int = 0
    singular_regions: int = 0
    setup_seconds: float = 0.0
    solve_seconds: float = 0.0
    update_seconds: float = 0.0

    @property
    def seconds(self):
        return self.setup_seconds + self.solve_seconds + self.update_seconds


class _Compact:
    """Per-unknown work arrays, grown (by 25 %) only when the fluid cell count exceeds them."""

    def __init__(self):
        self.capacity = 0

    def ensure(self, n):
        if n <= self.capacity:
            return
        cap = max(int(1.25 * n), 1024)
        self.cells = np.empty(cap, dtype=np.int32)
        self.nbr = np.empty((cap, 6), dtype=np.int32)
        self.has_air = np.empty(cap, dtype=np.uint8)
        self.label = np.empty(cap, dtype=np.int32)
        for name in ("diag", "precon", "b", "x", "r", "z", "s", "a_s"):
            setattr(self, name, np.empty(cap, dtype=np.float64))
        self.coef = None  # (cap, 6) face coefficients, only for face-weighted solves
        self.capacity = cap

    def view(self, name, n):
        if name == "coef" and self.coef is None:
            self.coef = np.empty((self.capacity, 6), dtype=np.float64)
        return getattr(self, name)[:n]


class PressureSolver:
    """Ghost-fluid pressure projection with multigrid-, MIC(0)- or Jacobi-preconditioned CG.

    grid : foamfx.core.grid.MacGrid. tolerance : stop when max|r| <= tolerance * max|b|.
    max_iterations : PCG iteration cap (the result is still applied, converged=False).
    preconditioner : "mg" (default: a geometric multigrid V-cycle, iterations nearly
    independent of the grid size, fastest measured from 64^3), "mic0" or "jacobi".
    theta_min : smallest ghost-fluid surface fraction (default 0.01).
    """

    def __init__(self, grid, tolerance=1e-6, max_iterations=500, preconditioner="mg",
                 theta_min=THETA_MIN):
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"pressure: preconditioner must be one of {PRECONDITIONERS}, "
                             f"got {preconditioner!r}")
        self.grid = grid
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.preconditioner = preconditioner
        self.theta_min = float(theta_min)
        self._pressure = np.zeros(grid.shape, dtype=np.float64)
        self._potential = np.zeros(grid.shape, dtype=np.float64)
        self._system = (0, None, None, 0, None, None)
        self._fluid_index = np.empty(grid.shape, dtype=np.int32)
        self._offsets = np.empty(grid.nx + 1, dtype=np.int64)
        self._work = _Compact()
        self._betas = None
        self._weighted = False
        self._multigrid = Hierarchy(grid.shape) if preconditioner == "mg" else None

    def reset(self):
        """Forget the warm start (next solve starts from p = 0)."""
        self._pressure[...] = 0.0

    @property
    def warm_start(self):
        """The last solve's pressure (Pa), the next solve's first guess; checkpointed."""
        return self._pressure

    @warm_start.setter
    def warm_start(self, pressure):
        self._pressure[...] = pressure

    def project(self, u, v, w, cell_type, phi, dt, density=1000.0, outflow=None, face_weights=None):
        """Make u, v, w (in place) divergence-free in every FLUID cell; returns PressureStats.

        u, v, w : face velocities, m/s, shapes grid.u_shape / v_shape / w_shape, float64.
        cell_type : (nx, ny, nz) int8 (AIR / FLUID / SOLID). phi : (nx, ny, nz) float64, m,
        liquid level set (ghost-fluid surface position). dt : s. density : kg/m^3.
        outflow : optional (nx, ny, nz) float64, m/s: the net outflow (sum over the six
        faces of u_out - u_in) each FLUID cell gets instead of 0, a volume source.
        face_weights : optional (u, v, w)-shaped float64 P2G weight sums: each face then
        has the density of the particles on it, rho * weight / 8, floored at
        rho * FACE_WEIGHT_MIN / 8 (``solver.pressure.face_density = "particles"``), and
        the pressure force on the particles' mass adds no momentum or angular momentum
        inside the water (docs/pressure.md, "Face density"). Jacobi-preconditioned.
        The system stays set up for :meth:`solve_potential` until the next call (which
        also reads ``cell_type`` and ``phi`` again: leave them unchanged until then).
        """
        t0 = time.perf_counter()
        g = self.grid
        self._check_inputs(u, v, w, cell_type, phi, dt, density)
        for name, a in (("u", u), ("v", v), ("w", w)):
            bad = count_nonfinite(a)
            if bad:
                raise NumericalError(f"pressure: {name}: {bad} NaN/Inf in velocity before projection")

        n = int(kp.fluid_offsets(cell_type, self._offsets))
        if n == 0:
            self._pressure[...] = 0.0
            self._system = (0, None, None, 0, cell_type, phi)
            return PressureStats(0, 0.0, self._pressure, True, 0, 0, time.perf_counter() - t0)
        work = self._work
        work.ensure(n)
        cells, nbr, has_air = work.view("cells", n), work.view("nbr", n), work.view("has_air", n)
        diag, precon, b, x = (work.view(k, n) for k in ("diag", "precon", "b", "x"))
        kp.index_fluid_cells(cell_type, self._offsets, self._fluid_index, cells)
        kp.build_fluid_system(cell_type, phi, self._fluid_index, cells, self.theta_min,
                              nbr, diag, has_air)
        coef = betas = None
        if face_weights is not None:
            betas = self._face_betas(face_weights)
            coef = work.view("coef", n)
            kp.weighted_coefficients(cell_type, phi, cells, self.theta_min, *betas, coef, diag)
        label = work.view("label", n)
        singular = kp.label_components(nbr, has_air, label)
        n_singular = int(singular.sum())

        kp.divergence_rhs(u, v, w, cells, density * g.dx / dt, b)
        if outflow is not None:
            kp.add_cell_source(outflow, cells, density * g.dx / dt, b)
        if n_singular:
            kp.remove_singular_mean(label, singular, b)
        kp.gather_cells(self._pressure, cells, x)
        if self.preconditioner == "mic0" and coef is None:
            pcg.mic0_factor(nbr, diag, MIC_TUNING, MIC_SAFETY, precon)
        else:  # Jacobi, and multigrid's fine-level smoother: 1 / diag
            np.divide(1.0, diag, out=precon, where=diag > 0.0)
            precon[diag <= 0.0] = 0.0
            if self._multigrid is not None and coef is None:
                self._multigrid.setup(cell_type)
        t1 = time.perf_counter()

        self._system = (n, label, singular, n_singular, cell_type, phi)
        self._weighted = coef is not None
        iterations, residual, converged = self._pcg(n, nbr, diag, precon, b, x, self.tolerance,
                                                    self.max_iterations, coef)
        if n_singular:
            kp.remove_singular_mean(label, singular, x)
        if count_nonfinite(x):
            raise NumericalError("pressure: NaN/Inf in pressure after the solve")
        t2 = time.perf_counter()

        self._pressure[...] = 0.0
        kp.scatter_cells(x, cells, self._pressure)
        kp.apply_pressure_gradient(self._pressure, cell_type, phi, self.theta_min,
                                   dt / (density * g.dx), u, v, w, betas)
        t3 = time.perf_counter()
        return PressureStats(iterations, residual, self._pressure, converged, n, n_singular,
                             t1 - t0, t2 - t1, t3 - t2)

    def solve_potential(self, rhs, tolerance, max_iterations):
        """Solve the last projection's system once more, for ``rhs``; returns PressureStats.

        rhs : (nx, ny, nz) float64, read in the FLUID cells (dimensionless here: the
        density projection's deviation). The matrix, surface fractions and MIC(0)
        factor of the last :meth:`project` are reused, so this costs only the CG
        iterations. The solve starts from 0. The result (``stats.pressure``, a view of
        the solver's potential array, 0 outside FLUID) satisfies A psi = rhs;
        :meth:`potential_gradient` turns it into face values.
        """
        t0 = time.perf_counter()
        n, label, singular, n_singular, cell_type, phi = self._system
        if self._weighted:
            raise ValueError("pressure: solve_potential reuses the uniform-density system; the last "
                             "projection had face weights")
        if n == 0:
            self._potential[...] = 0.0
            return PressureStats(0, 0.0, self._potential, True, 0, 0)
        work = self._work
        cells, nbr, diag, precon = (work.view(k, n) for k in ("cells", "nbr", "diag", "precon"))
        b, x = work.view("b", n), work.view("x", n)
        kp.gather_cells(rhs, cells, b)
        if n_singular:
            kp.remove_singular_mean(label, singular, b)
        x[:] = 0.0  # a warm start from the last substep's psi saves nothing: each correction is new
        self._potential[...] = 0.0
        t1 = time.perf_counter()
        iterations, residual, converged = self._pcg(n, nbr, diag, precon, b, x, tolerance, max_iterations)
        if n_singular:
            kp.remove_singular_mean(label, singular, x)
        if count_nonfinite(x):
            raise NumericalError("pressure: NaN/Inf in the density potential after the solve")
        kp.scatter_cells(x, cells, self._potential)
        t2 = time.perf_counter()
        return PressureStats(iterations, residual, self._potential, converged, n, n_singular,
                             t1 - t0, t2 - t1, 0.0)

    def potential_gradient(self, scale, u, v, w):
        """Set faces to ``-scale * grad psi`` of the last :meth:`solve_potential` (ghost-fluid
        surface), 0 on every other face; u, v, w face-shaped float64, written."""
        _, _, _, _, cell_type, phi = self._system
        for face in (u, v, w):
            face[...] = 0.0
        if cell_type is None:  # nothing projected yet
            return
        kp.apply_pressure_gradient(self._potential, cell_type, phi, self.theta_min, scale, u, v, w)

    def _face_betas(self, weights):
        """rho / rho_f per face (three face-shaped arrays, reused) from P2G's weight sums."""
        if self._betas is None:
            self._betas = [np.empty(a.shape) for a in weights]
        for den, out in zip(weights, self._betas):
            kp.face_beta(den, REST_FACE_WEIGHT, FACE_WEIGHT_MIN, out)
        return self._betas

    def _pcg(self, n, nbr, diag, precon, b, x, tolerance, max_iterations, coef=None):
        """Preconditioned CG on A x = b from the warm start x; returns (iterations, rel. residual, converged).

        With ``coef`` (n, 6) the off-diagonals are -coef (face-weighted system, Jacobi
        preconditioner in ``precon``), else -1."""
        work = self._work
        r, z, s, a_s = (work.view(k, n) for k in ("r", "z", "s", "a_s"))
        bmax = kp.max_abs(b)
        if bmax == 0.0:
            x[:] = 0.0
            return 0, 0.0, True
        target = tolerance * bmax
        if coef is None:
            rmax = pcg.residual(nbr, diag, x, b, r)
        else:
            rmax = pcg.weighted_residual(nbr, coef, diag, x, b, r)
        if rmax <= target:
            return 0, rmax / bmax, True
        mic = self.preconditioner == "mic0" and coef is None
        mg = self._multigrid is not None and coef is None
        if mg:
            cells = work.view("cells", n)

            def multigrid_dot():  # z = V-cycle(r) (a_s is free here: scratch); returns z . r
                self._multigrid.apply(nbr, diag, precon, cells, self._offsets, r, z, a_s)
                return pcg.dot(z, r)

            sigma = multigrid_dot()
        elif mic:
            sigma = pcg.mic0_apply_dot(nbr, precon, r, z)
        else:
            sigma = pcg.jacobi_apply_dot(precon, r, z)
        s[:] = z
        for it in range(1, max_iterations + 1):
            if coef is None:
                s_as = pcg.matvec_dot(nbr, diag, s, a_s)
            else:
                s_as = pcg.weighted_matvec_dot(nbr, coef, diag, s, a_s)
            if not s_as > 0.0:  # breakdown (s in the null space, or NaN)
                return it - 1, rmax / bmax, False
            alpha = sigma / s_as
            if mg:
                rmax = pcg.residual_update(alpha, a_s, r)
            elif mic:
                rmax = pcg.mic0_forward_update(nbr, precon, alpha, a_s, r, z)
            else:
                rmax, sigma_new = pcg.jacobi_update(precon, alpha, a_s, r, z)
            if rmax <= target:
                pcg.axpy(alpha, s, x)
                return it, rmax / bmax, True
            if mg:
                sigma_new = multigrid_dot()
            elif mic:
                sigma_new = pcg.mic0_backward_dot(nbr, precon, r, z)
            pcg.step_and_update_search(alpha, sigma_new / sigma, z, s, x)
            sigma = sigma_new
        return max_iterations, rmax / bmax, False

    def _check_inputs(self, u, v, w, cell_type, phi, dt, density):
        g = self.grid
        expect = (("u", u, g.u_shape, np.float64), ("v", v, g.v_shape, np.float64),
                  ("w", w, g.w_shape, np.float64), ("cell_type", cell_type, g.shape, np.int8),
                  ("phi", phi, g.shape, np.float64))
        for name, a, shape, dtype in expect:
            if a.shape != tuple(shape) or a.dtype != dtype or not a.flags.c_contiguous:
                raise ValueError(f"pressure: {name} must be C-contiguous {np.dtype(dtype).name} "
                                 f"{tuple(shape)}, got {a.dtype} {a.shape}")
        if not (dt > 0.0 and density > 0.0):
            raise ValueError(f"pressure: dt and density must be > 0, got {dt}, {density}")
