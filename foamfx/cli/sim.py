"""``foamfx sim SCENE --out DIR``."""

import sys

from foamfx.cli import common as cli_common


def register(sub):
    p = sub.add_parser("sim", help="simulate water into DIR/water (resumes unless --force)",
                       description="Simulate a scene into DIR/water. An existing cache of the same "
                                   "scene is resumed from its newest checkpoint.")
    p.add_argument("scene", metavar="SCENE", help="scene file (.toml), e.g. houdini_style_scenes/dam_break.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (the cache goes to DIR/water)")
    p.add_argument("--preset", metavar="NAME", help="a [presets.NAME] of the scene, e.g. tiny")
    cli_common.add_frames(p, "frames to simulate instead of the scene's scene.frames (an open end keeps the scene's)")
    cli_common.add_force(p, "an existing water cache")
    cli_common.add_no_preflight(p)
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    p.add_argument("--strict", action="store_true",
                   help="exit with status 3 after the first frame whose pressure solve did not converge "
                        "or that needed more than solver.max_substeps substeps (that frame is written)")
    p.add_argument("--checkpoint-every", type=int, metavar="N",
                   help="checkpoint every N frames (default: the scene's solver.checkpoint_every, 10)")
    p.add_argument("--checkpoint-seconds", type=float, metavar="S",
                   help="also checkpoint once S seconds of wall time have passed since the last one, "
                        "0 = never by time (default: solver.checkpoint_seconds, 300)")
    cli_common.add_precision_option(p)
    p.set_defaults(func=_run)


def _run(args):
    cli_common.apply_threads(args)
    from foamfx.core.frames import parse_frames
    from foamfx.solver.simulate import simulate

    frames = parse_frames(args.frames)
    summary = simulate(args.scene, args.out, preset=args.preset, frames=frames, force=args.force,
                       skip_preflight=args.no_preflight, quiet=args.quiet, strict=args.strict, checkpoint_every=args.checkpoint_every,
                       checkpoint_seconds=args.checkpoint_seconds, cache_precision=args.cache_precision)
    if not args.quiet:
        a, b = summary["frames"]
        failed = summary["failures"]
        note = ""
        if failed["pressure_unconverged_frames"] or failed["substeps_capped_frames"]:
            note = (f"; solver failures: pressure unconverged in {len(failed['pressure_unconverged_frames'])} "
                    f"frames, substeps capped in {len(failed['substeps_capped_frames'])} frames")
        print(f"foamfx sim: frames {a}-{b} in {summary['out']} ({summary['particles']:,} particles, "
              f"{summary['seconds']:.1f} s{note})", file=sys.stderr)
    return 0
