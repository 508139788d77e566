"""The scene's ``[cache]`` section: how the water and foam caches are stored on disk.

A storage setting, not simulation input: the water cache's fingerprint
leaves it out (foamfx.solver.run.fingerprint), so switching precision never
asks for a re-simulation, and frames of both precisions may sit in one cache
(each frame says how it is encoded). ``foamfx sim`` reads it for the water
cache and ``foamfx foam`` for the foam cache; ``--cache-precision`` on
either overrides it. docs/scene_format.md and docs/cache_format.md say what
each precision keeps.
"""

from typing import Literal

from foamfx.cache_codec import DEFAULT_PRECISION, PRECISIONS
from foamfx.schema import StrictModel


class CacheSection(StrictModel):
    """``[cache]``: ``precision`` of the frames written (foamfx.cache_codec)."""

    # "lossless": every bit of the float32 attributes; "quantized": positions to dx / 1000, other
    # floats to 0.1 % of their value, integers exact (about half the bytes)
    precision: Literal[PRECISIONS] = DEFAULT_PRECISION


def add_precision_option(parser):
    """``--cache-precision`` of the commands that write a cache."""
    parser.add_argument("--cache-precision", choices=PRECISIONS, default=None,
                        help="how the frames are stored: lossless (default) or quantized (positions to "
                             "dx/1000, other floats to 0.1 %%, about half the bytes); default: the "
                             "scene's [cache] precision")


def precision_of(model, override=None):
    """The precision to write: ``override`` (the command line) or the scene model's ``[cache]``."""
    return override if override is not None else model.cache.precision
