"""Export benchmarks: one USD frame of 3 M foam points, one VDB frame of 2.5 M water particles.

Each case runs in its own Python process (so peak RSS is that case's own),
generates synthetic particles in memory, writes the frame once to warm up
(numba's on-disk cache, first-touch page faults) and then ``--repeats``
more times through the same per-frame writers ``foamfx export`` uses.
Reported: median and min seconds, particles per second, file size, peak
RSS and the median seconds of each stage.

Targets: USD <= 1.5 s per 3 M-point frame with all attributes (>= 2 M
points/s), VDB rasterise + write <= 2 s per 2.5 M-particle frame at dx of a
150^3 domain.
"""

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DESCRIPTION = "USD frame of 3 M foam points (instancer, all attributes); VDB frame of 2.5 M water particles"
TARGETS = {"usd": 1.5, "usd+points": None, "vdb": 2.0}


def add_arguments(parser):
    parser.add_argument("--foam-points", type=int, default=3_000_000, help="foam points in the USD frame")
    parser.add_argument("--water-particles", type=int, default=2_500_000, help="water particles in the VDB frame")
    parser.add_argument("--resolution", type=int, default=150, help="cells per side of the cubic domain")
    parser.add_argument("--dx", type=float, default=0.02, help="cell size in m (voxel size of the VDB)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per case (after one warm-up)")
    parser.add_argument("--cases", default="usd,vdb", help="comma list of usd, usd+points, vdb")
    parser.add_argument("--out", type=Path, default=None, help="folder for the files (default: a temp folder)")


def foam_particles(n, size, seed=0):
    """Foam particles spread over the domain with every FOAM_ATTRIBUTES array."""
    import numpy as np

    from foamfx.io.cache import BIRTH_CRITERIA, FOAM_TYPES

    rng = np.random.default_rng(seed)
    age = rng.uniform(0.0, 2.0, n).astype(np.float32)
    lifespan = rng.uniform(0.0, 5.0, n).astype(np.float32)
    omega = rng.normal(0.0, 5.0, (n, 3)).astype(np.float32)
    return {"id": np.arange(n, dtype=np.int64) * 3 + 2**33,
            "position": rng.uniform(0.0, size, (n, 3)).astype(np.float32),
            "velocity": rng.normal(0.0, 1.0, (n, 3)).astype(np.float32),
            "foam_type": rng.integers(0, len(FOAM_TYPES), n).astype(np.int32),
            "lifespan": lifespan,
            "age": age,
            "birth_frame": (100 - np.floor(age * 24.0)).astype(np.int32),
            "birth_criterion": rng.integers(0, len(BIRTH_CRITERIA), n).astype(np.int32),
            "omega": omega,
            "angular_momentum": (2e-9 * omega).astype(np.float32),
            "omega_pf": rng.normal(0.0, 2.0, (n, 3)).astype(np.float32),
            "opacity": (np.clip(age / 0.1, 0, 1) * np.clip(lifespan / 0.2, 0, 1)).astype(np.float32)}


def water_particles(n, resolution, dx, seed=0):
    """A dam-break-like frame: a 10-cell pool, a falling column and a splash, 8 particles per cell.

    The pool spans the floor, the column holds most of the rest and 0.56 % of
    the particles fly as a splash around the column, so the level set has a
    realistic mix of flat, vertical and scattered surface.
    """
    import numpy as np

    rng = np.random.default_rng(seed)

    def block(lo, hi):
        axes = [np.arange(2 * a, 2 * b) for a, b in zip(lo, hi)]
        sub = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
        return (sub + 0.5 + rng.uniform(-0.25, 0.25, sub.shape).astype(np.float32)) * np.float32(dx / 2)

    r = resolution
    pool = block((0, 0, 0), (r, 10, r))
    side = max(1, int(round(r * 35 / 150)))
    column_cells = max(0, (n - len(pool)) * 0.99 / 8)
    height = min(r - 11, max(1, int(column_cells / side**2)))
    column = block((r // 15, 10, r // 15), (r // 15 + side, 10 + height, r // 15 + side))
    splash_n = max(0, n - len(pool) - len(column))
    centre = (r // 15 + side / 2) * dx
    splash = np.column_stack([rng.normal(centre, side * dx, splash_n), rng.uniform(10 * dx, 30 * dx, splash_n),
                              rng.normal(centre, side * dx, splash_n)]).astype(np.float32)
    positions = np.clip(np.concatenate([pool, column, splash])[:n], 0.0, r * dx * 0.999)
    count = len(positions)
    return {"id": np.arange(count, dtype=np.int64),
            "position": np.ascontiguousarray(positions, dtype=np.float32),
            "velocity": rng.normal(0.0, 1.0, (count, 3)).astype(np.float32),
            "omega": rng.normal(0.0, 5.0, (count, 3)).astype(np.float32),
            "angular_momentum": np.zeros((count, 3), dtype=np.float32),
            "acceleration": rng.uniform(0.0, 20.0, count).astype(np.float32)}


def _case(case, params):
    """Run one case in this process; return its result row."""
    from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES
    from exporters.layout import ParticleSet

    out = Path(params["out"])
    dx, res = params["dx"], params["resolution"]
    manifest = {"dx": dx, "particle_radius": 0.5 * dx, "particle_mass": 1000.0 * dx**3 / 8,
                "domain": {"origin": [0.0, 0.0, 0.0], "resolution": [res] * 3, "size": [res * dx] * 3}}
    if case.startswith("usd"):
        from exporters.usd import write_frame_layer

        arrays = foam_particles(params["foam_points"], res * dx)
        pset = ParticleSet("foam", 1, FOAM_ATTRIBUTES, arrays, manifest, Path("synthetic"))
        path = out / f"bench_{case.replace('+', '_')}.0001.usdc"
        settings = {"fps": 24.0, "meters_per_unit": 1.0, "up_axis": "Y"}

        def write(timings):
            write_frame_layer(path, 1, [pset], settings, points=case == "usd+points", timings=timings)
    else:
        from exporters.vdb import GridSettings, write_vdb_frame

        arrays = water_particles(params["water_particles"], res, dx)
        pset = ParticleSet("water", 1, WATER_ATTRIBUTES, arrays, manifest, Path("synthetic"))
        path = out / "bench_vdb.0001.vdb"
        grid_settings = GridSettings(manifest)

        def write(timings):
            write_vdb_frame(path, 1, [pset], grid_settings, timings=timings)

    write(None)  # warm-up
    seconds, stages = [], []
    for _ in range(params["repeats"]):
        path.unlink()  # a real export writes new files; replacing one would add the old file's unlink
        timings = {}
        start = time.perf_counter()
        write(timings)
        seconds.append(time.perf_counter() - start)
        stages.append(timings)
    median = statistics.median(seconds)
    n = pset.count
    row = {"case": case, "particles": n, "median_s": median, "min_s": min(seconds),
           "points_per_s": n / median, "file_mb": path.stat().st_size / 1e6,
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "target_s": None, "meets_target": None}
    if params.get("targets") and TARGETS.get(case) is not None:
        row["target_s"] = TARGETS[case]
        row["meets_target"] = bool(median <= TARGETS[case])
    for name in stages[0]:
        row[f"{name}_s"] = statistics.median(t[name] for t in stages)
    path.unlink()
    return row


def run(args):
    temporary = args.out is None
    out = Path(tempfile.mkdtemp(prefix="foamfx_bench_export_")) if temporary else args.out
    out.mkdir(parents=True, exist_ok=True)
    params = {"out": str(out), "foam_points": args.foam_points, "water_particles": args.water_particles,
              "resolution": args.resolution, "dx": args.dx, "repeats": max(1, args.repeats)}
    # the targets are stated for the default sizes only
    params["targets"] = (args.foam_points, args.water_particles, args.resolution) == (3_000_000, 2_500_000, 150)
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    rows = []
    try:
        _run_cases(args, params, root, env, rows)
    finally:
        if temporary:
            shutil.rmtree(out, ignore_errors=True)
    return rows


def _run_cases(args, params, root, env, rows):
    for case in [c.strip() for c in args.cases.split(",") if c.strip()]:
        if case not in TARGETS:
            raise SystemExit(f"--cases: unknown case {case!r} (have {', '.join(TARGETS)})")
        code = ("import json, sys; from benchmarks.export import _case; "
                f"print('ROW' + json.dumps(_case({case!r}, json.loads(sys.argv[1]))))")
        proc = subprocess.run([sys.executable, "-c", code, json.dumps(params)], capture_output=True, text=True,
                              cwd=root, env=env)
        lines = [line for line in proc.stdout.splitlines() if line.startswith("ROW")]
        if proc.returncode != 0 or not lines:
            raise RuntimeError(f"benchmark case {case} failed:\n{proc.stderr[-3000:]}")
        rows.append(json.loads(lines[-1][3:]))
