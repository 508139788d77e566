"""Paper Figs. 6-7: falling water hitting a pool (2D); where does the rotation appear?

About 3 000 particles: a 1 m wide, 0.2 m deep pool and a 0.15 x 0.3 m column of
water released 0.35 m above it. Per frame the metric is the distribution of
|omega| (median, 90th, 99th percentile, max) and where it concentrates: the
share of the total |omega| carried by the interaction zone (particles within
0.15 m of the impact column's axis and above mid-pool depth) against that
zone's share of the particles. A ratio well above 1 means the rotation sits
where the falling water meets the pool, as in the paper's Fig. 7a.
"""

import numpy as np

from foamfx.solver.flip import FlipSolver
from foamfx.validate.common import new_figure, percentiles, scene_from_dict, write_results

FPS = 30.0
DURATION = 1.5  # s
IMPACT_X = 0.5  # m, the column's axis
ZONE_HALF_WIDTH = 0.15  # m


def scene(source="torque"):
    return {
        "scene": {"name": "fig6_falling_water", "fps": FPS, "frames": [1, int(DURATION * FPS) + 1], "seed": 6},
        "domain": {"size": [1.0, 1.0, 1.0], "resolution": 40, "dim": 2},
        "solver": {"transfer": "flip", "flip_ratio": 0.95},
        "angular": {"source": source},
        "fluids": [
            {"volume": {"shape": "box", "center": [0.5, 0.1, 0.5], "size": [1.0, 0.2, 1.0]}},
            {"volume": {"shape": "box", "center": [IMPACT_X, 0.7, 0.5], "size": [0.15, 0.3, 1.0]}},
        ],
    }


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
    for _ in range(int(DURATION * FPS)):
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
