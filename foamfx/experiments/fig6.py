"""Paper Figs. 6-7: falling water hitting a pool (2D); where does the rotation appear?

About 3 000 particles: a 1 m wide, 0.2 m deep pool and a 0.15 x 0.3 m column of
water released 0.35 m above it, 1.5 s at 30 fps: the scene
houdini_style_scenes/fig6_falling_water.toml. Per frame the metric is the distribution of
|omega| (median, 90th, 99th percentile, max) and where it concentrates: the
share of the total |omega| carried by the interaction zone (particles within
0.15 m of the impact column's axis and above mid-pool depth) against that
zone's share of the particles. A ratio well above 1 means the rotation sits
where the falling water meets the pool, as in the paper's Fig. 7a.
"""

import numpy as np

from foamfx.scene.model import deep_merge, load
from foamfx.scene.library import SCENES_DIR
from foamfx.solver.flip import FlipSolver
from foamfx.experiments.common import new_figure, percentiles, scene_from_dict, write_results

IMPACT_X = 0.5  # m, the column's axis (the scene's second [[fluids]] box)
ZONE_HALF_WIDTH = 0.15  # m


#: The experiment's scene, shared with `foamfx sim` / `foamfx foam` (the file's own presets unused).
SCENE_FILE = SCENES_DIR / "fig6_falling_water.toml"


def scene(source="torque"):
    """The scene of SCENE_FILE as a dict, with ``angular.source`` = ``source`` ("torque" or "apic")."""
    return deep_merge(load(SCENE_FILE).raw, {"angular": {"source": source}})


def zone_ratio(x, omega_mag):
    zone = (np.abs(x[:, 0] - IMPACT_X) < ZONE_HALF_WIDTH) & (x[:, 1] > 0.1)
    total = omega_mag.sum()
    if total <= 0.0 or not zone.any():
        return 0.0, float(zone.mean())
    return float(omega_mag[zone].sum() / total), float(zone.mean())


def simulate(source="torque"):
    solver = FlipSolver(scene_from_dict(scene(source), "fig6"))
    solver.initialize()
    rows = []
    snapshot = None
    first, last = solver.scene.model.scene.frames  # 1.5 s at 30 fps
    for _ in range(last - first):
        solver.advance_frame()
        omega = np.linalg.norm(solver.omega(), axis=1)
        share, count_share = zone_ratio(solver.particles.x, omega)
        row = {"time_s": solver.time, **percentiles(omega), "max": float(omega.max()),
               "zone_omega_share": share, "zone_particle_share": count_share,
               "concentration": share / count_share if count_share > 0 else 0.0}
        rows.append(row)
        if snapshot is None or row["p99"] > snapshot[0]:
            snapshot = (row["p99"], solver.time, solver.particles.x[:, :2].copy(), omega.copy())
    return solver, rows, snapshot


def run(out, quiet=False):
    solver, rows, (_, t_peak, xy, omega) = simulate("torque")
    _, apic_rows, _ = simulate("apic")
    peak = max(rows, key=lambda r: r["p99"])
    metrics = {
        "experiment": "paper Figs. 6-7: falling water hitting a pool (2D)",
        "particles": len(solver.particles),
        "frames": rows,
        "summary": {
            "peak_time_s": peak["time_s"], "peak_p99_rad_s": peak["p99"],
            "peak_concentration": peak["concentration"],
            "mean_concentration": float(np.mean([r["concentration"] for r in rows])),
            "apic_peak_p99_rad_s": max(r["p99"] for r in apic_rows),
            "apic_mean_concentration": float(np.mean([r["concentration"] for r in apic_rows])),
        },
    }
    fig, (ax0, ax1) = new_figure(ncols=2, width=5.5)
    t = [r["time_s"] for r in rows]
    for key, style in (("p50", ":"), ("p90", "--"), ("p99", "-")):
        ax0.plot(t, [r[key] for r in rows], style, color="tab:blue", label=f"|omega| {key}")
    ax0.set_xlabel("time (s)")
    ax0.set_ylabel("|omega| (rad/s)")
    ax0.set_title("distribution of |omega| over time")
    ax0.legend()
    ax0.grid(alpha=0.3)
    order = np.argsort(omega)
    sc = ax1.scatter(xy[order, 0], xy[order, 1], c=omega[order], s=4, cmap="jet")
    ax1.set_aspect("equal")
    ax1.set_xlim(0, 1)
    ax1.set_ylim(0, 1)
    ax1.set_title(f"|omega| at t = {t_peak:.2f} s")
    fig.colorbar(sc, ax=ax1, label="|omega| (rad/s)")
    fig.tight_layout()
    paths = write_results(out, "fig6", metrics, fig)
    metrics["files"] = [str(p) for p in paths]
    return metrics
