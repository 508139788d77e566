"""User-facing errors.

A :class:`FoamfxError` is bad input or a bad file, never a bug: the CLI prints
its message on one line (``foamfx: error: <file>: <field>: <what>``) and exits
with status 2, with no traceback.
"""


class FoamfxError(Exception):
    """Bad input: a scene key, a parameter, a missing or corrupt file."""

    exit_status = 2


class SceneError(FoamfxError):
    """A scene file or preset that cannot be used as written."""


class CacheError(FoamfxError):
    """A cache directory or frame file that is missing, truncated or corrupt."""


class NumericalError(FoamfxError):
    """NaN or Inf found at a stage boundary."""

    exit_status = 3



class OutputError(FoamfxError, OSError):
    """An output file or folder that cannot be written: a full or read-only disk, a file in the way.

    Also an OSError, so code that handles failed writes as such still does.
    """
