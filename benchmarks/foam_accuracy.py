"""How far cheaper foam-motion settings move the foam from a fine reference, and what they save.

From a foam checkpoint of a finished pass (``OUT/foam/checkpoints/state_NNNNNN.npz``)
the same frames are run again under several ``foam.motion`` settings, each from the
same state with the same births (the births read only the water), and the foam at the
last frame is compared by id with a reference run of much smaller substeps:

    python -m benchmarks foam_accuracy --scene houdini_style_scenes/tornado.toml --preset paper \
        --water /work/paper_runs/tornado --foam /work/paper_runs/tornado/foam --start 111 --frames 10 \
        --variant "reference: cfl=0.25 max_substeps=64" --variant "default:" --variant "cfl2: cfl=2"

A variant is ``name: key=value ...`` over ``foam.motion``; the first is the reference.
Per variant: the median motion seconds per frame, the substeps, and against the reference
the position error of the particles alive in both (median, 95th percentile, max; in cells),
the share whose type differs and the population.
"""

import time
from pathlib import Path

import numpy as np

from foamfx.foam import dissolution, motion
from foamfx.foam.birth import Birth
from foamfx.foam.context import context_from_water
from foamfx.foam.foam_pass import _water_density, open_water
from foamfx.foam.settings import load_settings
from foamfx.foam.state import FoamParticles
from foamfx.foam.water import WaterFrame
from foamfx.io import checkpoints
from foamfx.world.camera import select_camera

DESCRIPTION = "foam motion settings against a fine reference from one checkpoint (error in cells, seconds)"


def _variant(text):
    name, _, rest = text.partition(":")
    sets = [f"foam.motion.{item}" for item in rest.split()]
    return name.strip(), sets


def _restore(path, rng):
    meta, arrays, _ = checkpoints.load(path, "foam_", FoamParticles.TRAILING)
    checkpoints.restore_rng(path, rng, meta["rng"])
    return FoamParticles.from_arrays(arrays), int(meta["next_id"])


def run_variant(scene, preset, sets, water, checkpoint, start, frames):
    """Advance the checkpoint's foam over ``frames`` water frames after ``start`` with ``sets``."""
    settings = load_settings(scene, preset, sets)
    params = settings.params
    width, height = params.nodes[0] * params.spacing, params.nodes[1] * params.spacing
    cam = select_camera({"cameras": settings.cameras or water.manifest.get("cameras") or [],
                         "domain": water.manifest.get("domain"), "up_axis": water.manifest.get("up_axis", "Y")},
                        params.camera, width / height, scene)
    ctx = context_from_water(water, params, cam)
    birth = Birth(ctx, _water_density(water.manifest))
    rng = np.random.default_rng(params.seed)
    foam, next_id = _restore(checkpoint, rng)
    prev = WaterFrame.from_cache_frame(water[start])
    seconds, substeps = [], []
    for f in range(start + 1, start + 1 + frames):
        now = WaterFrame.from_cache_frame(water[f])
        t0 = time.perf_counter()
        stats = motion.advance(foam, prev, now, ctx, rng)
        seconds.append(time.perf_counter() - t0)
        substeps.append(stats["mean_substeps"])
        dissolution.dissolve(foam, ctx, rng)
        born, _ = birth.emit(now, ctx, rng, next_id, f)
        foam.append(born)
        next_id += len(born)
        prev = now
    return foam, {"motion_seconds_median": float(np.median(seconds)), "motion_seconds": seconds,
                  "mean_substeps": float(np.mean(substeps)), "count": len(foam)}


def compare(foam, reference, dx):
    """Position error in cells and type disagreement of the ids alive in both."""
    common, a, b = np.intersect1d(foam.id, reference.id, assume_unique=True, return_indices=True)
    err = np.sqrt(((foam.x[a] - reference.x[b]) ** 2).sum(axis=1)) / dx
    return {"common": int(common.size),
            "error_cells_median": float(np.median(err)) if err.size else 0.0,
            "error_cells_p95": float(np.percentile(err, 95)) if err.size else 0.0,
            "error_cells_max": float(err.max()) if err.size else 0.0,
            "type_differs": float((foam.foam_type[a] != reference.foam_type[b]).mean()) if err.size else 0.0}


def add_arguments(parser):
    parser.add_argument("--scene", default="houdini_style_scenes/tornado.toml")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--water", help="the water cache (OUT or OUT/water) the foam pass read")
    parser.add_argument("--foam", help="the foam cache folder holding checkpoints/")
    parser.add_argument("--start", type=int, help="the checkpoint's frame")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--variant", action="append", help='"name: key=value ..." over foam.motion (first: the '
                        'reference)')


def run(args):
    if not (args.water and args.foam and args.start and args.variant):
        print("foam_accuracy: needs --water, --foam, --start and --variant (a finished pass with a checkpoint)")
        return []
    water = open_water(args.water)
    checkpoint = checkpoints.path_for(Path(args.foam), args.start)
    rows, reference = [], None
    for text in args.variant:
        name, sets = _variant(text)
        foam, stats = run_variant(args.scene, args.preset, sets, water, checkpoint, args.start, args.frames)
        if reference is None:
            reference = foam
        row = {"variant": name, "motion_s_median": stats["motion_seconds_median"],
               "motion_s_max": max(stats["motion_seconds"]), "mean_substeps": stats["mean_substeps"],
               "foam": stats["count"], **compare(foam, reference, water.dx)}
        print(row, flush=True)
        rows.append(row)
    return rows
