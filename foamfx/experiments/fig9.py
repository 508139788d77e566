"""Paper Fig. 9: foam on a wave, with and without angular momentum (2D, §5.1, Eq. 17).

100 water particles form a wave line moved by Eq. (17),

    x_i = x_i0 + v0x t,   y_i = y0 sin(2 pi x_i / lambda0) cos(2 pi f0 t),

each with an angular velocity about z drawn at random in the first frame and
then held. 5 000 foam particles start in the same clumps along the line in
both runs; they move with foamfx's own foam motion stage
(:func:`foamfx.foam.motion.advance`: base advection plus the Eq. (15)
transfer), once with alpha = 10 and once with alpha = 0. Every foam particle
is wave foam (the line is not a water volume, so the neighbour-count types
are switched off); foam that drifts out of every water particle's support is
slowed by air drag. Per frame: the clumping index (Clark–Evans ratio in the
plane and on screen), the spread of the foam about the wave line, and the
foam's rotational energy.

The clumping index is the Clark–Evans ratio (:mod:`foamfx.foam.diagnostics`)
of the foam along the wave, i.e. of the foam's x coordinates: in 2D the water
surface is a line, and the pattern seen on it is one-dimensional, as foam on
a 3D surface seen by a camera is two-dimensional. Also reported, with the
same edge correction: the 2D ratio in wave-following coordinates
(x, y - eta(x, t)), and in the plane and on screen. The 2D ratios depend on
the window (the points' bounding box): in the plane it breathes with the wave,
flat every half period; in the wave frame the transfer's halo of foam around
the line (``spread_m``) is denser near the line than at the box's edge, which
reads as clumping although the clumps along the wave are gone.
"""

import math

import numpy as np

from foamfx.world.camera import Camera
from foamfx.foam import diagnostics, motion
from foamfx.foam.context import FoamContext
from foamfx.scene.foam import FoamSection
from foamfx.foam.state import FoamParticles
from foamfx.foam.water import WaterFrame
from foamfx.solver.prescribed import wave_motion
from foamfx.experiments.common import write_results

WATER = 100
FOAM = 5000
CLUMPS = 50
SPACING = 0.1  # m between water particles (dx of the experiment)
LENGTH = WATER * SPACING  # m
V0X = 0.5  # m/s, wave travel speed
Y0 = 0.3  # m, amplitude
LAMBDA0 = 2.0  # m
F0 = 0.5  # Hz
OMEGA_MAX = 2.0 * math.pi  # rad/s, |omega_p| drawn uniformly in [-OMEGA_MAX, OMEGA_MAX]
CLUMP_SIGMA = 0.03  # m
FPS = 30.0
DURATION = 4.0  # s
ALPHA = 10.0
SEED = 9


def wave_frame(frame, t, x0, omega_z):
    """The water of Eq. (17) at time t: a WaterFrame (velocities are Eq. 17's time derivative).

    The motion is :func:`foamfx.solver.prescribed.wave_motion`, the one the Fig. 9 scene
    (houdini_style_scenes/fig9_wave.toml, ``[prescribed] kind = "wave"``) writes to a water cache.
    """
    xy, vxy = wave_motion(x0, t, V0X, Y0, LAMBDA0, F0)
    n = x0.shape[0]
    pos = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    pos[:, :2], vel[:, :2] = xy, vxy
    omega = np.zeros((n, 3))
    omega[:, 2] = omega_z
    return WaterFrame(frame, t, np.arange(n, dtype=np.int64), pos, vel, omega, np.zeros(n))


def context(alpha):
    params = FoamSection.model_validate({"motion": {
        "alpha": alpha, "support": 3.0, "spray_fraction": 0.0, "bubble_fraction": 1e9, "fast_speed": 0.0,
        "spray_drag": 5.0, "max_substeps": 16}})
    camera = Camera("fig9", (0.5 * LENGTH + 1.0, 0.0, 16.0), (0.5 * LENGTH + 1.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0)
    return FoamContext(params=params, camera=camera, width=1200, height=400, fps=FPS, dx=SPACING,
                       particle_radius=0.25 * SPACING, particle_mass=1000.0 * SPACING ** 3 / 8.0,
                       gravity=np.zeros(3), lower=np.array([-5.0, -5.0, -1.0]),
                       upper=np.array([LENGTH + 10.0, 5.0, 1.0]), dim=2)


def initial_foam(x0, rng):
    """The same clumped foam for both runs: CLUMPS clumps along the line at t = 0."""
    foam = FoamParticles.empty(FOAM)
    centres = rng.uniform(0.1 * LENGTH, 0.9 * LENGTH, CLUMPS)
    which = np.repeat(np.arange(CLUMPS), FOAM // CLUMPS)
    cx = centres[which]
    foam.x[:, 0] = cx + rng.normal(0.0, CLUMP_SIGMA, FOAM)
    line = Y0 * np.sin(2.0 * math.pi * foam.x[:, 0] / LAMBDA0)
    foam.x[:, 1] = line + rng.normal(0.0, CLUMP_SIGMA, FOAM)
    foam.id[:] = np.arange(FOAM)
    foam.foam_type[:] = 2
    foam.lifespan[:] = 1e9
    foam.opacity[:] = 1.0
    return foam


def wave_coordinates(foam, water):
    """(n, 2) foam positions relative to the wave line: (x, y - eta(x)), m."""
    order = np.argsort(water.x[:, 0])
    line = np.interp(foam.x[:, 0], water.x[order, 0], water.x[order, 1])
    return np.stack([foam.x[:, 0], foam.x[:, 1] - line], axis=1)


def measure(foam, water, ctx):
    """Per-frame metrics. The clumping index is taken in wave-following coordinates, so the
    wave's own up-and-down motion does not change the window (see the module doc)."""
    own, _ = diagnostics.rotational_energy(foam, ctx)
    rel = wave_coordinates(foam, water)
    return {"clumping": diagnostics.clark_evans(rel[:, :1])["ratio"],
            "clumping_wave_frame_2d": diagnostics.clark_evans(rel)["ratio"],
            "clumping_plane": diagnostics.clumping_space(foam, ctx)["ratio"],
            "clumping_screen": diagnostics.clumping_screen(foam, ctx)["ratio"],
            "spread_m": float(np.sqrt(np.mean(rel[:, 1] ** 2))), "rotational_energy_J": own}


def run_one(alpha, frames=None):
    """One run; returns (times, per-frame metric rows, final foam, final water)."""
    rng = np.random.default_rng(SEED)
    x0 = np.arange(WATER) * SPACING
    omega_z = rng.uniform(-OMEGA_MAX, OMEGA_MAX, WATER)
    foam = initial_foam(x0, rng)
    ctx = context(alpha)
    total = int(round(DURATION * FPS)) if frames is None else int(frames)
    water = wave_frame(1, 0.0, x0, omega_z)
    # the attributes (omega_pf) of frame 1: a zero-length advance
    motion.advance(foam, water, water, ctx)
    rows = [measure(foam, water, ctx)]
    times = [0.0]
    for f in range(1, total + 1):
        nxt = wave_frame(f + 1, f / FPS, x0, omega_z)
        motion.advance(foam, water, nxt, ctx)
        water = nxt
        rows.append(measure(foam, water, ctx))
        times.append(water.time)
    return np.asarray(times), rows, foam, water


def _mean(rows, key, start):
    values = [r[key] for r in rows[start:] if r[key] is not None]
    return float(np.mean(values)) if values else None


def run(out, quiet=False, frames=None):
    """Both runs; writes fig9.json and fig9.png under ``out``; returns the metrics."""
    t, with_rows, with_foam, water = run_one(ALPHA, frames)
    _, without_rows, without_foam, _ = run_one(0.0, frames)
    half = len(t) // 2  # second half: after the initial clumps had time to evolve
    summary = {}
    for key in ("clumping", "clumping_wave_frame_2d", "clumping_plane", "clumping_screen", "spread_m",
                "rotational_energy_J"):
        summary[key] = {"with": _mean(with_rows, key, half), "without": _mean(without_rows, key, half)}
    summary["clumping_distance_from_1"] = {k: abs(summary["clumping"][k] - 1.0) for k in ("with", "without")}
    metrics = {
        "experiment": "paper Fig. 9: foam on a wave (Eq. 17), with and without angular momentum",
        "water_particles": WATER, "foam_particles": FOAM, "alpha": ALPHA, "fps": FPS,
        "wave": {"v0x_m_s": V0X, "y0_m": Y0, "lambda0_m": LAMBDA0, "f0_hz": F0},
        "omega_max_rad_s": OMEGA_MAX, "support_m": 3.0 * SPACING,
        "time_s": t.tolist(),
        "with": {k: [r[k] for r in with_rows] for k in with_rows[0]},
        "without": {k: [r[k] for r in without_rows] for k in without_rows[0]},
        "initial": with_rows[0],
        "summary": summary,
    }
    fig = _figure(t, with_rows, without_rows, with_foam, without_foam, water)
    paths = write_results(out, "fig9", metrics, fig)
    metrics["files"] = [str(p) for p in paths]
    return metrics


def _figure(t, with_rows, without_rows, with_foam, without_foam, water):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 7.5))
    for ax, foam, title in ((axes[0, 0], with_foam, f"(a) with angular momentum (alpha = {ALPHA:g})"),
                            (axes[0, 1], without_foam, "(b) without angular momentum")):
        ax.scatter(foam.x[:, 0], foam.x[:, 1], s=1, color="tab:blue", alpha=0.6, label="foam")
        ax.plot(water.x[:, 0], water.x[:, 1], ".", color="tab:orange", ms=3, label="water (Eq. 17)")
        ax.set_title(f"{title}, t = {t[-1]:.1f} s")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(loc="upper right", fontsize=8)
    for ax, key, label in ((axes[1, 0], "clumping", "clumping index along the wave (Clark-Evans, 1 = random)"),
                           (axes[1, 1], "rotational_energy_J", "foam rotational energy (J)")):
        ax.plot(t, [r[key] for r in with_rows], color="tab:blue", label="with angular momentum")
        ax.plot(t, [r[key] for r in without_rows], color="tab:red", label="without")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
    axes[1, 0].axhline(1.0, color="k", lw=0.8, ls=":")
    fig.tight_layout()
    return fig
