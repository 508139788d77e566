"""Preview renderer speed: projection, depth sort and splatting of one frame.

Particles fill a water-like slab seen by a camera like the manifests' default
one; all of them are inside the view. Stage times are medians over
``--repeat`` frames after one warm-up frame (which also compiles the kernels).
Target: 5 M particles at 1920 x 1080 in <= 1 s per frame on 2 cores.

Stages (see foamfx/render/splat.py): ``project`` (matrices, pixel, depth),
``bin`` (particles copied into 32 x 32 pixel screen tiles), ``sort`` (each
tile back to front: radix sort on the float32 depth, ties by layer and id),
``splat`` (Eq. 16 per tile). ``cpu_s`` is process CPU time summed over all
threads: on a shared machine it is the steadier number, wall ~ cpu / threads
when the cores are free.
"""

import statistics

import numpy as np

DESCRIPTION = "ray-splat preview: project + depth sort + splat of N particles (target 5 M @ 1080p <= 1 s)"
STAGES = ("project", "bin", "sort", "splat")


def add_arguments(parser):
    parser.add_argument("--particles", type=int, default=5_000_000, help="particles per frame (default 5 M)")
    parser.add_argument("--size", default="1920x1080", help="image size WxH (default 1920x1080)")
    parser.add_argument("--repeat", type=int, default=5, help="timed frames (default 5)")
    parser.add_argument("--footprint", choices=("fixed", "radius"), default="fixed")
    parser.add_argument("--color-by", action="store_true", help="per-particle colours (as --color-by)")
    parser.add_argument("--opacity", action="store_true",
                        help="per-particle opacity, as fading foam (uniform in 0..1, a tenth exactly 0)")
    parser.add_argument("--threads", type=int, default=0, help="numba threads (default: numba's default)")


def make_particles(n, seed=0):
    """(n, 3) float32 positions in a 2 x 0.6 x 2 m slab with a wave on top, and shuffled int64 ids."""
    rng = np.random.default_rng(seed)
    p = rng.uniform((0.0, 0.0, 0.0), (2.0, 0.6, 2.0), (n, 3))
    p[:, 1] *= 0.7 + 0.3 * np.sin(3.0 * p[:, 0]) * np.cos(2.0 * p[:, 2])
    ids = rng.permutation(n).astype(np.int64)
    return p.astype(np.float32), ids


def run(args):
    import numba

    from foamfx.world.camera import Camera
    from foamfx.render.job import parse_size
    from foamfx.render.colormap import ALPHA, WATER_COLOR, blue_green_red
    from foamfx.render.render import Layer, Workspace, splat_layers

    if args.threads:
        numba.set_num_threads(args.threads)
    width, height = parse_size(args.size)
    positions, ids = make_particles(args.particles)
    colors = np.asarray(WATER_COLOR, np.float32)
    if args.color_by:
        colors = blue_green_red(positions[:, 1], 0.0, 0.6)
    camera = Camera("bench", (1.0, 1.4, 4.2), (1.0, 0.3, 1.0), (0.0, 1.0, 0.0), 40.0)
    opacity = None
    if args.opacity:
        rng = np.random.default_rng(1)
        opacity = np.where(rng.uniform(size=len(ids)) < 0.1, 0.0, rng.uniform(size=len(ids))).astype(np.float32)
    layer = Layer(positions, ids, colors, ALPHA, radius=0.005, opacity=opacity)
    workspace = Workspace()  # reused across frames, as `foamfx render` does
    splat_layers([layer], camera, width, height, footprint=args.footprint, workspace=workspace)  # warm-up
    runs = []
    image = None
    for _ in range(max(1, args.repeat)):
        timings = {}
        image = splat_layers([layer], camera, width, height, footprint=args.footprint, timings=timings,
                             workspace=workspace)
        runs.append(timings)
    covered = float((image.max(axis=2) > 0).mean())
    base = {"particles": args.particles, "size": f"{width}x{height}", "footprint": args.footprint,
            "colors": "per particle" if args.color_by else "per layer", "opacity": bool(args.opacity),
            "threads": numba.get_num_threads()}
    rows = []
    for k in STAGES:
        rows.append(dict(base, stage=k, median_s=statistics.median(t[k] for t in runs),
                         min_s=min(t[k] for t in runs), cpu_s=statistics.median(t[k + "_cpu"] for t in runs)))
    wall = [sum(t[k] for k in STAGES) for t in runs]
    cpu = [sum(t[k + "_cpu"] for k in STAGES) for t in runs]
    rows.append(dict(base, stage="total", median_s=statistics.median(wall), min_s=min(wall),
                     cpu_s=statistics.median(cpu), covered_fraction=round(covered, 3), target_s=1.0,
                     meets_target=statistics.median(wall) <= 1.0))
    return rows
