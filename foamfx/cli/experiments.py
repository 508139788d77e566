"""``foamfx validate fig5|fig6|fig9 --out DIR``: the paper's validation experiments (§5.1)."""

import json
import sys

from foamfx.cli import common as cli_common

EXPERIMENTS = ("fig5", "fig6", "fig9")


def register(sub):
    p = sub.add_parser("validate", help="run a validation experiment of the paper (fig5, fig6, fig9)",
                       description="Run one of the paper's validation experiments and write "
                                   "NAME.json (metrics) and NAME.png (plot) under --out.")
    p.add_argument("experiment", choices=EXPERIMENTS, metavar="NAME",
                   help=f"the experiment to run: {', '.join(EXPERIMENTS)} (the paper's figure numbers)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for NAME.json and NAME.png")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    p.set_defaults(func=_run)


def _run(args):
    import importlib

    cli_common.apply_threads(args)
    module = importlib.import_module(f"foamfx.experiments.{args.experiment}")
    metrics = module.run(args.out, quiet=args.quiet)
    if not args.quiet:
        summary = {k: v for k, v in metrics.items() if k in ("experiment", "at", "final", "summary", "files")}
        print(json.dumps(summary, indent=2), file=sys.stderr)
    return 0
