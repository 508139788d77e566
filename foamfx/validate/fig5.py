"""Paper Fig. 5: a spinning 2D blob with and without angular momentum.

1 000 particles in a 2D normal distribution, no gravity, initial velocity
v = (x0 - x_p) x omega0 with omega0 = (0, 0, 10) rad/s, i.e. a rigid rotation
about the centre of mass x0, and every particle's initial omega = omega0. Two
runs of the same FLIP solver: with angular momentum acting on the water
(``angular.feedback = true``, paper Fig. 5a) and without it (the angular stage
off, the plain particle fluid of Fig. 5b). The metric is the water's orbital
angular momentum about its centre of mass, normalised by its initial value.
"""

import numpy as np

from foamfx.solver.flip import FlipSolver
from foamfx.solver.state import Particles
from foamfx.validate.common import new_figure, orbital_angular_momentum, scene_from_dict, write_results

PARTICLES = 1000
SIGMA = 0.12  # m, standard deviation of the blob
OMEGA0 = 10.0  # rad/s
DURATION = 2.0  # s
FPS = 60.0


#: The blob flies apart (paper: "separated by centrifugal force"); the domain is
#: wide enough that no particle reaches a wall in 2 s, since wall contact, not
#: the solver, would then decide the angular momentum.
DOMAIN = 12.0  # m
RESOLUTION = 240  # dx = 5 cm


def scene(feedback, resolution=RESOLUTION):
    return {
        "scene": {"name": f"fig5_{'with' if feedback else 'without'}", "fps": FPS,
                  "frames": [1, int(DURATION * FPS) + 1], "seed": 5},
        "domain": {"size": [DOMAIN] * 3, "origin": [-DOMAIN / 2, -DOMAIN / 2, 0.0], "resolution": resolution,
                   "dim": 2},
        "solver": {"transfer": "flip", "flip_ratio": 0.95, "gravity": [0.0, 0.0, 0.0], "cfl": 2.0,
                   "max_substeps": 8},
        "angular": {"enabled": feedback, "feedback": feedback, "source": "torque"},
    }


def blob(solver, rng):
    """The normally distributed, rigidly spinning particles (Particles)."""
    g = solver.grid
    x = np.zeros((PARTICLES, 3))
    x[:, :2] = rng.normal(0.0, SIGMA, (PARTICLES, 2))
    x[:, 2] = g.mid_plane_z()
    center = x.mean(axis=0)
    omega0 = np.array([0.0, 0.0, OMEGA0])
    p = Particles.empty(PARTICLES)
    p.x[...] = x
    p.v[...] = np.cross(center - x, omega0)  # the paper's v = (x0 - x_p) x omega0
    p.id[...] = np.arange(PARTICLES)
    p.L[...] = solver.scene.model.angular.inertia_factor * solver.particle_mass * omega0
    return p


def run_one(feedback, resolution=RESOLUTION, frames=None):
    solver = FlipSolver(scene_from_dict(scene(feedback, resolution), "fig5"))
    solver.particles = blob(solver, np.random.default_rng(5))
    solver.next_id = PARTICLES
    solver.resort()
    mass = solver.particle_mass
    times, values = [0.0], [orbital_angular_momentum(solver.particles.x, solver.particles.v, mass)]
    total = frames if frames is not None else int(DURATION * FPS)
    for _ in range(total):
        solver.advance_frame()
        times.append(solver.time)
        values.append(orbital_angular_momentum(solver.particles.x, solver.particles.v, mass))
    values = np.asarray(values) / values[0]
    return np.asarray(times), values


def run(out, quiet=False, resolution=RESOLUTION):
    """Both runs; writes fig5.json and fig5.png under ``out``; returns the metrics."""
    t, with_am = run_one(True, resolution)
    _, without = run_one(False, resolution)
    at = {f"{s:.1f}s": {"with": float(np.interp(s, t, with_am)), "without": float(np.interp(s, t, without))}
          for s in (0.5, 1.0, 1.5, 2.0)}
    metrics = {
        "experiment": "paper Fig. 5: spinning 2D blob",
        "particles": PARTICLES, "omega0": OMEGA0, "sigma_m": SIGMA, "resolution": resolution,
        "time_s": t.tolist(),
        "normalised_angular_momentum": {"with": with_am.tolist(), "without": without.tolist()},
        "at": at,
        "final": {"with": float(with_am[-1]), "without": float(without[-1])},
    }
    fig, (ax,) = new_figure()
    ax.plot(t, with_am, label="with angular momentum (feedback)", color="tab:blue")
    ax.plot(t, without, label="without", color="tab:red")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angular momentum / initial")
    ax.set_title("Fig. 5: rotation of a 2D particle blob")
    ax.set_ylim(0.0, max(1.2, float(with_am.max()) * 1.05))
    ax.grid(alpha=0.3)
    ax.legend()
    paths = write_results(out, "fig5", metrics, fig)
    metrics["files"] = [str(p) for p in paths]
    return metrics
