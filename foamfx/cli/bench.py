"""``foamfx bench NAME``: runs the benchmark runner of a source checkout."""

import argparse
import subprocess
import sys
from pathlib import Path

from foamfx.core.errors import FoamfxError


def register(sub):
    p = sub.add_parser("bench", help="run benchmarks (from a source checkout)",
                       description="Same as `python -m benchmarks ...` in the repository root.")
    p.add_argument("rest", nargs=argparse.REMAINDER, metavar="ARG", help="arguments passed to `python -m benchmarks`, "
                                                          "e.g. water --json out.json")
    p.set_defaults(func=_run)


def _run(args):
    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "__main__.py").exists():
        raise FoamfxError(f"{root / 'benchmarks'}: benchmarks ship with the source checkout only")
    # a child process: the benchmarks sit above every layer of the package, which never imports them
    return subprocess.call([sys.executable, "-m", "benchmarks", *args.rest], cwd=root)
