"""Memory per grid cell and per particle: the constants of foamfx/solver/preflight.py.

Runs the dam break (houdini_style_scenes/dam_break.toml, angular stage on,
the default solver) through :func:`foamfx.solver.simulate.simulate` at two grid
sizes and two water fill levels, each in its own process after a warm-up
that loads every kernel, and records the peak resident memory the run added
on top of the warmed-up process (frames and checkpoints written). A least
squares fit of ``added = a + cells * per_cell + particles * per_particle``
over the runs gives the figures pre-flight uses; ``base_mib`` is what the
warmed-up process holds before the run. The last row is the fit.
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

DESCRIPTION = "peak memory added per grid cell and per particle (fit for foamfx/solver/preflight.py)"
ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "houdini_style_scenes" / "dam_break.toml"


def add_arguments(parser):
    parser.add_argument("--sizes", type=int, nargs="+", default=[40, 72], help="grid sizes N (N^3 cells)")
    parser.add_argument("--fills", type=float, nargs="+", default=[0.04, 0.4],
                        help="share of the domain's height filled with water")
    parser.add_argument("--frames", type=int, default=2, help="frames simulated per run")


def rss_bytes():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def worker(size, fill, frames):
    """Run in a child process; prints one JSON line."""
    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import scene_with

    from foamfx.solver.flip import FlipSolver
    from foamfx.solver.simulate import simulate

    warm = FlipSolver(scene_with(SCENE, "tiny"))
    warm.initialize()
    warm.advance_frame()
    del warm
    base = rss_bytes()
    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    water = {"volume": {"shape": "box", "center": [0.5, 0.5 * fill, 0.5], "size": [1.0, fill, 1.0]}}
    scene = scene_with(SCENE, None, domain={"resolution": size}, scene={"frames": [1, frames + 1]},
                       fluids=[water])
    with tempfile.TemporaryDirectory(prefix="foamfx-bench-") as out:
        summary = simulate(scene, out, quiet=True, force=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"N": size, "fill": fill, "cells": size ** 3, "particles": summary["particles"],
                      "base_mib": base / 2**20, "added_mib": (max(peak, peak_before) - base) / 2**20}))


def fit(rows):
    """Least squares ``added = a + cells * per_cell + particles * per_particle`` (bytes)."""
    import numpy as np

    a = np.array([[1.0, r["cells"], r["particles"]] for r in rows])
    b = np.array([r["added_mib"] * 2**20 for r in rows])
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    residual = float(np.max(np.abs(a @ coef - b)) / 2**20)
    return {"N": "fit", "intercept_mib": coef[0] / 2**20, "bytes_per_cell": coef[1],
            "bytes_per_particle": coef[2], "max_residual_mib": residual}


def run(args):
    rows = []
    for size in args.sizes:
        for fill in args.fills:
            cmd = [sys.executable, "-m", "benchmarks.preflight", str(size), str(fill), str(args.frames)]
            out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
            if out.returncode != 0:
                raise RuntimeError(f"benchmark worker failed:\n{out.stderr}")
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows + [fit(rows)]


if __name__ == "__main__":
    worker(int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]))
