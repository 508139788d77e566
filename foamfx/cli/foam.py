"""``foamfx foam SCENE --water DIR --out DIR``: foam born (and moved, dissolved) over a water cache."""

import sys
from pathlib import Path

from foamfx.cli import common as cli_common


def register(sub):
    p = sub.add_parser("foam", help="run the foam pass over a water cache into DIR/foam (resumes unless --force)",
                       description="Foam pass (paper §3): projection maps, curvature flow, candidate regions "
                                   "and Weber-number emission over a finished water cache, which is only "
                                   "read. Settings come from SCENE's [foam] section. Several passes with "
                                   "different settings can share one water cache (different --out). "
                                   "See docs/foam.md.")
    p.add_argument("scene", type=Path, metavar="SCENE", help="scene file with the [foam] section (and cameras), e.g. the "
                                            "water's own houdini_style_scenes/dam_break.toml")
    p.add_argument("--water", type=Path, required=True, metavar="DIR", help="water cache to read: OUT or OUT/water")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (the foam goes to "
                                                                          "DIR/foam)")
    p.add_argument("--preset", metavar="NAME", help="a [presets.NAME] of the scene")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a foam key, e.g. --set foam.birth.gamma=2.0 (repeatable; TOML values)")
    p.add_argument("--alpha", metavar="X", help="angular-momentum transfer constant alpha of Eq. (15) "
                                                "(same as --set foam.motion.alpha=X)")
    p.add_argument("--gamma", type=float, help="acceleration threshold gamma of Eq. (6), m/s^2")
    p.add_argument("--beta", type=float, help="curvature threshold beta of Eq. (10), 1/m")
    p.add_argument("--auto", action="store_true", default=None,
                   help="choose gamma and beta from the shot's own d and f (a query pass) and report them; "
                        "a --gamma or --beta given as well is kept")
    p.add_argument("--mask", type=Path, metavar="PNG", help="screen-space mask scaling emission (white 1, black 0)")
    p.add_argument("--camera", metavar="NAME", help="camera of the projective space (default: the first)")
    p.add_argument("--maps", action="store_true", help="also write Z, D, F, C, C* per frame (PNG + .npy) to "
                                                       "DIR/foam/maps")
    cli_common.add_frames(p, "frames of the water cache")
    cli_common.add_force(p, "an existing foam pass in DIR/foam")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    cli_common.add_precision_option(p)
    p.set_defaults(func=_run)


def _run(args):
    cli_common.apply_threads(args)
    from foamfx.foam.foam_pass import run_foam
    from foamfx.core.frames import parse_frames

    frames = parse_frames(args.frames)
    sets = list(args.sets) + ([f"foam.motion.alpha={args.alpha}"] if args.alpha is not None else [])
    summary = run_foam(args.scene, args.water, args.out, preset=args.preset, sets=sets, gamma=args.gamma,
                       beta=args.beta, auto=args.auto, mask=args.mask, camera=args.camera, maps=args.maps,
                       frames=frames, force=args.force, quiet=args.quiet, cache_precision=args.cache_precision)
    if not args.quiet:
        if summary["auto"]:
            a = summary["auto"]
            gamma = ("given" if a["gamma_given"] else f"q{a['gamma_quantile']:g} of d over {a['water_nodes']:,} "
                     f"water nodes, floor {a['gamma_min']:g}")
            beta = "given" if a["beta_given"] else f"q{a['beta_quantile']:g} of f over {a['C_nodes']:,} nodes of C"
            print(f"foamfx foam: auto thresholds gamma = {a['gamma']:.4g} m/s^2 ({gamma}), beta = {a['beta']:.4g} "
                  f"1/m ({beta}), from frames {', '.join(map(str, a['frames']))}", file=sys.stderr)
        a, b = summary["frames"]
        print(f"foamfx foam: frames {a}-{b} in {summary['out']} ({summary['foam']:,} foam particles, "
              f"{summary['seconds']:.1f} s)", file=sys.stderr)
    return 0
