"""Foam birth for one frame (paper §3.1): where the time goes, by stage.

Synthetic water, so any size can be timed without simulating it: a 1 x 0.4 x
1 m tank filled on a jittered lattice (spacing from the particle count, radius
half of it, as the FLIP seeding gives), its surface a standing wave, velocities
of that wave (up to ~2 m/s at the crests) and an acceleration d that is large
near the crests, so C covers about a third of the water seen. The camera is the
dam break's ``main`` (``--views main``: water on ~25 % of the nodes) or a
close one looking down into the tank (``close``: ~80 %), the projective space
the paper's 400 x 300 nodes at h = 2. Stages (one frame of :meth:`foamfx.foam.birth.Birth.emit`):

    depth        Eqs. (1)-(5): projection and depth buffer, each thread a block of
                 particles into maps of its own (parallel)
    merge        the threads' maps into one (parallel over rows)
    gather       D from the nearest particles
    curvature    distance map, curvature flow Eq. (9) x iterations, F
    triangulate  marching squares of C* and C minus C* (two passes)
    emission     back to 3D Eqs. (7)-(8), Weber counts, samples, ids

Times are medians over ``--repeat`` frames after one warm-up (compilation);
``load_avg`` is the machine's 1-minute load when the row was timed (on a
shared machine a load above the core count stretches every number). The
target is <= 0.5 s per frame for 2.5 M particles on 2 cores.
"""

import os
import statistics
import time

import numpy as np

DESCRIPTION = "foam birth per frame by stage (synthetic water, 400 x 300 nodes)"
STAGES = ("depth", "merge", "gather", "curvature", "triangulate", "emission")
#: camera (position, look_at) per view
VIEWS = {"main": ((1.9, 1.1, 2.1), (0.5, 0.25, 0.5)), "close": ((0.5, 0.9, 1.25), (0.5, 0.3, 0.5))}


def add_arguments(parser):
    parser.add_argument("--sizes", type=float, nargs="+", default=[0.25e6, 1e6, 2.5e6],
                        help="water particle counts (default 0.25M 1M 2.5M)")
    parser.add_argument("--repeat", type=int, default=5, help="timed frames (default 5)")
    parser.add_argument("--nodes", type=int, nargs=2, default=[400, 300], help="projective nodes N_x N_y")
    parser.add_argument("--views", nargs="+", choices=sorted(VIEWS), default=["main", "close"],
                        help="main: the dam break's camera (water on ~25%% of the nodes); close: water "
                             "on ~80%% of them")


def synthetic_water(count, seed=0):
    """A WaterFrame of about ``count`` particles and their radius (m)."""
    from foamfx.foam.water import WaterFrame

    rng = np.random.default_rng(seed)
    size = np.array([1.0, 0.45, 1.0])
    spacing = (0.4 / count) ** (1.0 / 3.0)
    axes = [np.arange(0.5 * spacing, s, spacing) for s in size]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    x += (rng.random(x.shape) - 0.5) * 0.3 * spacing
    k = 2.0 * np.pi / 0.5
    surface = 0.4 + 0.04 * np.sin(k * x[:, 0]) * np.cos(0.5 * k * x[:, 2])
    below = x[:, 1] < surface
    x, depth = x[below], (surface - x[:, 1])[below]
    decay = np.exp(-k * depth)
    v = np.stack([1.5 * np.cos(k * x[:, 0]) * decay, 1.2 * np.sin(k * x[:, 0]) * decay,
                  0.3 * np.sin(0.5 * k * x[:, 2]) * decay], -1)
    d = 12.0 * decay * (1.0 + np.sin(k * x[:, 0] + 1.0)) * (1.0 + 0.3 * rng.random(len(x)))
    n = len(x)
    water = WaterFrame(frame=2, time=1.0 / 30.0, id=np.arange(n, dtype=np.int64), x=np.ascontiguousarray(x),
                       v=v, omega=np.zeros((n, 3)), acceleration=d)
    return water, 0.5 * spacing


def context(radius, nodes, view="main"):
    from foamfx.world.camera import Camera
    from foamfx.foam.context import FoamContext
    from foamfx.scene.foam import FoamSection

    camera = Camera(view, *VIEWS[view], (0.0, 1.0, 0.0), 40.0)
    params = FoamSection(nodes=list(nodes))
    return FoamContext(params=params, camera=camera, width=nodes[0] * 2, height=nodes[1] * 2, fps=30.0,
                       dx=4.0 * radius, particle_radius=radius, particle_mass=1000.0 * (2 * radius) ** 3,
                       gravity=np.array([0.0, -9.81, 0.0]), lower=np.zeros(3), upper=np.ones(3))


def run(args):
    import numba

    from foamfx.foam.birth import Birth

    rows = []
    for size, view in [(s, v) for s in args.sizes for v in args.views]:
        water, radius = synthetic_water(int(size))
        ctx = context(radius, args.nodes, view)
        birth = Birth(ctx)
        birth.emit(water, ctx, np.random.default_rng(0), 0, 2)  # warm-up: compilation, first touch
        totals, parts, stats = [], [], None
        for r in range(args.repeat):
            t0 = time.perf_counter()
            _, stats = birth.emit(water, ctx, np.random.default_rng(r), 0, 2)
            totals.append(time.perf_counter() - t0)
            parts.append(stats["seconds"])
        row = {"particles": len(water), "view": view, "nodes": f"{args.nodes[0]}x{args.nodes[1]}",
               "threads": numba.get_num_threads(), "load_avg": round(os.getloadavg()[0], 2),
               "total_s": statistics.median(totals)}
        for stage in STAGES:
            row[f"{stage}_s"] = statistics.median(p.get(stage, 0.0) for p in parts)
        row["water_nodes"] = stats["water_nodes"]
        row["C_nodes"] = stats["C_nodes"]
        row["born"] = stats["born"]
        row["ns_per_particle"] = 1e9 * row["total_s"] / len(water)
        rows.append(row)
    return rows
