"""Paper Fig. 5: a spinning 2D blob with and without angular momentum.

1 000 particles in a 2D normal distribution, no gravity, initial velocity
v = (x0 - x_p) x omega0 with omega0 = (0, 0, 10) rad/s, i.e. a rigid rotation
about the centre of mass x0, and every particle's initial omega = omega0. Two
runs of the same FLIP solver: with the particles' spin acting on the water
(``angular.feedback = true``, paper Fig. 5a) and without it (the angular stage
off, the plain particle fluid of Fig. 5b). The metric ("retained") is the
water's angular momentum about its centre of mass -- the orbital part
sum m (x - x_cm) x v plus APIC's sub-cell part, together the particles'
angular momentum under APIC (Jiang et al. 2015) -- normalised by its initial
value; the orbital part alone (the paper's literal metric) is ``orbital``.
With feedback the run also records the spin sum L_p, the kinetic energy
(translational, and with the spin's |L|^2 / 2I) and what the exchange moved
between spin and flow.

The experiment uses foamfx's default inertia, I = k m h^2 (``inertia =
"scaled"``), and reports a third run with the paper's I = k m, k = 1/30 m^2
(``inertia = "paper"``). The paper's value gives every particle, 3 cm apart,
the moment of inertia of a 0.29 m ball (I = 2/5 m r^2): the blob's spin then
holds 1.2 times its orbital angular momentum, and the share of it the
exchange hands to the flow in 2 s depends on the resolution (8.6, 3.5 and
1.7 % at dx = 5, 3.3 and 2.5 cm; the flow gains 10, 4 and 2 % of L0). With the
scaled inertia the spin holds 6.0, 2.7 and 1.5 % of L0 and the exchange
passes the same share of it, 64, 58 and 53 %, at every resolution
(docs/angular_momentum.md, "Fig. 5").

The solver set-up is part of the experiment, chosen by measurement so that
the solver itself keeps the blob's angular momentum and the feedback can be
judged (docs/angular_momentum.md, "Fig. 5: where the solver's angular
momentum went"): APIC transfers (P2G and G2P move no angular momentum; a
FLIP 0.95 blend lost 5 % in 2 s, plain PIC 54 %), each particle advected by
its own velocity (``advection = "particle"``; RK2 through the grid velocity
lost 11-23 %) and a projection whose faces have the density of the particles
on them (``pressure.face_density = "particles"``; the blob is a Gaussian
cloud of 0-20 particles per cell, and a uniform-density projection added
3-11 % of spurious torque). The particles start with C = grad v of the rigid
rotation, so APIC's sub-cell angular momentum is counted from t = 0. With
it the solver alone keeps orbital + sub-cell angular momentum within 1 % from
dx = 3.3 cm (RESOLUTION) on, 2 % at 5 cm; the run without feedback then keeps
its rotation (the decay of the paper's Fig. 5b is what a FLIP / RK2 solver loses).

Assumptions, checked while it runs: no energy source (the scene has no
gravity and no force field, and the water's kinetic energy never rises above
its start: :class:`EnergySource` otherwise), and no particle
reaches a domain wall (:class:`WallContact` otherwise): a wall, not the
solver, would then decide the angular momentum.
"""

import numpy as np

from foamfx.core.errors import FoamfxError
from foamfx.solver.angular import scene_inertia
from foamfx.solver.flip import FlipSolver
from foamfx.solver.state import Particles
from foamfx.experiments.common import (affine_angular_momentum, boundary_gap, kinetic_energy, new_figure,
                                    orbital_angular_momentum, scene_from_dict, write_results)

PARTICLES = 1000
SIGMA = 0.12  # m, standard deviation of the blob
OMEGA0 = 10.0  # rad/s
DURATION = 2.0  # s
FPS = 60.0

#: The blob flies apart (paper: "separated by centrifugal force"): its fastest
#: particles leave at about 4 m/s (measured: 7.6 m from the centre after 2 s),
#: so the walls are 10 m away.
DOMAIN = 20.0  # m
#: foamfx's default moment of inertia; ``run`` adds a run with the paper's (module docstring).
INERTIA = "scaled"
RESOLUTION = 600  # dx = 3.3 cm: 3.6 cells per sigma (docs/angular_momentum.md, "Fig. 5")
#: Closest a particle may come to a wall, in cells: the wall's zero normal
#: velocity reaches one cell in, the torque kernel two.
WALL_MARGIN_CELLS = 2.0


#: Round-off allowed above the starting energy before :class:`EnergySource` is raised.
ENERGY_ROUNDOFF = 1e-9


class WallContact(FoamfxError):
    """A particle came within WALL_MARGIN_CELLS of the domain wall: the run is not free flight."""


class EnergySource(FoamfxError):
    """The blob's kinetic energy rose above its start, or the scene has a body force."""


def scene(feedback, resolution=RESOLUTION, domain=DOMAIN, inertia=INERTIA, inertia_factor=None):
    angular = {"enabled": feedback, "feedback": feedback, "source": "torque", "inertia": inertia}
    if inertia_factor is not None:
        angular["inertia_factor"] = inertia_factor
    return {
        "scene": {"name": f"fig5_{'with' if feedback else 'without'}", "fps": FPS,
                  "frames": [1, int(DURATION * FPS) + 1], "seed": 5},
        "domain": {"size": [domain] * 3, "origin": [-domain / 2, -domain / 2, 0.0], "resolution": resolution,
                   "dim": 2},
        # The blob is a Gaussian cloud of free particles, not a liquid at rest density:
        # a volume correction towards 8 particles per cell would spread it, so it is off.
        # APIC, particle advection and particle face density keep the blob's angular
        # momentum (module docstring; docs/angular_momentum.md, "Fig. 5")
        "solver": {"transfer": "apic", "flip_ratio": 0.0, "advection": "particle",
                   "pressure": {"face_density": "particles"}, "gravity": [0.0, 0.0, 0.0], "cfl": 2.0,
                   "max_substeps": 8, "volume_correction": "none"},
        "angular": angular,
    }


def blob(solver, rng):
    """The normally distributed, rigidly spinning particles (Particles), each with omega0."""
    g = solver.grid
    x = np.zeros((PARTICLES, 3))
    x[:, :2] = rng.normal(0.0, SIGMA, (PARTICLES, 2))
    x[:, 2] = g.mid_plane_z()
    center = x.mean(axis=0)
    omega0 = np.array([0.0, 0.0, OMEGA0])
    p = Particles.empty(PARTICLES)
    p.x[...] = x
    p.v[...] = np.cross(center - x, omega0)  # the paper's v = (x0 - x_p) x omega0
    if not p.affine_dropped:  # APIC: the rotation's velocity gradient, C[a, b] = d v_a / d x_b
        p.C[...] = 0.0
        p.C[:, 0, 1] = -OMEGA0
        p.C[:, 1, 0] = OMEGA0
    p.id[...] = np.arange(PARTICLES)
    # the inertia the stage divides by, so omega = omega0 exactly
    p.L[...] = scene_inertia(solver.scene.model.angular, g.dx, solver.particle_mass, True) * omega0
    return p


def _state(solver):
    """(orbital L_z, APIC sub-cell L_z, spin sum L_z, translational energy, spin energy) now."""
    p = solver.particles
    m = solver.particle_mass
    g = solver.grid
    orbital = orbital_angular_momentum(p.x, p.v, m)
    affine = affine_angular_momentum(p.x, p.C, g.origin_array, g.dx, m) if solver.track_affine else 0.0
    if solver.angular is None:
        return orbital, affine, 0.0, kinetic_energy(p.v, m), 0.0
    return (orbital, affine, float(p.L[:, 2].sum()), kinetic_energy(p.v, m),
            float(0.5 * np.einsum("ij,ij->", p.L, p.L) / solver.angular.inertia))


def _check_no_body_force(solver):
    if np.any(solver.forces.gravity != 0.0) or solver.forces.tornado_rows(0.0).shape[0]:
        raise EnergySource("validate fig5: the scene has a body force; the experiment assumes none")


def run_one(feedback, resolution=RESOLUTION, frames=None, domain=DOMAIN, inertia=INERTIA,
            inertia_factor=None):
    """One run; returns a dict of per-frame series (t = 0 first) and the closest wall approach.

    Series: ``time_s``, ``retained`` ((orbital + sub-cell) / its initial value:
    the water's angular momentum), ``orbital`` (orbital L = sum m (x - x_cm) x v
    over its initial value, the paper's literal metric), ``affine`` (APIC's
    sub-cell angular momentum over the initial orbital L), ``spin`` (sum of L_p over the initial
    orbital L), ``total`` ((orbital + sub-cell + spin) / its initial value, what
    the solver and the exchange conserve), ``energy`` (translational / initial), ``energy_with_spin``
    (translational + spin / initial), and with feedback ``exchanged_orbital``,
    ``exchanged_spin`` (what the exchange moved, over the initial orbital L),
    ``exchange_work`` (its net work on the flow and on flow + spin, over the
    initial energy with spin). Raises :class:`WallContact` on wall contact and
    :class:`EnergySource` when the water's kinetic energy rises above its start
    (the spin's own energy is recorded, not checked: the torque stage, Eq. 12,
    makes spin from the solver's forces, and at the smallest accepted k its
    |L|^2 / 2I is many times the start although L is 1e-5 of it).
    """
    solver = FlipSolver(scene_from_dict(scene(feedback, resolution, domain, inertia, inertia_factor), "fig5"))
    solver.particles = blob(solver, np.random.default_rng(5))
    solver.next_id = PARTICLES
    solver.resort()
    _check_no_body_force(solver)
    g = solver.grid
    margin = WALL_MARGIN_CELLS * g.dx
    lower, upper = g.origin_array[:2], g.upper[:2]
    orbital0, affine0, spin0, energy0, spin_energy0 = _state(solver)
    series = {k: [] for k in ("time_s", "retained", "orbital", "affine", "spin", "total", "energy", "energy_with_spin",
                              "exchanged_orbital", "exchanged_spin", "exchange_work_flow",
                              "exchange_work")}
    closest = np.inf

    def record():
        orbital, affine, spin, energy, spin_energy = _state(solver)
        series["time_s"].append(solver.time)
        series["retained"].append((orbital + affine) / (orbital0 + affine0))
        series["orbital"].append(orbital / orbital0)
        series["affine"].append(affine / orbital0)
        series["spin"].append(spin / orbital0)
        series["total"].append((orbital + affine + spin) / (orbital0 + affine0 + spin0))
        series["energy"].append(energy / energy0)
        series["energy_with_spin"].append((energy + spin_energy) / (energy0 + spin_energy0))
        done = solver.angular.exchanged if solver.angular is not None and feedback else None
        series["exchanged_orbital"].append(done["orbital"][2] / orbital0 if done else 0.0)
        series["exchanged_spin"].append(done["spin"][2] / orbital0 if done else 0.0)
        work = (done["translational_energy"], done["spin_energy"]) if done else (0.0, 0.0)
        series["exchange_work_flow"].append(work[0] / (energy0 + spin_energy0))
        series["exchange_work"].append((work[0] + work[1]) / (energy0 + spin_energy0))

    record()
    total = frames if frames is not None else int(DURATION * FPS)
    for _ in range(total):
        solver.advance_frame()
        gap = boundary_gap(solver.particles.x[:, :2], lower, upper)
        closest = min(closest, gap)
        if gap < margin:
            raise WallContact(f"validate fig5: a particle came within {gap:.3f} m of the domain wall at "
                              f"t = {solver.time:.3f} s (limit {margin:.3f} m): the experiment assumes "
                              "free flight; widen DOMAIN")
        record()
        if series["energy"][-1] > 1.0 + ENERGY_ROUNDOFF:
            raise EnergySource(f"validate fig5: the kinetic energy rose to {series['energy'][-1]:.6f} "
                               f"of its start at t = {solver.time:.3f} s: the experiment assumes no "
                               "energy source")
    out = {k: np.asarray(v) for k, v in series.items()}
    out["closest_wall_m"] = float(closest)
    out["inertia_kg_m2"] = solver.angular.inertia if solver.angular is not None else None
    out["spin0_over_orbital0"] = spin0 / orbital0
    out["affine0_over_orbital0"] = affine0 / orbital0
    return out


def run(out, quiet=False, resolution=RESOLUTION):
    """The three runs (with feedback, with it at the paper's inertia, without); writes fig5.json
    and fig5.png under ``out``; returns the metrics."""
    with_am = run_one(True, resolution)
    with_paper = run_one(True, resolution, inertia="paper")
    without = run_one(False, resolution)
    t = with_am["time_s"]
    at = {f"{s:.1f}s": {"with": float(np.interp(s, t, with_am["retained"])),
                        "with_paper_inertia": float(np.interp(s, t, with_paper["retained"])),
                        "without": float(np.interp(s, without["time_s"], without["retained"]))}
          for s in (0.5, 1.0, 1.5, 2.0)}

    def series(run):
        return {k: v.tolist() for k, v in run.items() if isinstance(v, np.ndarray) and k != "time_s"}

    metrics = {
        "experiment": "paper Fig. 5: spinning 2D blob",
        "particles": PARTICLES, "omega0": OMEGA0, "sigma_m": SIGMA, "resolution": resolution,
        "domain_m": DOMAIN, "inertia": INERTIA, "inertia_kg_m2": with_am["inertia_kg_m2"],
        "paper_inertia_kg_m2": with_paper["inertia_kg_m2"],
        "time_s": t.tolist(),
        "normalised_angular_momentum": {"with": with_am["retained"].tolist(),
                                        "with_paper_inertia": with_paper["retained"].tolist(),
                                        "without": without["retained"].tolist()},
        "with_feedback": series(with_am),
        "with_feedback_paper_inertia": series(with_paper),
        "without_feedback": {k: without[k].tolist() for k in ("retained", "orbital", "affine", "total", "energy")},
        "spin0_over_orbital0": {"with": with_am["spin0_over_orbital0"],
                                "with_paper_inertia": with_paper["spin0_over_orbital0"]},
        "closest_wall_m": {"with": with_am["closest_wall_m"], "with_paper_inertia": with_paper["closest_wall_m"],
                           "without": without["closest_wall_m"]},
        "at": at,
        "final": {"with": float(with_am["retained"][-1]), "with_paper_inertia": float(with_paper["retained"][-1]),
                  "without": float(without["retained"][-1])},
    }
    fig, (ax, ax_e) = new_figure(ncols=2, width=5.5)
    ax.plot(t, with_am["retained"], label="with angular momentum (feedback)", color="tab:blue")
    ax.plot(t, with_am["total"], label="with: flow + spin", color="tab:blue", ls="--")
    ax.plot(t, with_paper["retained"], label="with, paper inertia I = m/30", color="tab:green")
    ax.plot(t, with_paper["total"], label="with, paper inertia: flow + spin", color="tab:green", ls="--")
    ax.plot(without["time_s"], without["retained"], label="without", color="tab:red")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angular momentum / initial")
    ax.set_title("Fig. 5: rotation of a 2D particle blob")
    ax.set_ylim(0.0, max(1.2, float(max(with_am["retained"].max(), with_paper["retained"].max())) * 1.05))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax_e.plot(t, with_am["energy"], label="with: translational", color="tab:blue")
    ax_e.plot(t, with_am["energy_with_spin"], label="with: + spin", color="tab:blue", ls="--")
    ax_e.plot(t, with_paper["energy"], label="with, paper inertia", color="tab:green")
    ax_e.plot(without["time_s"], without["energy"], label="without", color="tab:red")
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("kinetic energy / initial")
    ax_e.set_ylim(0.0, 1.1)
    ax_e.grid(alpha=0.3)
    ax_e.legend(fontsize=8)
    paths = write_results(out, "fig5", metrics, fig)
    metrics["files"] = [str(p) for p in paths]
    return metrics
