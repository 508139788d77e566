"""Farm benchmark: export (USD + VDB) and render of a dam-break cache on 1 and on 2 local Dask workers.

The shot is the dam break's ``preview`` preset (40^3, 46 frames), simulated
and foamed once (or given with ``--shot``). For each worker count a
``distributed.LocalCluster`` of process workers (one task and one numba
thread each) is started outside the timing and warmed up on two frames
(imports, numba's on-disk cache); then every repeat exports all frames into
a fresh copy of the shot and renders them into a fresh folder through
:func:`exporters.pipeline.export` and :func:`foamfx.render.job.render_shot`,
the calls behind ``foamfx export/render --workers N``. Reported: median
seconds of the frame tasks and of the serial ends (USD root; MP4 and contact
sheet from the PNGs), in all, the speed-up against one worker (in all and of
the frame tasks alone; ratios within one run), the CPU cores the workers got
during the frame tasks (their CPU seconds / wall seconds) and the 1-minute
load average before and after: the machine is shared, so read the ratio
next to the load and the cores used.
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
    from foamfx.foam.foam_pass import run_foam
    from foamfx.solver.simulate import simulate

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


def _worker_cpu(client):
    return sum(client.run(time.process_time).values())


def _one_run(client, shot, scratch, size, frames=None):
    """Seconds of each stage of ``export(..., client)`` then ``render_shot(..., client)``, piece by piece.

    The same calls as those two functions, split so the parallel part (the
    frame tasks) and the serial part (USD root; MP4 and contact sheet) are
    timed apart. Also the worker processes' CPU seconds during the frame tasks.
    """
    from exporters import pipeline
    from foamfx.farm.stage import run_stage
    from foamfx.render import job

    work = _fresh_copy(shot, scratch / "work")
    images = scratch / "images"
    shutil.rmtree(images, ignore_errors=True)
    t = [time.perf_counter()]
    cpu = [_worker_cpu(client)]
    plan = pipeline.plan_export(work, frames=frames)
    run_stage(client, "export", pipeline.export_frame, [(plan, f) for f in plan.frames], plan.frames, quiet=True)
    t.append(time.perf_counter())
    cpu.append(_worker_cpu(client))
    pipeline.finish_export(plan)
    t.append(time.perf_counter())
    rplan = job.plan_render(work, images, frames=frames, size=size)
    todo = job.start_render(rplan)
    run_stage(client, "render", job.render_frame, [(rplan, f) for f in todo], todo, quiet=True)
    t.append(time.perf_counter())
    cpu.append(_worker_cpu(client))
    job.finish_render(rplan)
    t.append(time.perf_counter())
    return {"frames": len(plan.frames), "export_tasks_s": t[1] - t[0], "usd_root_s": t[2] - t[1],
            "render_tasks_s": t[3] - t[2], "mp4_sheet_s": t[4] - t[3], "total_s": t[4] - t[0],
            "worker_cores_used": (cpu[1] - cpu[0] + cpu[2] - cpu[1]) / (t[1] - t[0] + t[3] - t[2])}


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
            row = {"workers": n, "frames": runs[0]["frames"], "size": args.size, "repeats": args.repeats}
            for key in ("export_tasks_s", "usd_root_s", "render_tasks_s", "mp4_sheet_s", "total_s",
                        "worker_cores_used"):
                row[key] = statistics.median(r[key] for r in runs)
            medians[n] = row["total_s"]
            rows.append({**row, "cluster_start_s": startup, "load_1m_before": load_before,
                         "load_1m_after": os.getloadavg()[0]})
        base = medians.get(1)
        tasks_1 = next((r["export_tasks_s"] + r["render_tasks_s"] for r in rows if r["workers"] == 1), None)
        for row in rows:
            row["speedup_vs_1"] = base / row["total_s"] if base else None
            row["tasks_speedup_vs_1"] = tasks_1 / (row["export_tasks_s"] + row["render_tasks_s"]) if tasks_1 else None
        if sim_s is not None:
            for row in rows:
                row["shot"] = f"dam_break {args.preset} (sim {sim_s:.0f} s, foam {foam_s:.0f} s)"
    finally:
        if not args.out:
            shutil.rmtree(scratch, ignore_errors=True)
    return rows
