"""A whole scene through the real command line: seconds per frame of sim, foam, export, render.

Default: the tornado scene's ``paper`` preset (paper Table 2: 150 x 75 x 150
cells, ~2.4 M water particles, 400 x 300 projective nodes at h = 2). Each
stage is its own ``foamfx`` process (``sim``, ``foam``, ``export``,
``render``), as an artist runs them, so its wall time includes start-up and
numba's cache loading; the per-frame figures of ``sim`` are the medians (and the
slowest) of the seconds each frame file records (``__meta__["seconds"]``:
the step itself, without start-up, initial seeding or writing), those of
``foam`` the seconds the pass spent on each frame with its writes (reading
the water, every stage, the frame file and its checkpoint: the foam
manifest's ``wall_seconds``), those of ``export`` and ``render`` the
command's wall time over its frames.

Frames: ``--frames N`` simulates the first N frames after the initial one
and runs every stage over them; ``--frames A:B`` is a window (around the
scene's peak foam, say): the water and the foam are run from the shot's
first frame through B (the foam at A needs its history), the foam rows give
both the whole run and the window, and export and render cover A..B only.
``--water DIR`` takes an existing water cache of the scene and preset (a
shot folder or its water/) instead of simulating: its ``sim`` row is then
read from the cache's own per-frame records ("from the cache": no RSS).

Outputs: ``bytes_per_particle`` is, per cache, the mean over its frames of
file size / particle count (the window's frames), and for USD / VDB the
bytes written per frame over the window's points (water + foam).

Memory: ``peak_rss_gib`` is the stage process's peak resident set size
(``ru_maxrss`` from ``os.wait4`` on that child): numpy arrays, numba's
compiled code and Python together, not ``tracemalloc``'s Python-level view
(which misses nothing numpy allocates but costs several times the run time).

Targets: <= 15 s per water frame at 150^3 / 2.5 M particles (issue 12);
foam <= 2 s median, <= 4 s slowest per frame, peak RSS <= 8 GiB; export
(USD + VDB) <= 3 s and render 1280 x 720 <= 1 s per frame (issue 20). The
machine is usually shared: the load average is reported before and after,
and ``cpu_s`` (user + system of the stage process, all its threads;
``cpu_s_per_frame`` is it over the frames, start-up included) is the
steadier number when other work competes for the cores: with the cores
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

DESCRIPTION = "a scene's preset (default tornado paper) through sim/foam/export/render: s/frame, RSS, bytes, foam"
ROOT = Path(__file__).resolve().parent.parent
STAGES = ("sim", "foam", "export", "render")
#: s per frame: water (issue 12); foam median, export, render (issue 20)
TARGETS = {"sim": 15.0, "foam": 2.0, "foam (moving)": 2.0, "foam (window)": 2.0, "export": 3.0, "render": 1.0}
SLOWEST_TARGETS = {"foam": 4.0, "foam (moving)": 4.0, "foam (window)": 4.0}
RSS_TARGET_GIB = {"foam": 8.0, "foam (moving)": 8.0, "foam (window)": 8.0}


def parse_frames(text):
    """(first, last, window): ``N`` = frames 1..1+N, all of them the window; ``A:B`` = frames 1..B,
    the window A..B."""
    text = str(text).strip()
    try:
        if ":" in text:
            a, b = (int(t) for t in text.split(":", 1))
            if not 1 <= a <= b:
                raise ValueError
            return 1, b, (a, b)
        n = int(text)
        if n < 1:
            raise ValueError
        return 1, 1 + n, (1, 1 + n)
    except ValueError:
        raise SystemExit(f"--frames: {text!r}: expected N (frames after the first) or A:B (1 <= A <= B)")


def add_arguments(parser):
    parser.add_argument("--scene", type=Path, default=ROOT / "houdini_style_scenes" / "tornado.toml")
    parser.add_argument("--preset", default="paper", help="scene preset (default paper)")
    parser.add_argument("--frames", default="3",
                        help="N: the first N frames after the initial one (default 3); A:B: the window A..B "
                             "(water and foam run from the shot's first frame through B)")
    parser.add_argument("--water", type=Path, help="use this water cache (shot folder or its water/) instead "
                                                    "of simulating")
    parser.add_argument("--stages", default=",".join(STAGES), help="comma-separated subset of sim,foam,export,render")
    parser.add_argument("--render-size", default="1280x720", help="render image size (default 1280x720)")
    parser.add_argument("--threads", type=int, default=0, help="NUMBA_NUM_THREADS for the stages (default: all)")
    parser.add_argument("--out", type=Path, help="keep the shot here (default: a temporary folder, removed)")
    parser.add_argument("--cache-precision", choices=("lossless", "quantized"),
                        help="how sim and foam store their frames (default: the scene's [cache] precision)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a foam setting for the foam stage (foamfx foam --set), repeatable")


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


def frame_records(folder, frames=None):
    """[(frame, meta dict, particle count, file bytes)] of a cache folder's frame files, in order
    (only ``frames`` = (first, last) when given)."""
    out = []
    for path in sorted(Path(folder).glob("frame_*.npz")):
        f = int(path.stem.split("_")[1])
        if frames is not None and not frames[0] <= f <= frames[1]:
            continue
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            # format 2 frames hold id.b2, format 1 frames id.npy; __meta__.count is in both
            out.append((f, meta, int(meta["count"]), path.stat().st_size))
    return out


def bytes_per_particle(rec):
    """Mean over frames of file bytes / particles (frames with particles), or None."""
    per = [size / count for _, _, count, size in rec if count]
    return statistics.mean(per) if per else None


def _folder_bytes(folder, frames):
    """{frame: bytes} of the frame files under ``folder`` named *_NNNNNN.* or *.NNNNNN.* within frames."""
    sizes = {}
    for path in Path(folder).rglob("*"):
        if not path.is_file():
            continue
        digits = "".join(c if c.isdigit() else " " for c in path.name).split()
        number = next((int(d) for d in reversed(digits) if len(d) >= 4), None)
        if number is not None and frames[0] <= number <= frames[1]:
            sizes[number] = sizes.get(number, 0) + path.stat().st_size
    return sizes


def _row(stage, frames, per_frame, wall, cpu, rss, particles, note="", slowest=None, extra=None):
    target = TARGETS.get(stage)
    slow_target = SLOWEST_TARGETS.get(stage)
    rss_target = RSS_TARGET_GIB.get(stage)
    meets = None
    if target is not None:
        meets = bool(per_frame <= target)
        if slow_target is not None and slowest is not None:
            meets = meets and slowest <= slow_target
        if rss_target is not None and rss is not None:
            meets = meets and rss / 2**30 <= rss_target
    row = {"stage": stage, "frames": frames, "s_per_frame": per_frame, "slowest_s": slowest,
           "command_wall_s": wall, "cpu_s": cpu, "cpu_s_per_frame": None if cpu is None else cpu / max(frames, 1),
           "peak_rss_gib": None if rss is None else rss / 2**30, "particles_last": particles,
           "target_s_per_frame": target, "meets_target": meets, "note": note}
    row.update(extra or {})
    return row


def _sim_rows(rec, wall, cpu, rss, source):
    steps = [m["seconds"] for f, m, _, _ in rec[1:]]
    substeps = [m.get("substeps", 0) for f, m, _, _ in rec[1:]]
    counts = [c for _, _, c, _ in rec]
    return _row("sim", len(steps), statistics.median(steps), wall, cpu, rss, counts[-1],
                f"{source}; substeps {min(substeps)}-{max(substeps)}; water {min(counts):,}-{max(counts):,} "
                f"(peak {max(counts):,})", slowest=max(steps),
                extra={"water_peak": max(counts), "bytes_per_particle": bytes_per_particle(rec)})


def foam_frame_seconds(folder, rec):
    """{frame: seconds} the foam pass spent on each frame with its writes (the manifest's
    ``wall_seconds``), else the frame's own ``seconds`` (passes before that was recorded)."""
    try:
        diag = json.loads((Path(folder) / "manifest.json").read_text()).get("diagnostics") or {}
    except (OSError, ValueError):
        diag = {}
    return {f: float((diag.get(str(f)) or {}).get("wall_seconds", m["seconds"])) for f, m, _, _ in rec}


def _foam_rows(rec, window, wall, cpu, rss, seconds):
    rows = []
    steps = [seconds[f] for f, m, _, _ in rec[1:]]
    born = sum(m.get("born", 0) for _, m, _, _ in rec)
    counts = [c for _, _, c, _ in rec]
    peak_at = rec[int(np.argmax(counts))][0]
    alive = counts[-1]
    extra = {"foam_peak": max(counts), "foam_peak_frame": peak_at, "foam_born": born,
             "foam_dissolved": born - alive, "bytes_per_particle": bytes_per_particle(rec)}
    rows.append(_row("foam", len(steps), statistics.median(steps), wall, cpu, rss, alive,
                     f"{born:,} born, {born - alive:,} dissolved over {len(rec)} frames; peak {max(counts):,} "
                     f"at frame {peak_at}", slowest=max(steps), extra=extra))
    # the frames that move foam (the previous frame had some): the motion's cost is in these
    moving = [(f, m) for (f, m, _, _), (_, _, before, _) in zip(rec[1:], rec[:-1]) if before > 0]
    if moving:
        sec = [seconds[f] for f, _ in moving]
        rows.append(_row("foam (moving)", len(sec), statistics.median(sec), wall, cpu, rss, alive,
                         "frames with foam to move", slowest=max(sec)))
    if window[0] > rec[0][0]:
        inside = [(f, m, c) for f, m, c, _ in rec if window[0] <= f <= window[1]]
        sec = [seconds[f] for f, _, _ in inside]
        sub = [(m.get("stages", {}).get("motion") or {}).get("mean_substeps", 0.0) for _, m, _ in inside]
        wrec = [r for r in rec if window[0] <= r[0] <= window[1]]
        rows.append(_row("foam (window)", len(sec), statistics.median(sec), wall, cpu, rss, alive,
                         f"frames {window[0]}-{window[1]}: foam {min(c for *_, c in inside):,}-"
                         f"{max(c for *_, c in inside):,}, mean substeps per particle "
                         f"{min(sub):.2f}-{max(sub):.2f}", slowest=max(sec),
                         extra={"bytes_per_particle": bytes_per_particle(wrec)}))
    return rows


def run(args):
    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
    bad = [s for s in stages if s not in STAGES]
    if bad:
        raise SystemExit(f"--stages: unknown stage {bad[0]!r} (choose from {', '.join(STAGES)})")
    first, last, window = parse_frames(args.frames)
    env = dict(os.environ)
    if args.threads:
        env["NUMBA_NUM_THREADS"] = str(args.threads)
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.mkdtemp(prefix="foamfx-bench-scene-")
        out = Path(tmp)
    out.mkdir(parents=True, exist_ok=True)
    fx = _foamfx()
    precision = ["--cache-precision", args.cache_precision] if args.cache_precision else []
    sets = [item for value in args.set for item in ("--set", value)]
    rows = []
    load_before = os.getloadavg()
    span = f"{window[0]}:{window[1]}"
    try:
        if args.water is not None:
            water = args.water.resolve()
            water = water if (water / "manifest.json").exists() and not (water / "water").is_dir() else water / "water"
            if not (water / "manifest.json").exists():
                raise SystemExit(f"--water: {args.water}: no water cache there (manifest.json)")
            link = out / "water"
            if link.resolve() != water:
                if link.is_symlink():
                    link.unlink()
                elif link.exists():
                    raise SystemExit(f"--out: {out}/water exists and is not --water")
                link.symlink_to(water, target_is_directory=True)
            rec = frame_records(water, (first, last))
            if len(rec) < last - first + 1:
                raise SystemExit(f"--water: {water} has {len(rec)} of frames {first}..{last}")
            rows.append(_sim_rows(rec, None, None, None, "from the cache"))
        elif "sim" in stages:
            wall, cpu, rss = run_stage(fx + ["sim", str(args.scene), "--preset", args.preset, "--out", str(out),
                                             "--frames", f"{first}:{last}", "--quiet", "--force", *precision], env)
            rows.append(_sim_rows(frame_records(out / "water"), wall, cpu, rss,
                                  "wall includes start-up, seeding and writing"))
        if "foam" in stages:
            wall, cpu, rss = run_stage(fx + ["foam", str(args.scene), "--preset", args.preset, "--water",
                                             str(out / "water"), "--out", str(out), "--frames", f"{first}:{last}",
                                             "--quiet", "--force", *precision, *sets], env)
            rec = frame_records(out / "foam")
            rows += _foam_rows(rec, window, wall, cpu, rss, foam_frame_seconds(out / "foam", rec))
        n_frames = window[1] - window[0] + 1
        points = sum(c for _, _, c, _ in frame_records(out / "water", window))
        if (out / "foam").is_dir():
            points += sum(c for _, _, c, _ in frame_records(out / "foam", window))
        if "export" in stages:
            for sub in ("usd", "vdb"):
                shutil.rmtree(out / sub, ignore_errors=True)
            wall, cpu, rss = run_stage(fx + ["export", str(out), "--frames", span, "--quiet", "--force"], env)
            usd = sum(_folder_bytes(out / "usd", window).values())
            vdb = sum(_folder_bytes(out / "vdb", window).values())
            rows.append(_row("export", n_frames, wall / n_frames, wall, cpu, rss, None,
                             f"USD + VDB of frames {span}, command wall / frames; {points / n_frames:,.0f} "
                             "points per frame", extra={"points_per_frame": points / n_frames,
                                                        "usd_bytes_per_point": usd / points if points else None,
                                                        "vdb_bytes_per_frame": vdb / n_frames}))
        if "render" in stages:
            if (out / "render").exists():
                shutil.rmtree(out / "render")
            wall, cpu, rss = run_stage(fx + ["render", str(out), "--out", str(out / "render"), "--size",
                                             args.render_size, "--frames", span, "--no-video", "--quiet"], env)
            rows.append(_row("render", n_frames, wall / n_frames, wall, cpu, rss, None,
                             f"{args.render_size}, water + foam, frames {span}, command wall / frames"))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    load_after = os.getloadavg()
    for r in rows:
        r["scene"] = Path(args.scene).stem
        r["preset"] = args.preset
        r["load_avg_1min_before"] = round(load_before[0], 2)
        r["load_avg_1min_after"] = round(load_after[0], 2)
    return rows
