"""Water solver benchmark: the 3D dam break at N^3 (issue #2's reference scene).

1 x 1 x 1 m closed box of N^3 cells, water x in [0, 0.5], y in [0, 0.5],
z in [0, 1], 8 particles per cell, FLIP ratio 0.95, CFL 5 with 1-6 substeps,
10 frames at 30 fps (houdini_style_scenes/dam_break.toml). Each size runs in
its own process, once without and once with the angular-momentum stage, after
a small warm-up that compiles every kernel; ``--volume-correction none density``
adds runs without and with the volume correction (``[solver]
volume_correction``) and reports the substep's ratio within the run. Reported per substep: seconds by
stage (medians over substeps), PCG iterations, particle-substeps per second,
and the peak resident memory the run added on top of the warmed-up process.
"""

import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

DESCRIPTION = "3D dam break at N^3: seconds per substep by stage, PCG iterations, memory"
ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "houdini_style_scenes" / "dam_break.toml"
GROUPS = {  # benchmark stage -> solver stages
    "p2g": ("sort", "emit", "p2g"),
    "forces": ("forces",),
    "pressure": ("classify", "pressure", "extrapolate"),
    "g2p": ("g2p",),
    "density": ("density",),
    "angular": ("angular",),
    "advection": ("advect",),
}


def add_arguments(parser):
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128], help="N of the N^3 grid")
    parser.add_argument("--frames", type=int, default=10, help="frames to simulate (30 fps)")
    parser.add_argument("--no-angular", action="store_true", help="skip the runs with angular momentum")
    parser.add_argument("--volume-correction", nargs="+", default=["density"],
                        choices=["density", "divergence", "none"],
                        help="[solver] volume_correction of the runs (several: one row each, "
                             "ratios against the first)")


def rss_mib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def worker(size, frames, angular, correction="density"):
    """Run in a child process; prints one JSON line."""
    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import scene_with

    from foamfx.solver.flip import FlipSolver

    solver_keys = {"volume_correction": correction}
    warm = FlipSolver(scene_with(SCENE, "tiny", angular={"enabled": angular}, solver=solver_keys))
    warm.initialize()
    warm.advance_frame()
    del warm
    base = rss_mib()
    resource_base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    scene = scene_with(SCENE, None, domain={"resolution": size}, scene={"frames": [1, frames + 1]},
                       angular={"enabled": angular}, solver=solver_keys)
    t0 = time.perf_counter()
    solver = FlipSolver(scene)
    solver.initialize()
    setup = time.perf_counter() - t0
    substeps = []
    for _ in range(frames):
        substeps += solver.advance_frame()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    n = len(solver.particles)
    row = {"N": size, "angular": angular, "volume_correction": correction, "particles": n,
           "substeps": len(substeps),
           "setup_s": setup}
    totals = [sum(s.seconds.values()) for s in substeps]
    row["substep_s"] = statistics.median(totals)
    for group, stages in GROUPS.items():
        row[f"{group}_s"] = statistics.median(sum(s.seconds.get(k, 0.0) for k in stages) for s in substeps)
    row["pcg_iters"] = statistics.median(s.pressure_iterations for s in substeps)
    row["us_per_particle_substep"] = 1e6 * row["substep_s"] / n
    row["particles_per_s"] = n / row["substep_s"]
    row["peak_mib"] = peak
    added = max(peak, resource_base) - base
    row["bytes_per_particle"] = added * 2**20 / n
    print(json.dumps(row))


def run(args):
    rows = []
    for size in args.sizes:
        reference = None  # the first correction's run without angular momentum
        for correction in args.volume_correction:
            for angular in ([False] if args.no_angular else [False, True]):
                cmd = [sys.executable, "-m", "benchmarks.water", str(size), str(args.frames), str(int(angular)),
                       correction]
                out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
                if out.returncode != 0:
                    raise RuntimeError(f"benchmark worker failed:\n{out.stderr}")
                rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            if not args.no_angular:
                # issue #3's measure: the stage's cost per substep over the substep without it;
                # added_share also counts what the stage costs the other stages (cache, memory)
                without, with_am = rows[-2], rows[-1]
                with_am["angular_share"] = with_am["angular_s"] / without["substep_s"]
                with_am["added_share"] = with_am["substep_s"] / without["substep_s"] - 1.0
            without = rows[-2] if not args.no_angular else rows[-1]
            if reference is None:
                reference = without
            else:  # the correction's cost: this substep over the first correction's, same size, same run
                without["substep_ratio"] = without["substep_s"] / reference["substep_s"]
    return rows


if __name__ == "__main__":
    worker(int(sys.argv[1]), int(sys.argv[2]), bool(int(sys.argv[3])), *sys.argv[4:5])
