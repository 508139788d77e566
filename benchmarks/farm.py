"""Farm benchmark: export (USD + VDB) and render of a dam-break cache on 1 and on 2 local Dask workers.

The shot is the dam break's ``preview`` preset (40^3, 46 frames), simulated
and foamed once (or given with ``--shot``). For each worker count a
``distributed.LocalCluster`` of process workers (one task and one numba
thread each) is started outside the timing and warmed up on two frames
(imports, numba's on-disk cache); then every repeat exports all frames into
a fresh copy of the shot and renders them into a fresh folder through
:func:`foamfx.exporters.pipeline.export` and :func:`foamfx.render.job.render_shot`,
the calls behind ``foamfx export/render --workers N``. Reported: median
seconds per stage and in all, and the speed-up against one worker (a ratio
within one run), with the 1-minute load average before and after: the
machine is shared, so read the ratio next to the load.
"""

import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

DESCRIPTION = "export + render of the dam break preview cache on 1 vs 2 local Dask workers (speed-up)"
ROOT = Path(__file__).resolve().parents[1]


def add_arguments(parser):
    parser.add_argument("--scene", type=Path, default=ROOT / "houdini_style_scenes" / "dam_break.toml")
    parser.add_argument("--preset", default="preview", help="scene preset to simulate (default preview)")
    parser.add_argument("--shot", type=Path, help="an existing shot folder (water/ and foam/) instead of simulating")
    parser.add_argument("--workers", default="1,2", help="comma list of worker counts (default 1,2)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per worker count")
    parser.add_argument("--size", default="640x360", help="render size (default 640x360)")
    parser.add_argument("--out", type=Path, help="scratch folder (default: a temp folder, removed)")


def _make_shot(args, scratch):
    from foamfx.foam.run import run_foam
    from foamfx.solver.run import simulate

    shot = scratch / "shot"
    t0 = time.perf_counter()
    simulate(args.scene, shot, preset=args.preset, quiet=True)
    t1 = time.perf_counter()
    run_foam(args.scene, shot, shot, preset=args.preset, quiet=True)
    return shot, t1 - t0, time.perf_counter() - t1


def _fresh_copy(shot, dest):
    if dest.exists():
        shutil.rmtree(dest)
    for kind in ("water", "foam"):
        if (shot / kind).is_dir():
            shutil.copytree(shot / kind, dest / kind, ignore=shutil.ignore_patterns("checkpoints", "maps"))
    return dest


def _one_run(client, shot, scratch, size, frames=None):
    from foamfx.exporters.pipeline import export
    from foamfx.render.job import render_shot

    work = _fresh_copy(shot, scratch / "work")
    images = scratch / "images"
    shutil.rmtree(images, ignore_errors=True)
    t0 = time.perf_counter()
    report = export(work, frames=frames, quiet=True, client=client)
    t1 = time.perf_counter()
    render_shot(work, images, frames=frames, quiet=True, client=client, size=size)
    t2 = time.perf_counter()
    return len(report.frames), t1 - t0, t2 - t1


def run(args):
    from distributed import Client

    from foamfx.farm.client import local_cluster

    scratch = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="foamfx-farm-bench-"))
    scratch.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        if args.shot:
            shot, sim_s, foam_s = Path(args.shot), None, None
        else:
            shot, sim_s, foam_s = _make_shot(args, scratch)
        medians = {}
        for n in [int(x) for x in args.workers.split(",")]:
            load_before = os.getloadavg()[0]
            t0 = time.perf_counter()
            with local_cluster(n, threads=1) as cluster, Client(cluster, set_as_default=False) as client:
                startup = time.perf_counter() - t0
                _one_run(client, shot, scratch, args.size, frames="1:2")  # warm-up: imports, numba cache
                runs = [_one_run(client, shot, scratch, args.size) for _ in range(args.repeats)]
            frames = runs[0][0]
            export_s = statistics.median(r[1] for r in runs)
            render_s = statistics.median(r[2] for r in runs)
            total_s = statistics.median(r[1] + r[2] for r in runs)
            medians[n] = total_s
            rows.append({"workers": n, "frames": frames, "size": args.size, "repeats": args.repeats,
                         "export_s": export_s, "render_s": render_s, "total_s": total_s,
                         "frames_per_s": frames / total_s, "cluster_start_s": startup,
                         "load_1m_before": load_before, "load_1m_after": os.getloadavg()[0]})
        base = medians.get(1)
        for row in rows:
            row["speedup_vs_1"] = base / row["total_s"] if base else None
        if sim_s is not None:
            for row in rows:
                row["shot"] = f"dam_break {args.preset} (sim {sim_s:.0f} s, foam {foam_s:.0f} s)"
    finally:
        if not args.out:
            shutil.rmtree(scratch, ignore_errors=True)
    return rows
