"""Opening another application's USD stage and bringing its lengths and axes into foamfx's.

foamfx works in metres with +y up. A stage says its unit (``metersPerUnit``)
and up axis; :func:`to_foamfx_axes` scales by the one and turns a Z-up stage
by -90 degrees about x. The importer's particle readers (foamfx.importer.readers)
and the USD cameras (foamfx.world.camera_usd) both use these.
"""

import numpy as np

from foamfx.core.errors import FoamfxError

#: z-up -> y-up: the rotation by -90 degrees about x, (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def to_foamfx_axes(a, meters_per_unit, z_up):
    """(n, 3) source vectors -> metres (scaled by meters_per_unit) and y up, float64."""
    a = np.asarray(a, dtype=np.float64) * float(meters_per_unit)
    return a @ Z_UP_TO_Y_UP.T if z_up else a


def open_stage(path):
    """``Usd.Stage`` of ``path``; FoamfxError naming the file when USD cannot open it."""
    from pxr import Tf, Usd

    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as e:
        # the last quoted part of USD's message says what failed ('Failed to open layer @x@')
        parts = str(e).strip().split("'")
        reason = parts[-2].strip() if len(parts) >= 3 else "error"
        raise FoamfxError(f"{path}: not a readable USD file ({reason})") from None
    if stage is None:
        raise FoamfxError(f"{path}: not a readable USD file")
    return stage
