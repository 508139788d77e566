"""Import benchmark: ``foamfx import`` of N frames of 1 M points from USD, omega included.

A synthetic liquid (a jittered 100^3 lattice, 2 cm apart, in a swirling
shear flow moved by its own velocity) is written as one USD layer per frame
with UsdGeomPoints positions, velocities and ids, as Houdini writes a
particle cache. One short import first warms numba's on-disk cache and the
page cache; then each case imports the N frames into a fresh folder.
Reported per case: wall seconds per frame (the run's total over N; the
first frame also estimates the spacing), CPU seconds per frame (all threads:
on an idle machine with that many cores the wall time is about CPU / cores),
the mean seconds of each stage per frame, and the machine's 1-minute load
average before and after (the benchmark machine is shared).

Target: <= 1 s per frame of 1 M points on 2 cores, omega included.
"""

import os
import shutil
import tempfile
import time
from pathlib import Path

DESCRIPTION = "foamfx import of N frames of 1 M USD points (ids, velocities), omega by torque and vorticity"
TARGET_S_PER_FRAME = 1.0


def add_arguments(parser):
    parser.add_argument("--points", type=int, default=1_000_000, help="points per frame")
    parser.add_argument("--frames", type=int, default=5, help="frames to import")
    parser.add_argument("--cases", default="torque,vorticity",
                        help="comma list of torque, vorticity, torque-no-ids (ids matched)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the files (default: a temp folder)")


def synthetic_frames(n_points, frames, fps=24.0, spacing=0.02, seed=0):
    """[(positions, velocities) float32] per frame: a jittered lattice in a swirl plus shear."""
    import numpy as np

    side = int(round(n_points ** (1.0 / 3.0)))
    rng = np.random.default_rng(seed)
    g = np.arange(side) * spacing
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x[:n_points] + rng.uniform(-0.15, 0.15, (min(n_points, x.shape[0]), 3)) * spacing
    centre = x.mean(axis=0)
    out = []
    for _ in range(frames):
        r = x - centre
        v = np.stack([-2.0 * r[:, 2] + 0.5 * r[:, 1], 0.3 * np.sin(4.0 * r[:, 0]), 2.0 * r[:, 0]], axis=1)
        out.append((x.astype(np.float32), v.astype(np.float32)))
        x = x + v / fps
    return out


def write_layers(folder, frames_data, with_ids=True):
    from pxr import Usd, UsdGeom, Vt
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    for k, (x, v) in enumerate(frames_data):
        stage = Usd.Stage.CreateNew(str(folder / f"fluid.{k + 1:04d}.usdc"))
        stage.SetTimeCodesPerSecond(24.0)
        pts = UsdGeom.Points.Define(stage, "/fluid")
        pts.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(x), k + 1)
        pts.CreateVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(v), k + 1)
        if with_ids:
            pts.CreateIdsAttr().Set(Vt.Int64Array.FromNumpy(np.arange(x.shape[0], dtype=np.int64)), k + 1)
        stage.GetRootLayer().Save()


def run(args):
    from foamfx.importer.convert import import_sequence

    tmp = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="foamfx-bench-import-"))
    try:
        data = synthetic_frames(args.points, args.frames)
        write_layers(tmp / "src", data)
        if "torque-no-ids" in args.cases:
            write_layers(tmp / "src_noids", data, with_ids=False)
        del data
        import_sequence(str(tmp / "src" / "fluid.####.usdc"), tmp / "warm", frames=(1, 2), quiet=True)
        import_sequence(str(tmp / "src" / "fluid.####.usdc"), tmp / "warm", frames=(1, 2), omega="vorticity",
                        quiet=True, force=True)
        rows = []
        for case in args.cases.split(","):
            method = "vorticity" if case == "vorticity" else "torque"
            src = tmp / ("src_noids" if case == "torque-no-ids" else "src") / "fluid.####.usdc"
            shutil.rmtree(tmp / case, ignore_errors=True)
            load0 = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), time.process_time()
            summary = import_sequence(str(src), tmp / case, omega=method, quiet=True)
            seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
            n = summary["written"]
            # CPU seconds per frame over the cores: what the wall time would be on an idle 2-core machine
            row = {"case": case, "points": args.points, "frames": n, "s_per_frame": seconds / n,
                   "cpu_s_per_frame": cpu / n, "target_s": TARGET_S_PER_FRAME}
            row.update({f"{k}_s": v / n for k, v in summary["stage_seconds"].items()})
            row.update({"load_before": load0, "load_after": os.getloadavg()[0]})
            rows.append(row)
        return rows
    finally:
        if not args.out:
            shutil.rmtree(tmp, ignore_errors=True)
