"""The scene's ``[cache]`` section: how the water and foam caches are stored on disk.

A storage setting, not simulation input: the water cache's fingerprint
leaves it out (foamfx.solver.manifest.fingerprint), so switching precision
never asks for a re-simulation, and frames of both precisions may sit in one
cache (each frame says how it is encoded). ``foamfx sim`` reads it for the
water cache and ``foamfx foam`` for the foam cache; ``--cache-precision`` on
either overrides it (foamfx.cli.common.add_precision_option).
docs/scene_format.md and docs/cache_format.md say what each precision keeps.
"""

from typing import Literal

from foamfx.core.models import StrictModel
from foamfx.io.cache_codec import DEFAULT_PRECISION, PRECISIONS


class CacheSection(StrictModel):
    """``[cache]``: ``precision`` of the frames written (foamfx.io.cache_codec)."""

    # "lossless": every bit of the float32 attributes; "quantized": positions to dx / 1000, other
    # floats to 0.1 % of their value, integers exact (about half the bytes)
    precision: Literal[PRECISIONS] = DEFAULT_PRECISION


def precision_of(model, override=None):
    """The precision to write: ``override`` (the command line) or the scene model's ``[cache]``."""
    return override if override is not None else model.cache.precision
