"""Cold numba compilation: seconds per kernel module, with an empty cache.

Runs the warm-up (foamfx.cli.compile: a tiny dam break through every stage, and
the foam, export and render stages on a prescribed wave) with
``NUMBA_CACHE_DIR`` pointed at a new, empty folder, so every kernel compiles
as on a fresh machine, and records each compilation through numba's
``numba:compile`` events (foamfx.core.kernel_cache.CompileLog). A kernel's time
is its own: the kernels it compiles on the way (callees that are not
inlined) are counted as theirs. ``cpu_s`` is the compiling thread's CPU time
(numba compiles in the calling thread), the figure that holds on a busy
machine; ``wall_s`` grows with the load. ``--jobs 1`` (default) runs the two groups
one after the other, so the times add up without the two processes slowing
each other; ``--jobs 2`` is the set-up's wall time. Also the kernels that no
group compiled (``never`` in the JSON): they compile at first use.
"""

import os
import tempfile
import time

DESCRIPTION = "cold numba compile time per kernel module (empty cache), and the warm-up's wall time"


def add_arguments(parser):
    parser.add_argument("--jobs", type=int, default=1, choices=(1, 2),
                        help="warm-up processes (1: per-module times add up; 2: the set-up's wall time)")
    parser.add_argument("--kernels", action="store_true", help="one row per kernel instead of per module")


def _load():
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except OSError:
        return None


def run(args):
    from foamfx.cli import compile as warmup

    load_before = _load()
    with tempfile.TemporaryDirectory(prefix="foamfx_bench_compile_") as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": os.path.join(tmp, "numba_cache")}
        started = time.perf_counter()
        status, groups = warmup.warm_up(jobs=args.jobs, quiet=True, folder=tmp, env=env)
        wall = time.perf_counter() - started
    if status != 0:
        raise SystemExit("benchmarks compile: the warm-up failed")
    records = [dict(r, group=name) for name, g in groups.items() for r in g["records"]]
    key = (lambda r: (r["module"], r["kernel"])) if args.kernels else (lambda r: (r["module"],))
    rows = {}
    for r in records:
        row = rows.setdefault(key(r), {"module": r["module"], **({"kernel": r["kernel"]} if args.kernels else {}),
                                       "kernels": set(), "signatures": 0, "parallel": set(), "cpu_s": 0.0,
                                       "wall_s": 0.0})
        row["kernels"].add(r["kernel"])
        row["signatures"] += 1
        if r["parallel"]:
            row["parallel"].add(r["kernel"])
        row["cpu_s"] += r["cpu_seconds"]
        row["wall_s"] += r["seconds"]
    total = sum(r["cpu_seconds"] for r in records)
    table = []
    for row in sorted(rows.values(), key=lambda r: -r["cpu_s"]):
        table.append({**row, "kernels": len(row["kernels"]), "parallel": len(row["parallel"]),
                      "cpu_s": round(row["cpu_s"], 2), "wall_s": round(row["wall_s"], 2),
                      "share": round(row["cpu_s"] / total, 3)})
    table.append({"module": "TOTAL", "kernels": sum(r["kernels"] for r in table),
                  "signatures": len(records), "parallel": sum(r["parallel"] for r in table),
                  "cpu_s": round(total, 1), "wall_s": round(sum(r["seconds"] for r in records), 1), "share": 1.0,
                  "warmup_wall_s": round(wall, 1), "jobs": args.jobs, "load_before": load_before,
                  "load_after": _load(),
                  **{f"{name}_wall_s": round(g["wall_seconds"], 1) for name, g in groups.items()}})
    return table
