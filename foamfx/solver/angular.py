"""The angular-momentum stage of the FLIP substep (paper §3.2.1, Eqs. 11-13).

Each water particle carries an angular momentum ``L`` (kg m^2/s). Once per
substep the solver hands this stage the velocities before and after the
substep; the stage turns the velocity change into a force on every particle,
sums the torque those forces exert on each particle's neighbourhood (Eq. 11)
and integrates it into ``L`` (Eq. 12). ``omega = L / I`` (Eq. 13) is what
the foam pass reads. With ``source="apic"`` the stage instead reads the spin
of APIC's affine matrix ``C``.

The moment of inertia I (:func:`moment_of_inertia`): ``inertia="scaled"``
(default) is I = k m h^2, with k the torque kernel's own second moment over
h^2, so that a neighbourhood spun up rigidly to Omega reports omega = Omega
at every resolution; ``inertia="paper"`` is the paper's I = k m (k = 1/30,
which carries m^2), whose omega falls as dx^2.

Where it sits in a substep::

    v_before = v.copy()
    ... P2G, body forces, pressure projection, G2P (v, C updated) ...
    stage.step(x, v_before, v, dv_ext, dt, L, C, cells)  # cells: the solver's cell sort
    stage.exchange(x, v, L, dt, planar)  # only with feedback: spin <-> flow, in place
    omega = stage.omega(L, C)           # when writing a cache frame

The exchange runs after the torque, so its own velocity change is never part
of any substep's v_after - v_before and never comes back as torque. With
feedback off (the default) the stage never changes x, v or C.
See docs/angular_momentum.md.
"""

import math
import time

import numpy as np

from foamfx.core.errors import NumericalError, SceneError
from foamfx.kernels import angular as kernels
from foamfx.kernels import angular_grid
from foamfx.scene.model import MIN_INERTIA_FACTOR
from foamfx.core.constants import PAPER_INERTIA_FACTOR

SOURCES = ("torque", "apic")
METHODS = ("grid", "exact")
INERTIA_MODELS = ("scaled", "paper")

#: k of the scaled inertia I = k m h^2 that makes a rigid spin-up to Omega read
#: omega = Omega: the second moment of the normalised torque kernel perpendicular
#: to the spin axis, over h^2 (docs/angular_momentum.md, "Moment of inertia").
#: grid: tents of spacing h/2, s^2/3 per axis -> 2 (h/2)^2 / 3 = h^2/6 in 2D and
#: 3D; exact: (1 - r^2/h^2)^3, <r^2> = 3 h^2/11 in a ball (2/3 of it about an
#: axis) and h^2/5 in a disc (a 2D slab).
SCALED_FACTORS = {("grid", False): 1.0 / 6.0, ("grid", True): 1.0 / 6.0,
                  ("exact", False): 2.0 / 11.0, ("exact", True): 1.0 / 5.0}

#: The paper's k in I = k m (kg m^2 per kg: it carries m^2).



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


def default_inertia_factor(inertia="scaled", method="grid", planar=False):
    """k of :func:`moment_of_inertia` when the scene gives none (dimensionless, or m^2 for "paper")."""
    if inertia == "paper":
        return PAPER_INERTIA_FACTOR
    return SCALED_FACTORS[(method, bool(planar))]


def moment_of_inertia(inertia, inertia_factor, particle_mass, h):
    """Scalar moment of inertia of one water particle, kg m^2 (Eq. 13).

    inertia : "scaled" (I = k m h^2, k dimensionless) or "paper" (I = k m, k in m^2);
    inertia_factor : k; particle_mass : kg; h : torque kernel support, m.
    """
    if inertia == "paper":
        return inertia_factor * particle_mass
    return inertia_factor * particle_mass * h * h


def scene_inertia(section, dx, particle_mass, planar=False):
    """I (kg m^2) of a scene's ``[angular]`` section, the one the stage uses (for seeding omega)."""
    k = section.inertia_factor
    if k is None:
        k = default_inertia_factor(section.inertia, section.method, planar)
    return moment_of_inertia(section.inertia, k, particle_mass, section.support * dx)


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
    inertia : "scaled" (I = k m h^2, default) or "paper" (I = k m, Eq. 13 as printed)
    inertia_factor : float or None -- k; None: :func:`default_inertia_factor`
        (scaled: the kernel's second moment, 1/6 for the grid method; paper: 1/30 m^2)
    damping : float, 1/s -- L relaxes as exp(-damping t) (default 0, the paper)
    feedback : bool -- let the spin act on the water through :meth:`exchange`
        (default False: one-way, the water is unchanged); needs source "torque"
    feedback_rate : float, 1/s -- how fast the exchange turns each pair of
        neighbours toward co-rotation with their spin (default 10)
    planar : bool -- a 2D slab (picks the exact kernel's 2D inertia factor)
    """

    def __init__(self, dx, particle_mass, source="torque", support=2.0, method="grid",
                 inertia="scaled", inertia_factor=None, damping=0.0, feedback=False,
                 feedback_rate=10.0, planar=False):
        self.dx = _number("dx", dx, positive=True)
        self.particle_mass = _number("particle_mass", particle_mass, positive=True)
        if source not in SOURCES:
            raise SceneError(f"angular: source: expected one of {', '.join(SOURCES)}, "
                             f"got {source!r}")
        if method not in METHODS:
            raise SceneError(f"angular: method: expected one of {', '.join(METHODS)}, "
                             f"got {method!r}")
        if inertia not in INERTIA_MODELS:
            raise SceneError(f"angular: inertia: expected one of {', '.join(INERTIA_MODELS)}, "
                             f"got {inertia!r}")
        if not isinstance(feedback, (bool, np.bool_)):
            raise SceneError(f"angular: feedback: expected true or false, got {feedback!r}")
        if feedback and source != "torque":
            raise SceneError("angular: feedback: needs source \"torque\" (with \"apic\" omega is "
                             "the flow's own rotation, there is no spin to exchange)")
        self.source = source
        self.method = method
        self.inertia_model = inertia
        self.planar = bool(planar)
        self.support = _number("support", support, positive=True)
        if inertia_factor is None:
            inertia_factor = default_inertia_factor(inertia, method, self.planar)
        self.inertia_factor = _number("inertia_factor", inertia_factor, positive=True)
        floor = MIN_INERTIA_FACTOR[inertia]
        if self.inertia_factor < floor:
            raise SceneError(f"angular: inertia_factor: must be >= {floor:g} with inertia "
                             f"{inertia!r}, got {self.inertia_factor:g}")
        self.damping = _number("damping", damping, non_negative=True)
        self.feedback = bool(feedback)
        self.feedback_rate = _number("feedback_rate", feedback_rate, non_negative=True)
        #: Seconds per sub-stage of the last :meth:`step` and :meth:`exchange`.
        self.timings = {}
        #: Running totals of what :meth:`exchange` moved (kg m^2/s and J), for budgets.
        self.exchanged = {"orbital": np.zeros(3), "spin": np.zeros(3),
                          "translational_energy": 0.0, "spin_energy": 0.0}
        self._work = {}

    @property
    def h(self):
        """Torque kernel support radius, m."""
        return self.support * self.dx

    @property
    def inertia(self):
        """Scalar moment of inertia of one particle, kg m^2 (Eq. 13, :func:`moment_of_inertia`)."""
        return moment_of_inertia(self.inertia_model, self.inertia_factor, self.particle_mass, self.h)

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

        Source "torque": Eq. (13), omega = L / I (:attr:`inertia`). Source "apic": the axial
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

    def exchange(self, x, v, L, dt, planar=None):
        """With feedback on, let the spin act on the water: v and L change in place.

        Neighbours within h trade angular momentum through equal and opposite
        impulses (:mod:`foamfx.kernels.spin_feedback`): each pair is turned
        toward co-rotation with its particles' mean omega by the fraction
        1 - exp(-feedback_rate dt), shared so no particle takes more than
        that in all. What the flow's orbital angular momentum sum m x x v
        gains, the spins L lose; linear momentum is unchanged; the kinetic
        energy sum (m |v|^2 + |L|^2 / I) / 2 does not grow, for any I and dt.

        x, v : (n, 3) float64, m and m/s (v updated); L : (n, 3) float64 C-contiguous,
        kg m^2/s (updated); dt : s; planar : exchange about z only (a 2D slab;
        default: the stage's ``planar``). Cost: a neighbour search, O(n * neighbours),
        meant for the 2D validation scenes and small shots. Does nothing with
        feedback off.
        """
        if not self.feedback:
            return
        from foamfx.kernels import hashgrid
        from foamfx.kernels.spin_feedback import spin_orbit_exchange, weight_sums

        t0 = time.perf_counter()
        x = _vectors("x", x)
        n = x.shape[0]
        if not (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (n, 3)):
            raise ValueError(f"angular: v must be a ({n}, 3) float64 array")
        if not (isinstance(L, np.ndarray) and L.dtype == np.float64 and L.shape == (n, 3)):
            raise ValueError(f"angular: L must be a ({n}, 3) float64 array")
        planar = self.planar if planar is None else bool(planar)
        grid = hashgrid.build(x, self.h)
        offsets, neighbours = hashgrid.neighbour_pairs(grid, x, self.h)
        wsum = kernels.scratch(self._work, "wsum", (n,))
        weight_sums(x, offsets, neighbours, self.h, wsum)
        dv = kernels.scratch(self._work, "dv", (n, 3))
        dL = kernels.scratch(self._work, "dL", (n, 3))
        gain = 1.0 - math.exp(-self.feedback_rate * float(dt))
        spin_orbit_exchange(x, v, L, self.particle_mass, self.inertia, offsets, neighbours,
                            self.h, gain, wsum, planar, dv, dL)
        done = self.exchanged
        m, inertia = self.particle_mass, self.inertia
        done["orbital"] += m * np.cross(x, dv).sum(axis=0)
        done["spin"] += dL.sum(axis=0)
        # energy changes, formed from the increments (no cancellation of large totals)
        done["translational_energy"] += m * float(np.einsum("ij,ij->", v + 0.5 * dv, dv))
        done["spin_energy"] += float(np.einsum("ij,ij->", L + 0.5 * dL, dL)) / inertia
        v += dv
        L += dL
        bad = n - int((np.isfinite(v).all(axis=1) & np.isfinite(L).all(axis=1)).sum())
        self.timings["feedback"] = time.perf_counter() - t0
        if bad:
            raise NumericalError(f"angular momentum: feedback: {bad} of {n} particles have a "
                                 "non-finite velocity or L after the exchange")

    def __repr__(self):
        return (f"AngularMomentumStage(source={self.source!r}, method={self.method!r}, "
                f"h={self.h:.4g} m, inertia={self.inertia_model!r}, k={self.inertia_factor:.4g}, "
                f"damping={self.damping:g}/s, "
                f"feedback={self.feedback})")
