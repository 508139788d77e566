"""The angular-momentum stage of the FLIP substep (paper §3.2.1, Eqs. 11-13).

Each water particle carries an angular momentum ``L`` (kg m^2/s). Once per
substep the solver hands this stage the velocities before and after the
substep; the stage turns the velocity change into a force on every particle,
sums the torque those forces exert on each particle's neighbourhood (Eq. 11)
and integrates it into ``L`` (Eq. 12). ``omega = L / (k m)`` (Eq. 13) is what
the foam pass reads. With ``source="apic"`` the stage instead reads the spin
of APIC's affine matrix ``C``.

Where it sits in a substep::

    v_before = v.copy()
    ... P2G, body forces, pressure projection, G2P (v, C updated) ...
    dv = stage.feedback_velocity(x, v, L, dt)   # None unless feedback is on
    if dv is not None:
        v += dv                         # omega acts on the water (paper Fig. 5a)
    stage.step(x, v_before, v, dv_ext, dt, L, C, cells)  # cells: the solver's cell sort
    omega = stage.omega(L, C)           # when writing a cache frame

With feedback off (the default) the stage never changes x, v or C.
See docs/angular_momentum.md.
"""

import math
import time

import numpy as np

from foamfx.errors import NumericalError, SceneError
from foamfx.kernels import angular as kernels
from foamfx.kernels import angular_grid

SOURCES = ("torque", "apic")
METHODS = ("grid", "exact")


def _number(name, value, *, positive=False, non_negative=False):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"angular: {name}: expected a number, got {value!r}") from None
    if not math.isfinite(value):
        raise SceneError(f"angular: {name}: must be finite, got {value!r}")
    if positive and not value > 0.0:
        raise SceneError(f"angular: {name}: must be > 0, got {value!r}")
    if non_negative and value < 0.0:
        raise SceneError(f"angular: {name}: must be >= 0, got {value!r}")
    return value


def _affine(C, n):
    """C as a C-contiguous (n, 3, 3) float32 or float64 array (no copy when it is one)."""
    if not (isinstance(C, np.ndarray) and C.dtype in (np.float32, np.float64)):
        C = np.asarray(C, dtype=np.float64)
    C = np.ascontiguousarray(C)
    if C.shape != (n, 3, 3):
        raise ValueError(f"angular: C must have shape ({n}, 3, 3), got {C.shape}")
    return C


def _vectors(name, a, n=None):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or (n is not None and a.shape[0] != n):
        want = "(n, 3)" if n is None else f"({n}, 3)"
        raise ValueError(f"angular: {name} must have shape {want}, got {a.shape}")
    return a


class AngularMomentumStage:
    """Per-particle angular momentum L and angular velocity omega of the water.

    Parameters
    ----------
    dx : float, m -- simulation grid spacing
    particle_mass : float, kg -- mass of one water particle
    source : "torque" (Eqs. 11-12, default) or "apic" (L = I * axial(skew C))
    support : float, cells -- torque kernel support h = support * dx (default 2)
    method : "grid" (product kernel through a lattice of spacing h/2, O(n),
        default) or "exact" (neighbour sum with (1 - r^2/h^2)^3)
    inertia_factor : float -- k in I = k m (default 1/30, the paper; carries m^2)
    damping : float, 1/s -- L relaxes as exp(-damping t) (default 0, the paper)
    feedback : bool -- let omega act on the water through
        :meth:`feedback_velocity` (default False: one-way, the water is unchanged)
    feedback_rate : float, 1/s -- how fast feedback turns the water's relative
        rotation toward omega (default 10)
    """

    def __init__(self, dx, particle_mass, source="torque", support=2.0, method="grid",
                 inertia_factor=1.0 / 30.0, damping=0.0, feedback=False, feedback_rate=10.0):
        self.dx = _number("dx", dx, positive=True)
        self.particle_mass = _number("particle_mass", particle_mass, positive=True)
        if source not in SOURCES:
            raise SceneError(f"angular: source: expected one of {', '.join(SOURCES)}, "
                             f"got {source!r}")
        if method not in METHODS:
            raise SceneError(f"angular: method: expected one of {', '.join(METHODS)}, "
                             f"got {method!r}")
        if not isinstance(feedback, (bool, np.bool_)):
            raise SceneError(f"angular: feedback: expected true or false, got {feedback!r}")
        self.source = source
        self.method = method
        self.support = _number("support", support, positive=True)
        self.inertia_factor = _number("inertia_factor", inertia_factor, positive=True)
        self.damping = _number("damping", damping, non_negative=True)
        self.feedback = bool(feedback)
        self.feedback_rate = _number("feedback_rate", feedback_rate, non_negative=True)
        #: Seconds per sub-stage of the last :meth:`step`.
        self.timings = {}
        self._work = {}

    @property
    def h(self):
        """Torque kernel support radius, m."""
        return self.support * self.dx

    @property
    def inertia(self):
        """Scalar moment of inertia I = k m of one particle, kg m^2 (Eq. 13)."""
        return self.inertia_factor * self.particle_mass

    def step(self, x, v_before, v_after, dv_ext, dt, L, C=None, cells=None):
        """Advance L over one substep of ``dt`` seconds, in place.

        x : (n, 3) float64, m, positions the forces act at (end of substep);
        v_before, v_after : (n, 3) float64, m/s, velocity at the start / end;
        dv_ext : (n, 3), (1, 3) or (3,) float64, m/s, the part of the velocity
        change due to body forces (gravity dt, force fields), excluded from f;
        dt : s; L : (n, 3) float64, kg m^2/s, updated in place;
        C : (n, 3, 3) float32 or float64, 1/s, APIC affine matrices (read by source
        "apic" only);
        cells : optional :class:`foamfx.kernels.angular_grid.CellSort` the particles
        are sorted by (the solver's grid); the grid method then skips its own
        sort when the lattice is that grid (support 2), which is most of its cost.
        """
        t0 = time.perf_counter()
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise NumericalError(f"angular momentum: substep dt must be > 0, got {dt}")
        if not (isinstance(L, np.ndarray) and L.dtype == np.float64 and L.ndim == 2
                and L.shape[1] == 3 and L.flags.c_contiguous):
            raise ValueError("angular: L must be a C-contiguous (n, 3) float64 array")
        n = L.shape[0]
        self.timings = {}
        if self.source == "apic":
            if C is None:
                raise ValueError("angular: source 'apic' needs the affine matrices C")
            kernels.omega_from_affine(_affine(C, n), L)
            L *= self.inertia
            bad = n - int(np.isfinite(L).all(axis=1).sum())
            self.timings["apic"] = time.perf_counter() - t0
        else:
            bad = self._torque_step(x, v_before, v_after, dv_ext, dt, L, n, cells)
        self.timings["total"] = time.perf_counter() - t0
        if bad:
            raise NumericalError(
                f"angular momentum: {bad} of {n} particles have a non-finite L after the "
                f"substep (dt={dt:g} s, source {self.source}); a velocity, force or C "
                "upstream is NaN or Inf")

    def _torque_step(self, x, v_before, v_after, dv_ext, dt, L, n, cells):
        x = _vectors("x", x, n)
        v_before = _vectors("v_before", v_before, n)
        v_after = _vectors("v_after", v_after, n)
        dv_ext = np.ascontiguousarray(dv_ext, dtype=np.float64)
        if dv_ext.shape == (3,):
            dv_ext = dv_ext.reshape(1, 3)
        if dv_ext.shape not in ((1, 3), (n, 3)):
            raise ValueError(f"angular: dv_ext must have shape (3,), (1, 3) or ({n}, 3), "
                             f"got {dv_ext.shape}")
        timings = self.timings
        t0 = time.perf_counter()
        if self.method == "grid":
            # particles in the solver's cell order: force and L updates fused into the two passes
            bad = angular_grid.integrate_presorted(x, v_before, v_after, dv_ext, self.particle_mass,
                                                   dt, self.h, self.damping, cells, L,
                                                   work=self._work, timings=timings)
            if bad is not None:
                timings["torque"] = time.perf_counter() - t0
                return bad
        force = kernels.scratch(self._work, "force", (n, 3))
        kernels.substep_force(v_before, v_after, dv_ext, self.particle_mass, dt, force)
        t1 = time.perf_counter()
        tau = kernels.scratch(self._work, "tau", (n, 3))
        if self.method == "grid":
            angular_grid.torque_grid(x, force, self.h, out=tau, work=self._work, timings=timings)
        else:
            kernels.torque_exact(x, force, self.h, out=tau)
        t2 = time.perf_counter()
        bad = kernels.integrate(L, tau, dt, self.damping)
        t3 = time.perf_counter()
        timings["force"] = t1 - t0
        timings["torque"] = t2 - t1
        timings["integrate"] = t3 - t2
        return bad

    def omega(self, L, C=None, out=None):
        """Angular velocity, (n, 3) float64, rad/s.

        Source "torque": Eq. (13), omega = L / (k m). Source "apic": the axial
        vector of skew(C) when C is given (else L / I, which equals it after
        :meth:`step`).
        """
        L = _vectors("L", L)
        out = np.empty_like(L) if out is None else out
        if self.source == "apic" and C is not None:
            kernels.omega_from_affine(_affine(C, L.shape[0]), out)
        else:
            kernels.angular_velocity(L, self.inertia, out)
        return out

    def feedback_velocity(self, x, v, L, dt):
        """With feedback on, the velocity change (n, 3) m/s that lets omega act on the water.

        Each particle's motion about its neighbours (within h) is turned toward
        the neighbours' own angular velocity (Eqs. 14-15 applied water to
        water, :mod:`foamfx.kernels.spin_feedback`) at ``feedback_rate`` 1/s:
        the fraction 1 - exp(-rate dt) of the mismatch is removed per substep.
        Cost: a neighbour search, O(n * neighbours); meant for the 2D
        validation scenes and small shots. Returns None with feedback off.
        """
        if not self.feedback:
            return None
        from foamfx.kernels import hashgrid
        from foamfx.kernels.spin_feedback import relative_spin_correction

        x = _vectors("x", x)
        omega = self.omega(L)
        grid = hashgrid.build(x, self.h)
        offsets, neighbours = hashgrid.neighbour_pairs(grid, x, self.h)
        dv = np.empty_like(x)
        gain = 1.0 - math.exp(-self.feedback_rate * float(dt))
        relative_spin_correction(x, _vectors("v", v), omega, offsets, neighbours, self.h, gain, dv)
        return dv

    def __repr__(self):
        return (f"AngularMomentumStage(source={self.source!r}, method={self.method!r}, "
                f"h={self.h:.4g} m, k={self.inertia_factor:.4g}, damping={self.damping:g}/s, "
                f"feedback={self.feedback})")
