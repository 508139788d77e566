"""``foamfx wedge SCENE --water DIR --set KEY=V1,V2,... --out DIR``: foam wedges, rendered and compared."""

import sys
from pathlib import Path

from foamfx.cli.common import add_force, add_frames, add_quiet, add_threads, apply_threads
from foamfx.farm.client import add_farm_options


def register(sub):
    p = sub.add_parser("wedge", help="one foam pass per combination of settings, rendered, with a comparison "
                                     "sheet, MP4 grid and diagnostics table",
                       description="Runs a foam pass over the water cache for every combination of the --set "
                                   "values (each in OUT/NN_KEY=VALUE/foam with its own manifest), renders each, "
                                   "and writes OUT/comparison_sheet.png (one labelled panel per wedge), "
                                   "OUT/comparison.mp4 and OUT/wedges.json / .csv (foam count, clumping index, "
                                   "rotational energy). See docs/farm.md.")
    p.add_argument("scene", type=Path, metavar="SCENE", help="scene file with the [foam] section")
    p.add_argument("--water", type=Path, required=True, metavar="DIR", help="water cache: OUT or OUT/water")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the wedges and comparison")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2",
                   help="a foam key and its values, e.g. --set foam.motion.alpha=0,5,10 (repeatable: every "
                        "combination runs; a key's unique last part is enough, foam.alpha = foam.motion.alpha)")
    p.add_argument("--fixed", dest="fixed", action="append", default=[], metavar="KEY=VALUE",
                   help="a foam key set the same in every wedge (like foamfx foam --set)")
    p.add_argument("--preset", help="a [presets.NAME] of the scene")
    add_frames(p, "water frames of the foam passes and renders")
    p.add_argument("--size", default="480x270", metavar="WxH", help="panel size in pixels (default 480x270)")
    p.add_argument("--camera", metavar="NAME", help="render camera (default: the first of the manifest)")
    p.add_argument("--color-by", metavar="ATTR", help="colour the renders by an attribute (foamfx render)")
    p.add_argument("--sheet-frame", type=int, metavar="N", help="frame on the comparison sheet (default: the last)")
    p.add_argument("--no-video", action="store_true", help="no comparison MP4")
    add_force(p, "the wedges' foam passes and renders")
    add_threads(p)
    add_quiet(p)
    add_farm_options(p)
    p.set_defaults(func=_run)


def _run(args):
    from foamfx.farm.client import farm_client
    from foamfx.farm.wedge import SHEET_NAME, TABLE_CSV, run_wedges

    apply_threads(args)
    with farm_client(args, paths=[args.scene, args.water], outputs=[args.out]) as client:
        rows = run_wedges(args.scene, args.water, args.out, args.sets, preset=args.preset, frames=args.frames,
                          base_sets=args.fixed, force=args.force, quiet=args.quiet, client=client,
                          sheet_frame=args.sheet_frame, video=not args.no_video, size=args.size,
                          camera=args.camera, color_by=args.color_by)
    if not args.quiet:
        for r in rows:
            print(f"{r['label']}: {r['foam_count_final']} foam, clumping {_fmt(r['clumping_screen_mean'])}, "
                  f"rotational energy {_fmt(r['rotational_energy_final_J'], '.3g')} J", file=sys.stderr)
        print(f"foamfx wedge: {len(rows)} wedges; {args.out / SHEET_NAME}, {args.out / TABLE_CSV}", file=sys.stderr)
    return 0


def _fmt(value, spec=".2f"):
    return "-" if value is None else format(value, spec)
