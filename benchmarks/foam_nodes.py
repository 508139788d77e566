"""Foam births by criterion against the projective space's node count, over one picture.

The same water cache and the same picture (``W x H`` pixels, the same camera)
sampled by nodes at spacings 4, 2 and 1 px (200 x 150 / 4, 400 x 300 / 2,
800 x 600 / 1 for an 800 x 600 picture). Per run: water nodes, C and C* nodes
(summed over the frames), C* / C, births in C* ("wave", Eq. 10) and in C minus
C* ("surface"), and the share of births with no water particle within h of
them (h = ``foam.motion.support`` dx). Births only (no motion), so each row is
the birth stage alone. The water cache is given with ``--water`` (a simulated
dam break: ``foamfx sim houdini_style_scenes/dam_break.toml --preset preview
--frames 1:25 --out OUT``); its frame accelerations are used as cached.
"""

import numpy as np

DESCRIPTION = "foam births by criterion vs node count over one picture (a water cache)"


def add_arguments(parser):
    parser.add_argument("--water", required=True, help="water cache folder (OUT or OUT/water)")
    parser.add_argument("--scene", default="houdini_style_scenes/dam_break.toml", help="scene of [foam]")
    parser.add_argument("--preset", default=None)
    parser.add_argument("--frames", default="2:25", help="frames A:B (default 2:25)")
    parser.add_argument("--step", type=int, default=1, help="every STEP-th frame of --frames")
    parser.add_argument("--picture", type=int, nargs=2, default=[800, 600], help="picture W H, px")
    parser.add_argument("--spacings", type=float, nargs="+", default=[4.0, 2.0, 1.0])
    parser.add_argument("--set", dest="sets", action="append", default=[], help="foam.KEY=VALUE")


def births_near_water(x, water_x, h):
    """(n,) bool: a water particle lies within ``h`` of each point (the shared hash grid)."""
    from foamfx.kernels import hashgrid

    if len(x) == 0:
        return np.zeros(0, dtype=bool)
    grid = hashgrid.build(np.ascontiguousarray(water_x, dtype=np.float64), h)
    return hashgrid.count_neighbours(grid, np.ascontiguousarray(x, dtype=np.float64), h) > 0


def measure(water, frames, settings, camera, spacing, picture, seed=0):
    from foamfx.foam.birth import Birth
    from foamfx.foam.context import context_from_water
    from foamfx.foam.water import WaterFrame
    from foamfx.foam.foam_pass import _water_density

    nodes = [int(round(picture[0] / spacing)), int(round(picture[1] / spacing))]
    params = settings.params.model_copy(update={"nodes": nodes, "spacing": float(spacing)})
    ctx = context_from_water(water, params, camera, with_colliders=False)
    birth = Birth(ctx, _water_density(water.manifest))
    rng = np.random.default_rng(seed)
    h = float(params.motion.support) * ctx.dx
    row = {"nodes": f"{nodes[0]}x{nodes[1]}", "spacing": spacing, "water_nodes": 0, "C_nodes": 0,
           "C_star_nodes": 0, "born_wave": 0, "born_surface": 0, "far_from_water": 0}
    for f in frames:
        frame = WaterFrame.from_cache_frame(water[f])
        born, stats = birth.emit(frame, ctx, rng, 0, f)
        for k in ("water_nodes", "C_nodes", "C_star_nodes", "born_wave", "born_surface"):
            row[k] += stats[k]
        row["far_from_water"] += int((~births_near_water(born.x, frame.x, h)).sum())
    row["C_star_over_C"] = row["C_star_nodes"] / max(row["C_nodes"], 1)
    total = row["born_wave"] + row["born_surface"]
    row["born"] = total
    row["near_water"] = 1.0 - row["far_from_water"] / max(total, 1)
    return row


def run(args):
    from foamfx.world.camera import select_camera
    from foamfx.foam.foam_pass import open_water
    from foamfx.foam.settings import load_settings
    from foamfx.core.frames import parse_frames, select_frames

    water = open_water(args.water)
    settings = load_settings(args.scene, args.preset, args.sets)
    frames = select_frames(water.frames, parse_frames(args.frames))[::args.step]
    camera = select_camera({"cameras": settings.cameras, "domain": water.manifest.get("domain"),
                            "up_axis": water.manifest.get("up_axis", "Y")}, settings.params.camera,
                           args.picture[0] / args.picture[1], args.scene)
    rows = [measure(water, frames, settings, camera, s, args.picture) for s in args.spacings]
    ref = rows[len(rows) // 2]
    for r in rows:
        for k in ("born_wave", "born_surface"):
            r[f"{k}_vs_mid"] = r[k] / max(ref[k], 1) - 1.0
    return rows
