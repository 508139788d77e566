"""Foam motion stage: advection with Eq. (15) for millions of foam particles over synthetic water.

The paper's largest scene (Table 2, Fig. 13) has 3.5 M foam over 1.7 M water;
Fig. 10 has 3.1 M over 2.5 M. The water here is a 2 x 2 x 2 jittered block
(8 per cell) of N_w particles in a swirl with noise and random omega, its
ids shuffled between the two frames (so matching by id does real work); the
foam sits in a band of +-1.5 dx around the water's top surface, where foam
lives. Per substep, where the time goes (medians over ``--repeat``):
``interpolate`` (water to the substep time, by id: positions and the packed
rows the pass reads, in buffers kept from substep to substep as ``advance``
keeps them), ``grid`` (hash grid over the water), ``sample`` (the fused foam-water pass with Eq. 15), ``integrate``
(types), ``substep`` (their sum: one substep with ``integrator = "euler"``),
``substep_heun`` (plus the predictor's integration: the default; its sample
is the next substep's start, so it costs no extra sample);
``substep_cpu_per_thread_s`` is the process CPU time of a substep divided
by the thread count (median; ``_min_s`` the least contended repeat): on a
shared, loaded machine it is closer to what the substep takes on idle cores
than the wall time (with one thread it matched the quiet-machine wall time
of two: 4.9 CPU s against 2 x 2.48 s for the code before the half-cell
pass); ``water_cpu_per_thread_s`` (interpolate + grid), ``sample_cpu_per_thread_s``
and ``integrate_cpu_per_thread_s`` split it by stage; ``load_average_start``
and ``load_average`` (at the end) say how shared the machine was.
``frame_euler_s`` / ``frame_heun_s`` are one whole :func:`advance` (id
matching, visit order and the end-of-frame attribute pass included) at
``--substeps`` substeps.

The foam rows are put in half-cell order on the grid at s = 0 and sampled on
the grid at s = 0.5, as ``advance`` does within a frame (the grid's cells sit
on a fixed lattice, so the order stays valid).

``python -m benchmarks foam_source`` measures the advection-source decision (docs/foam_motion.md):
the base velocity at foam from the water particles through the hash grid
(foamfx) against a grid velocity (trilinear particle-to-grid splat, then
trilinear interpolation), both against the analytic field the water carries,
in the bulk and at the free surface, with their costs.
"""

import os
import statistics
import time

import numpy as np

DESCRIPTION = "foam motion: advection + Eq. (15) for N_f foam over N_w water, per substep"


def add_arguments(parser):
    parser.add_argument("--water", type=float, nargs="+", default=[0.25e6, 2.5e6],
                        help="water particle counts (default 0.25 M and 2.5 M)")
    parser.add_argument("--foam-ratio", type=float, default=1.4, help="foam per water particle (3.5 M / 2.5 M)")
    parser.add_argument("--repeat", type=int, default=5, help="timed substeps (default 5)")
    parser.add_argument("--substeps", type=int, default=2, help="substeps of the timed frame")
    parser.add_argument("--alpha", type=float, default=10.0)


def swirl(x):
    """The analytic water velocity (m/s): a swirl about the block's vertical axis plus a shear."""
    c = x - np.array([0.5, 0.0, 0.5])
    return np.stack([-2.0 * c[:, 2] + 0.3 * x[:, 1], 0.2 * np.sin(6.0 * x[:, 0]), 2.0 * c[:, 0]], axis=1)


def water_block(count, seed=0):
    """(dx, x (n, 3), top y): a block of ~count particles, 8 per cell, 1 m wide, 0.4 m tall."""
    cells = count / 8.0
    dx = (1.0 * 0.4 * 1.0 / cells) ** (1.0 / 3.0)
    n = [int(round(1.0 / dx)), int(round(0.4 / dx)), int(round(1.0 / dx))]
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 1, 3)
    octants = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), -1).reshape(1, 8, 3)
    x = (grid + 0.25 + 0.5 * octants).reshape(-1, 3).astype(np.float64)
    x = (x + 0.3 * (rng.random(x.shape) - 0.5) * 0.5) * dx
    return dx, x, n[1] * dx


def scene(count, foam_ratio, alpha, substeps, seed=0):
    from foamfx.world.camera import Camera
    from foamfx.foam.context import FoamContext
    from foamfx.scene.foam import FoamSection
    from foamfx.foam.state import FoamParticles
    from foamfx.foam.water import WaterFrame

    dx, x, top = water_block(count, seed)
    n = x.shape[0]
    rng = np.random.default_rng(seed + 1)
    fps = 30.0
    v = swirl(x) + rng.normal(0.0, 0.05, x.shape)
    omega = rng.normal(0.0, 5.0, x.shape)
    ids = np.arange(n, dtype=np.int64)
    perm = rng.permutation(n)
    prev = WaterFrame(1, 0.0, ids, x, v, omega, np.zeros(n))
    x1 = x + v / fps
    next_ = WaterFrame(2, 1.0 / fps, ids[perm], x1[perm], v[perm], omega[perm], np.zeros(n))
    nf = int(foam_ratio * n)
    foam = FoamParticles.empty(nf)
    foam.x[:, 0] = rng.random(nf)
    foam.x[:, 2] = rng.random(nf)
    foam.x[:, 1] = top + rng.uniform(-1.5, 1.5, nf) * dx
    foam.lifespan[:] = 5.0
    params = FoamSection.model_validate({"motion": {"alpha": alpha, "min_substeps": substeps,
                                                    "max_substeps": substeps}})
    cam = Camera("bench", (0.5, 1.5, 2.5), (0.5, 0.2, 0.5), (0.0, 1.0, 0.0), 40.0)
    ctx = FoamContext(params, cam, 800, 600, fps, dx, 0.25 * dx, 1000.0 * dx ** 3 / 8.0,
                      np.array([0.0, -9.81, 0.0]), np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]))
    return ctx, prev, next_, foam


def time_substeps(ctx, prev, next_, foam, repeat):
    import numba

    from foamfx.foam import spin_transfer as transfer, types
    from foamfx.foam.water_field import WaterBetween
    from foamfx.foam.motion import kernel_support

    h = kernel_support(ctx)
    w_full = types.full_weight(h, ctx.dx, ctx.dim)
    between = WaterBetween(prev, next_, h, scratch={})
    # advance() keeps the foam rows in cell order over a frame: do the same
    from foamfx.foam.motion import permute_rows

    permute_rows(foam, between.field(0.0).visit_order(foam.x))
    out = transfer.Sample.empty(len(foam))
    names = ("interpolate", "grid", "order", "sample", "integrate")
    rows = {k: [] for k in names}
    cpu_rows = {k: [] for k in ("water", "sample", "integrate")}
    cpu = []
    for k in range(repeat + 1):
        timings = {}
        c0 = time.process_time()
        field = between.field(0.5, timings, scratch=True)
        c_field = time.process_time()
        t0 = time.perf_counter()
        visit = field.visit_order(foam.x)  # the sort's cost, once per frame in advance()
        t1 = time.perf_counter()
        visit = np.arange(len(foam), dtype=np.int64)
        c_sample = time.process_time()
        transfer.sample(foam.x, foam.v, field, ctx.params.motion, w_full, visit=visit, out=out)
        t2 = time.perf_counter()
        c_integrate = time.process_time()
        types.integrate(foam.x, foam.v, foam.foam_type, out, 0.0, ctx, h)  # dt = 0: same work, foam stays put
        t3 = time.perf_counter()
        c1 = time.process_time()
        if k == 0:
            continue  # warm-up (compilation)
        rows["interpolate"].append(timings["interpolate"] + timings["gather"])
        rows["grid"].append(timings["grid"])
        rows["order"].append(t1 - t0)
        rows["sample"].append(t2 - t1)
        rows["integrate"].append(t3 - t2)
        cpu_rows["water"].append(c_field - c0)
        cpu_rows["sample"].append(c_integrate - c_sample)
        cpu_rows["integrate"].append(c1 - c_integrate)
        cpu.append((c_field - c0) + (c1 - c_sample))
    med = {f"{k}_s": statistics.median(v) for k, v in rows.items()}
    med["substep_s"] = med["interpolate_s"] + med["grid_s"] + med["sample_s"] + med["integrate_s"]
    # CPU seconds of a substep over the threads: the wall time on an idle machine, about
    med["substep_cpu_per_thread_s"] = statistics.median(cpu) / numba.get_num_threads()
    # the least contended repeat: on a shared machine the closest to idle cores
    med["substep_cpu_per_thread_min_s"] = min(cpu) / numba.get_num_threads()
    # the same split in process CPU seconds over the threads (water = interpolate + grid)
    for name, values in cpu_rows.items():
        med[f"{name}_cpu_per_thread_s"] = statistics.median(values) / numba.get_num_threads()
    med["load_average"] = os.getloadavg()[0]
    med["match_s"] = between.match_seconds
    return med


def run(args):
    import numba

    from foamfx.foam import motion

    rows = []
    for count in args.water:
        ctx, prev, next_, foam = scene(int(count), args.foam_ratio, args.alpha, args.substeps)
        row = {"water": len(prev), "foam": len(foam), "alpha": args.alpha, "threads": numba.get_num_threads(),
               "load_average_start": os.getloadavg()[0]}
        row.update(time_substeps(ctx, prev, next_, foam, args.repeat))
        # Heun adds the predictor's integration (its sample is the next substep's start)
        row["substep_heun_s"] = row["substep_s"] + row["integrate_s"]
        for integrator in ("euler", "heun"):
            settings = ctx.params.model_copy(update={"motion": ctx.params.motion.model_copy(
                update={"integrator": integrator})})
            run_ctx = ctx.__class__(**{**ctx.__dict__, "params": settings})
            frames = []
            for _ in range(2):
                state = foam.__class__.from_arrays({k: a.copy() for k, a in foam.arrays().items()})
                t0 = time.perf_counter()
                stats = motion.advance(state, prev, next_, run_ctx)
                frames.append(time.perf_counter() - t0)
                del state
            row[f"frame_{integrator}_s"] = min(frames)
        row["frame_substeps"] = stats["substeps"]
        row["ns_per_foam_sample"] = 1e9 * row["sample_s"] / len(foam)
        rows.append(row)
        del foam, prev, next_
    return rows
