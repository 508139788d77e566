"""Angular-momentum stage in isolation: one substep of Eqs. (11)-(12), grid method.

Particles fill a 0.5 x 0.5 x 1 m block of a N^3 grid of a 1 m box (the 128^3
dam break's water at t = 0): 2 x 2 x 2 jittered seeds per cell, sorted by
grid cell as the FLIP solver keeps them, random velocities before and after
the substep. Two paths, same data, same process, so their ratio is
meaningful on a noisy machine:

- ``presorted``: what the solver runs: the solver's cell order is the
  lattice at support 2 dx, force and L update fused into the two passes;
- ``own_sort``: force pass, counting sort by lattice cell, sorted copies,
  the two passes, integration (any support, or unsorted particles).

Times are medians over ``--repeat`` substeps after one warm-up call.
"""

import statistics
import time

import numpy as np

DESCRIPTION = "angular-momentum stage alone: pre-sorted (solver) path vs own sort, N^3 block"


def add_arguments(parser):
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128], help="N of the N^3 grid")
    parser.add_argument("--repeat", type=int, default=9, help="timed substeps (default 9)")


def block(size, seed=0):
    """Positions (cell order), cell sort, and velocities before / after a substep."""
    from foamfx.kernels.angular_grid import CellSort
    from foamfx.kernels.hashgrid import counting_sort
    from foamfx.kernels.particles import cell_index

    dx = 1.0 / size
    half = size // 2
    rng = np.random.default_rng(seed)
    cells = np.stack(np.meshgrid(np.arange(half), np.arange(half), np.arange(size), indexing="ij"),
                     -1).reshape(-1, 1, 3)
    octants = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), -1).reshape(1, 8, 3)
    x = (cells + 0.25 + 0.5 * octants).reshape(-1, 3).astype(np.float64)
    x = (x + 0.15 * (rng.random(x.shape) - 0.5)) * dx
    dims = (size, size, size)
    keys = np.empty(len(x), dtype=np.int64)
    cell_index(x, np.zeros(3), dx, *dims, keys)
    start = np.empty(size ** 3 + 1, dtype=np.int64)
    order = np.empty(len(x), dtype=np.int64)
    counting_sort(keys, size ** 3, start, order)
    x = np.ascontiguousarray(x[order])
    v_before = rng.normal(0.0, 0.5, x.shape)
    v_after = v_before + rng.normal(0.0, 0.05, x.shape)
    return dx, x, v_before, v_after, CellSort(start, np.zeros(3), dx, dims)


def run(args):
    from foamfx.solver.angular import AngularMomentumStage

    rows = []
    for size in args.sizes:
        dx, x, v_before, v_after, cells = block(size)
        n = len(x)
        dt = 1.0 / 120.0
        dv_ext = np.array([0.0, -9.81 * dt, 0.0])
        stage = AngularMomentumStage(dx, 1000.0 * dx ** 3 / 8.0)
        L = np.zeros((n, 3))
        row = {"N": size, "particles": n}
        for path, use in (("presorted", cells), ("own_sort", None)):
            stage.step(x, v_before, v_after, dv_ext, dt, L, cells=use)  # warm-up, compiles
            seconds, parts = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                stage.step(x, v_before, v_after, dv_ext, dt, L, cells=use)
                seconds.append(time.perf_counter() - t0)
                parts.append(dict(stage.timings))
            row[f"{path}_s"] = statistics.median(seconds)
            for part in ("sort", "scatter", "gather"):
                row[f"{path}_{part}_s"] = statistics.median(p[part] for p in parts)
        row["presorted_ns_per_particle"] = 1e9 * row["presorted_s"] / n
        row["speedup"] = row["own_sort_s"] / row["presorted_s"]
        rows.append(row)
    return rows
