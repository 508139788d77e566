"""The options every ``foamfx`` command spells the same way.

One convention for the whole command line:

* the positional argument is what a command *reads*: a scene file (``sim``,
  ``foam``, ``run``, ``wedge``) or a shot folder ``DIR`` (``export``,
  ``render``, ``inspect``, ``validate-export``); a shot folder may be given as
  ``OUT``, ``OUT/water`` or ``OUT/foam`` and means the shot ``OUT``;
* ``--out DIR`` is where a command *writes* (required where there is no
  sensible default, otherwise defaulting into the shot folder);
* ``--frames A:B`` selects frames everywhere (``A:B`` inclusive, ``A:``,
  ``:B`` or ``N``; foamfx.core.frames);
* ``--threads N``, ``--quiet`` and ``--force`` mean the same on every command
  that computes, prints progress or writes.

Commands add these through the functions below instead of their own
``add_argument`` calls, so the help texts cannot drift apart
(tests/test_cli_conventions.py checks every subcommand).
"""

from pathlib import Path

FRAMES_HELP = "frame range: A:B (inclusive), A:, :B or N; default all"


def add_frames(parser, what="frames"):
    """``--frames A:B`` (parse with :func:`foamfx.core.frames.parse_frames`)."""
    parser.add_argument("--frames", metavar="A:B", help=f"{what}: {FRAMES_HELP}")


def add_threads(parser):
    """``--threads N``; call :func:`apply_threads` first thing in the command."""
    parser.add_argument("--threads", type=int, metavar="N", help="numba threads (default: all cores)")


def add_quiet(parser):
    parser.add_argument("--quiet", action="store_true", help="no progress bars or summary (warnings and "
                                                             "errors still print)")


def add_force(parser, what="existing output"):
    parser.add_argument("--force", action="store_true", help=f"discard {what} and start over "
                                                             "(default: resume / skip what is done)")


def add_no_preflight(parser):
    """``--no-preflight``: run although the memory or disk estimate says the run will not fit."""
    parser.add_argument("--no-preflight", action="store_true",
                        help="run even when the memory or disk estimate (foamfx/solver/preflight.py) says the "
                             "run will not fit (--force only starts over)")


def add_shot_dir(parser, help_text="shot folder: OUT (holding water/ and foam/), OUT/water or OUT/foam"):
    """The positional shot folder ``DIR`` of a reading command."""
    parser.add_argument("dir", type=Path, metavar="DIR", help=help_text)


def add_precision_option(parser):
    """``--cache-precision`` of the commands that write a cache (the scene's ``[cache] precision``)."""
    from foamfx.io.cache_codec import PRECISIONS

    parser.add_argument("--cache-precision", choices=PRECISIONS, default=None,
                        help="how the frames are stored: lossless (default) or quantized (positions to "
                             "dx/1000, other floats to 0.1 %%, about half the bytes); default: the "
                             "scene's [cache] precision")


def apply_threads(args):
    """Set numba's thread count from ``args.threads`` (FoamfxError when out of range)."""
    threads = getattr(args, "threads", None)
    if threads is None:
        return
    import numba

    from foamfx.core.errors import FoamfxError

    if not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
        raise FoamfxError(f"--threads: must be 1..{numba.config.NUMBA_NUM_THREADS}, got {threads}")
    numba.set_num_threads(threads)


def shot_root(path):
    """The shot folder for a ``DIR`` argument: ``OUT/water`` and ``OUT/foam`` mean ``OUT``."""
    from foamfx.io.cache import shot_root as root

    return root(path)
