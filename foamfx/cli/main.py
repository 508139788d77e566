"""``foamfx`` command line.

Each command lives in its own module exposing ``register(subparsers)``, which
adds a subparser with ``func=callable(args) -> int``. Heavy imports (numba,
pxr, pyopenvdb) happen inside ``func`` so ``foamfx --help`` is instant.

A :class:`foamfx.core.errors.FoamfxError` becomes one line on stderr and exit
status 2 (3 for NaN/Inf); anything else is a bug and keeps its traceback.
"""

import argparse
import contextlib
import importlib
import sys

from foamfx import __version__
from foamfx.core import interrupt
from foamfx.core.errors import FoamfxError

#: Modules that contribute commands, in the order ``--help`` lists them.
COMMAND_MODULES = [
    "foamfx.cli.sim",        # sim
    "foamfx.cli.foam",          # foam
    "foamfx.cli.export",     # export, validate-export
    "foamfx.cli.render",        # render
    "foamfx.cli.run",           # run
    "foamfx.cli.farm",          # wedge
    "foamfx.cli.importer",      # import
    "foamfx.cli.inspect",       # inspect
    "foamfx.cli.scenes",        # scenes
    "foamfx.cli.experiments",      # validate fig5|fig6
    "foamfx.cli.bench",         # bench
    "foamfx.cli.compile",       # compile
]


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors exit 2 with one line (argparse already uses 2)."""

    def error(self, message):
        self.exit(2, f"foamfx: error: {message}\n")


def build_parser():
    parser = _Parser(prog="foamfx", description="Whitewater cache tool.")
    parser.add_argument("--version", action="version", version=f"foamfx {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)  # a command that does not import is a bug: never hidden
    return parser


#: Options whose empty value is a mistake: ``--out ''`` would write into the working folder
#: (argparse's Path('') is '.') and ``--frames ''`` would silently mean every frame.
NON_EMPTY_OPTIONS = {"--out": "a folder", "--frames": "A:B, A:, :B or N"}


def _refuse_empty(argv):
    """FoamfxError for ``--out ''``, ``--out=``, ``--frames ''`` or ``--frames=`` in ``argv``."""
    for i, arg in enumerate(argv):
        name, eq, value = arg.partition("=")
        if name in NON_EMPTY_OPTIONS and ((eq and not value.strip()) or
                                          (not eq and i + 1 < len(argv) and not argv[i + 1].strip())):
            raise FoamfxError(f"{name}: empty value (give {NON_EMPTY_OPTIONS[name]})")


def _announce_compiling(args):
    """The first numba compilation of a command says so (foamfx.core.kernel_cache), unless --quiet."""
    if getattr(args, "quiet", False) or args.command == "compile":
        return contextlib.nullcontext()
    from foamfx.core import kernel_cache

    return kernel_cache.announce_compiling(f"foamfx {args.command}")


def main(argv=None):
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    args = parser.parse_args(argv)
    try:
        _refuse_empty(argv)
        with interrupt.handled(), _announce_compiling(args):
            status = int(args.func(args) or 0)
            sys.stdout.flush()  # a reader that went away shows here, not at exit
        return status
    except FoamfxError as e:
        print(f"foamfx: error: {e}", file=sys.stderr)
        return e.exit_status
    except BrokenPipeError:  # `foamfx inspect DIR --json | head`: the reader has what it wanted
        interrupt.quiet_broken_pipe()
        return 0
    except KeyboardInterrupt:
        print("foamfx: interrupted; finished frames are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
