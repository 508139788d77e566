"""A whole scene through the real command line: seconds per frame of sim, foam, export, render.

Default: the tornado scene's ``paper`` preset (paper Table 2: 150 x 75 x 150
cells, ~2.4 M water particles, 400 x 300 projective nodes at h = 2), the first
``--frames`` frames after the initial one. Each stage is its own ``foamfx``
process (``sim``, ``foam``, ``export``, ``render``), as an artist runs them,
so its wall time includes start-up and numba's cache loading; the per-frame
figures of ``sim`` and ``foam`` are the medians of the seconds each frame
file records (``__meta__["seconds"]``: the step itself, without start-up,
initial seeding or writing), those of ``export`` and ``render`` the command's
wall time over its frames.

Memory: ``peak_rss_gib`` is the stage process's peak resident set size
(``ru_maxrss`` from ``os.wait4`` on that child): numpy arrays, numba's
compiled code and Python together, not ``tracemalloc``'s Python-level view
(which misses nothing numpy allocates but costs several times the run time).

Targets (issue 12): <= 15 s per water frame at 150^3 / 2.5 M particles and
<= 2 s per foam frame. The machine is usually shared: the load average is
reported before and after, and ``cpu_s`` (user + system of the stage process,
all its threads; ``cpu_s_per_frame`` is it over the frames, start-up included)
is the steadier number when other work competes for the cores: with the cores
free, wall ~ cpu / threads.
"""

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DESCRIPTION = "tornado paper preset (150^3, ~2.4 M water) through sim/foam/export/render: s/frame, peak RSS"
ROOT = Path(__file__).resolve().parent.parent
STAGES = ("sim", "foam", "export", "render")
TARGETS = {"sim": 15.0, "foam": 2.0, "foam (moving)": 2.0}  # s per frame (issue 12)


def add_arguments(parser):
    parser.add_argument("--scene", type=Path, default=ROOT / "houdini_style_scenes" / "tornado.toml")
    parser.add_argument("--preset", default="paper", help="scene preset (default paper)")
    parser.add_argument("--frames", type=int, default=3,
                        help="frames simulated after the initial one (default 3)")
    parser.add_argument("--stages", default=",".join(STAGES), help="comma-separated subset of sim,foam,export,render")
    parser.add_argument("--render-size", default="1280x720", help="render image size (default 1280x720)")
    parser.add_argument("--threads", type=int, default=0, help="NUMBA_NUM_THREADS for the stages (default: all)")
    parser.add_argument("--out", type=Path, help="keep the shot here (default: a temporary folder, removed)")


def _foamfx():
    exe = Path(sys.executable).with_name("foamfx")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "foamfx"]


def run_stage(argv, env):
    """Run one command; returns (wall s, cpu s, peak RSS bytes). Raises on a non-zero exit."""
    started = time.perf_counter()
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # wait4 gives this child's own rusage (RUSAGE_CHILDREN would be the max over all children)
    stderr = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - started
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, argv))}: exit {proc.returncode}\n{stderr.decode()[-2000:]}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024  # ru_maxrss is KiB on Linux


def frame_records(folder):
    """[(frame, meta dict, particle count)] of a cache folder's frame files, in order."""
    out = []
    for path in sorted(Path(folder).glob("frame_*.npz")):
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            # format 2 frames hold id.b2, format 1 frames id.npy; __meta__.count is in both
            out.append((int(path.stem.split("_")[1]), meta, int(meta["count"])))
    return out


def _row(stage, frames, per_frame, wall, cpu, rss, particles, note=""):
    target = TARGETS.get(stage)
    return {"stage": stage, "frames": frames, "s_per_frame": per_frame, "command_wall_s": wall, "cpu_s": cpu,
            "cpu_s_per_frame": cpu / max(frames, 1),
            "peak_rss_gib": rss / 2**30, "particles_last": particles,
            "target_s_per_frame": target, "meets_target": None if target is None else bool(per_frame <= target),
            "note": note}


def run(args):
    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
    bad = [s for s in stages if s not in STAGES]
    if bad:
        raise SystemExit(f"--stages: unknown stage {bad[0]!r} (choose from {', '.join(STAGES)})")
    env = dict(os.environ)
    if args.threads:
        env["NUMBA_NUM_THREADS"] = str(args.threads)
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.mkdtemp(prefix="foamfx-bench-scene-")
        out = Path(tmp)
    fx = _foamfx()
    first = 1
    last = first + args.frames
    rows = []
    load_before = os.getloadavg()
    try:
        if "sim" in stages:
            wall, cpu, rss = run_stage(fx + ["sim", str(args.scene), "--preset", args.preset, "--out", str(out),
                                             "--frames", f"{first}:{last}", "--quiet", "--force"], env)
            rec = frame_records(out / "water")
            steps = [m["seconds"] for f, m, _ in rec if f > first]
            substeps = [m.get("substeps", 0) for f, m, _ in rec if f > first]
            rows.append(_row("sim", len(steps), statistics.median(steps), wall, cpu, rss, rec[-1][2],
                             f"substeps {min(substeps)}-{max(substeps)}; wall includes start-up, seeding "
                             f"{rec[0][2]:,} particles and writing"))
        if "foam" in stages:
            wall, cpu, rss = run_stage(fx + ["foam", str(args.scene), "--preset", args.preset, "--water", str(out),
                                             "--out", str(out), "--quiet", "--force"], env)
            rec = frame_records(out / "foam")
            steps = [m["seconds"] for f, m, _ in rec if f > first]
            born = sum(m.get("born", 0) for _, m, _ in rec)
            rows.append(_row("foam", len(steps), statistics.median(steps), wall, cpu, rss, rec[-1][2],
                             f"{born:,} born over {len(rec)} frames"))
            # the frames that move foam (the previous frame had some): the motion's cost is in these
            moving = [m["seconds"] for (f, m, _), (_, _, before) in zip(rec[1:], rec[:-1]) if before > 0]
            if moving:
                counts = [before for _, _, before in rec[:-1] if before > 0]
                rows.append(_row("foam (moving)", len(moving), statistics.median(moving), wall, cpu, rss, rec[-1][2],
                                 f"frames with foam to move ({min(counts):,}-{max(counts):,}); "
                                 f"slowest {max(moving):.2f} s"))
        n_frames = len(frame_records(out / "water"))
        if "export" in stages:
            wall, cpu, rss = run_stage(fx + ["export", str(out), "--quiet", "--force"], env)
            rows.append(_row("export", n_frames, wall / n_frames, wall, cpu, rss, None,
                             "USD + VDB, command wall / frames"))
        if "render" in stages:
            if (out / "render").exists():
                shutil.rmtree(out / "render")
            wall, cpu, rss = run_stage(fx + ["render", str(out), "--out", str(out / "render"), "--size",
                                             args.render_size, "--no-video", "--quiet"], env)
            rows.append(_row("render", n_frames, wall / n_frames, wall, cpu, rss, None,
                             f"{args.render_size}, water + foam, command wall / frames"))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    load_after = os.getloadavg()
    for r in rows:
        r["load_avg_1min_before"] = round(load_before[0], 2)
        r["load_avg_1min_after"] = round(load_after[0], 2)
    return rows
