"""numba's threading layers compared: wall and CPU seconds of a short simulation.

Each (layer, threads) runs in its own process (a layer is fixed once the
first parallel kernel starts), after a warm-up run that fills numba's disk
cache, ``--repeats`` times; the table holds medians and the load average.
foamfx picks "workqueue" (foamfx.core.jit.THREADING_LAYER): on a machine whose
cores are busy with other work, TBB and OpenMP stall at every parallel
region. Compare rows as ratios within one run.
"""

import json
import os
import statistics
import subprocess
import sys

DESCRIPTION = "numba threading layers (workqueue, tbb, omp) x threads on a short simulation"

_WORKLOAD = """
import json, sys, time
import numba
from foamfx.scene.model import LoadedScene, Scene, deep_merge, load
from foamfx.solver.flip import FlipSolver
if sys.argv[1] == "fig6":  # 2D, ~3 000 particles, the torque stage on: many short parallel regions
    from foamfx.experiments import fig6
    from foamfx.experiments.common import scene_from_dict
    solver = FlipSolver(scene_from_dict(fig6.scene(), "fig6"))
else:
    base = load(sys.argv[1], "tiny")
    raw = deep_merge(base.raw, {"domain": {"resolution": int(sys.argv[2])}, "scene": {"frames": [1, 100]}})
    solver = FlipSolver(LoadedScene(Scene.model_validate(raw), base.path, "tiny", raw))
solver.initialize()
solver.advance_frame()
w0, c0 = time.perf_counter(), time.process_time()
for _ in range(int(sys.argv[3])):
    solver.advance_frame()
print(json.dumps({"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                  "layer": numba.threading_layer(), "threads": numba.get_num_threads()}))
"""


def add_arguments(parser):
    parser.add_argument("--layers", default="workqueue,tbb,omp", help="comma-separated numba layers")
    parser.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    parser.add_argument("--workload", choices=("fig6", "dam_break"), default="fig6",
                        help="fig6: the 2D falling-water validation scene; dam_break: its tiny preset in 3D")
    parser.add_argument("--resolution", type=int, default=32, help="dam_break: grid cells along the longest side")
    parser.add_argument("--frames", type=int, default=10, help="frames simulated per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds before a run counts as stalled")


def _once(layer, threads, args):
    from foamfx.scene.model import load  # noqa: F401 - fail here, not in the child, if foamfx is missing

    scene = "fig6" if args.workload == "fig6" else os.path.join(os.path.dirname(__file__), "..",
                                                                 "houdini_style_scenes", "dam_break.toml")
    env = dict(os.environ, NUMBA_THREADING_LAYER=layer, NUMBA_NUM_THREADS=str(threads))
    try:
        run = subprocess.run([sys.executable, "-c", _WORKLOAD, scene, str(args.resolution), str(args.frames)],
                             capture_output=True, text=True, env=env, timeout=args.timeout)
    except subprocess.TimeoutExpired:
        return None
    if run.returncode != 0:
        raise RuntimeError(f"{layer} x {threads}: {run.stderr.strip().splitlines()[-1:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def run(args):
    rows = []
    for layer in args.layers.split(","):
        for threads in (int(t) for t in args.threads.split(",")):
            _once(layer, threads, args)  # warm-up: compile into the cache, start the layer once
            results = [_once(layer, threads, args) for _ in range(args.repeats)]
            done = [r for r in results if r is not None]
            rows.append({"workload": args.workload, "layer": layer, "threads": threads,
                         "frames": args.frames, "runs": len(results), "stalled": len(results) - len(done),
                         "wall_median_s": statistics.median(r["wall_s"] for r in done) if done else None,
                         "cpu_median_s": statistics.median(r["cpu_s"] for r in done) if done else None,
                         "load_avg": round(os.getloadavg()[0], 2)})
    return rows
