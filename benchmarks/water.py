"""Water solver benchmark: the 3D dam break at N^3 (issue #2's reference scene).

1 x 1 x 1 m closed box of N^3 cells, water x in [0, 0.5], y in [0, 0.5],
z in [0, 1], 8 particles per cell, FLIP ratio 0.95, CFL 5, 1-12 substeps, 30 fps
(houdini_style_scenes/dam_break.toml), 10 frames by default. Each size runs
in its own process, once without and once with the angular-momentum stage,
after a small warm-up that compiles every kernel, through the same path as
``foamfx sim`` (:func:`foamfx.solver.simulate.simulate`: cache frames written,
checkpoints on the scene's schedule, into a temporary folder).
``--volume-correction none density`` runs each size once per ``[solver]
volume_correction`` value (the first is the reference) and reports the
substep's ratio against the reference, same size, same benchmark run.

Rows per size:

- per substep (one without, one with the angular stage): seconds by stage
  (medians over substeps), PCG iterations, particle-substeps per second;
  ``angular_share`` is the stage over the median substep of the run without
  it (issue #3's measure), ``angular_over_rest`` the stage over the rest of
  the same substeps (median), which the load of a shared machine moves less;
  ``density_s`` is the volume correction's stage; with several
  ``--volume-correction`` values, ``substep_ratio`` is the substep without the
  angular stage over the reference correction's (``angular_substep_ratio``
  the same with it);
- ``whole frame`` (the run with the angular stage, the default scene): wall
  seconds per simulated frame with the cache write and the amortised
  checkpoint included (the fsync that overlaps the next frame included, as
  is the wait for the last one), and their share of it.

Peak resident memory is what the run added on top of the warmed-up process,
the write path included; ``disk_bytes_per_particle`` is the frame file's size.
"""

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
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
    parser.add_argument("--checkpoint-every", type=int, help="frames between checkpoints (default: the scene's)")
    parser.add_argument("--speeds", action="store_true",
                        help="instead: the substeps the dam break needs (uncapped, no angular stage, "
                             "nothing written), one row per size; use --frames 60 for its 2 s")
    parser.add_argument("--preconditioner", nargs="+", default=None, choices=["mg", "mic0", "jacobi"],
                        help="[solver.pressure] preconditioner of the runs (default: the scene's); "
                             "several: rows for each, run one after the other per size")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run each configuration this many times in a row (fresh processes) and add a "
                             "'spread' row: the runs' median substeps and (slowest / fastest - 1)")
    parser.add_argument("--volume-correction", nargs="+", default=["density"],
                        choices=["density", "divergence", "none"],
                        help="[solver] volume_correction of the runs (several: rows for each, "
                             "substep ratios against the first; the whole-frame row for each)")


def rss_mib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def worker(size, frames, angular, checkpoint_every=None, correction="density", preconditioner=""):
    """Run in a child process; prints one JSON line."""
    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import scene_with

    from foamfx.solver.flip import FlipSolver
    from foamfx.solver.simulate import simulate

    solver_keys = {"volume_correction": correction}
    if preconditioner:
        solver_keys["pressure"] = {"preconditioner": preconditioner}
    warm = FlipSolver(scene_with(SCENE, "tiny", angular={"enabled": angular}, solver=solver_keys))
    warm.initialize()
    warm.advance_frame()
    del warm
    base = rss_mib()
    resource_base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    scene = scene_with(SCENE, None, domain={"resolution": size}, scene={"frames": [1, frames + 1]},
                       angular={"enabled": angular}, solver=solver_keys)
    with tempfile.TemporaryDirectory(prefix="foamfx-bench-") as out:
        summary = simulate(scene, out, quiet=True, checkpoint_every=checkpoint_every)
        frame_bytes = os.path.getsize(Path(out) / "water" / "frame_000002.npz")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    substeps = [s for frame in summary["frame_stats"] for s in frame]
    n = summary["particles"]
    row = {"N": size, "angular": angular, "volume_correction": correction,
           "preconditioner": scene.model.solver.pressure.preconditioner, "stage": "substep",
           "particles": n, "substeps": len(substeps)}
    totals = [sum(s.seconds.values()) for s in substeps]
    row["substep_s"] = statistics.median(totals)
    for group, stages in GROUPS.items():
        row[f"{group}_s"] = statistics.median(sum(s.seconds.get(k, 0.0) for k in stages) for s in substeps)
    row["pcg_iters"] = statistics.median(s.pressure_iterations for s in substeps)
    if angular:  # the stage over the rest of the same substep: free of the noise between two processes
        row["angular_over_rest"] = statistics.median(
            s.seconds["angular"] / (sum(s.seconds.values()) - s.seconds["angular"]) for s in substeps)
    row["us_per_particle_substep"] = 1e6 * row["substep_s"] / n
    row["particles_per_s"] = n / row["substep_s"]
    row["peak_mib"] = peak
    added = max(peak, resource_base) - base
    row["bytes_per_particle"] = added * 2**20 / n
    timings = summary["timings"]
    simulated = sum(t["simulate_s"] for t in timings)
    written = sum(t["write_s"] for t in timings)
    checkpointed = sum(t["checkpoint_s"] for t in timings) + summary["final_sync_s"]
    whole = simulated + written + checkpointed
    row["frame"] = {"frames": len(timings), "frame_s": whole / len(timings),
                    "simulate_s": simulated / len(timings), "write_s": written / len(timings),
                    "checkpoint_s": checkpointed / len(timings),
                    "checkpoints": sum(1 for t in timings if t["checkpointed"]),
                    "write_share": (written + checkpointed) / whole,
                    "disk_bytes_per_particle": frame_bytes / n}
    print(json.dumps(row))


CAPS = (6, 8, 12, 16)


def speeds_worker(size, frames):
    """Run in a child process: the dam break with max_substeps lifted; prints one JSON line."""
    sys.path.insert(0, str(ROOT / "tests"))
    import numpy as np
    from helpers import scene_with

    from foamfx.solver.flip import FlipSolver

    scene = scene_with(SCENE, None, domain={"resolution": size}, scene={"frames": [1, frames + 1]},
                       angular={"enabled": False}, solver={"max_substeps": 10_000})
    solver = FlipSolver(scene)
    solver.initialize()
    needed, speeds, tails, seconds = [], [], [], []
    for _ in range(frames):
        stats = solver.advance_frame()
        needed.append(stats.substeps_needed)
        speeds.append(stats.max_speed)
        seconds += [sum(s.seconds.values()) for s in stats]
        v = solver.particles.v
        tails.append(float(np.sqrt(np.percentile(np.einsum("ij,ij->i", v, v), 99.99))))
    worst = int(np.argmax(speeds))
    row = {"N": size, "frames": frames, "particles": len(solver.particles), "max_speed": max(speeds),
           "at_frame": worst + 2, "p9999_speed": max(tails), "max_needed": max(needed),
           "substeps": sum(needed), "substep_s": statistics.median(seconds)}
    for cap in CAPS:
        row[f"frames_over_{cap}"] = sum(1 for n in needed if n > cap)
    print(json.dumps(row))


def run(args):
    if args.speeds:
        rows = []
        for size in args.sizes:
            cmd = [sys.executable, "-m", "benchmarks.water", "speeds", str(size), str(args.frames)]
            out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
            if out.returncode != 0:
                raise RuntimeError(f"benchmark worker failed:\n{out.stderr}")
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        return rows
    rows = []
    for size in args.sizes:
        for preconditioner in args.preconditioner or [""]:
            runs = []
            for k in range(max(1, args.repeat)):
                these = _size_rows(args, size, preconditioner)
                for r in these:
                    r["run"] = k + 1
                runs.append(these)
                rows += these
            if len(runs) > 1:
                rows.append(_spread(runs))
    return rows


def _spread(runs):
    """How far apart consecutive runs of one configuration are (issue #26: within 10 %)."""
    substeps = [next(r for r in these if r["stage"] == "substep")["substep_s"] for these in runs]
    first = runs[0][0]
    return {"N": first["N"], "angular": first["angular"], "preconditioner": first["preconditioner"],
            "stage": "spread", "runs": len(runs), "substep_s": statistics.median(substeps),
            "fastest_s": min(substeps), "slowest_s": max(substeps), "spread": max(substeps) / min(substeps) - 1.0}


def _size_rows(args, size, preconditioner):
    """One size's rows (each volume correction, without and with the angular stage)."""
    rows = []
    reference = None  # the first correction's substep rows (without, with the angular stage)
    for correction in args.volume_correction:
        runs = []
        for angular in ([False] if args.no_angular else [False, True]):
            cmd = [sys.executable, "-m", "benchmarks.water", str(size), str(args.frames),
                   str(int(angular)), str(args.checkpoint_every or 0), correction, preconditioner]
            out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
            if out.returncode != 0:
                raise RuntimeError(f"benchmark worker failed:\n{out.stderr}")
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        frame = {"N": size, "angular": runs[-1]["angular"], "volume_correction": correction,
                 "preconditioner": runs[-1]["preconditioner"], "stage": "whole frame", "particles": runs[-1]["particles"], **runs[-1]["frame"],
                 "bytes_per_particle": runs[-1]["bytes_per_particle"]}
        for r in runs:
            r.pop("frame", None)
        if not args.no_angular:
            # issue #3's measure: the stage's cost per substep over the substep without it;
            # added_share also counts what the stage costs the other stages (cache, memory)
            without, with_am = runs
            with_am["angular_share"] = with_am["angular_s"] / without["substep_s"]
            with_am["added_share"] = with_am["substep_s"] / without["substep_s"] - 1.0
        if reference is None:
            reference, reference_frame = runs, frame
        else:  # the correction's cost: this substep over the reference correction's, same size
            runs[0]["substep_ratio"] = runs[0]["substep_s"] / reference[0]["substep_s"]
            if len(runs) > 1:
                runs[1]["angular_substep_ratio"] = runs[1]["substep_s"] / reference[1]["substep_s"]
            frame["frame_ratio"] = frame["frame_s"] / reference_frame["frame_s"]
        rows += runs
        rows.append(frame)
    return rows


if __name__ == "__main__":
    if sys.argv[1] == "speeds":
        speeds_worker(int(sys.argv[2]), int(sys.argv[3]))
    else:
        worker(int(sys.argv[1]), int(sys.argv[2]), bool(int(sys.argv[3])), int(sys.argv[4]) or None,
               *sys.argv[5:7])
