"""foamfx: a whitewater cache tool.

Water is simulated once by a FLIP/APIC solver whose particles also carry an
angular momentum ``L`` and angular velocity ``omega`` (paper §3.2.1, Eqs. 11-13).
Everything downstream -- foam, exporters, the preview renderer -- reads the
water cache written by :mod:`foamfx.cache`, never the solver.

Public entry points for scripts::

    import foamfx
    water = foamfx.cache.open("out/dam_break")     # the water cache
    frame = water[water.frames[-1]]
    frame["omega"]                                  # (n, 3) float32, rad/s
"""

__version__ = "0.1.0"

from foamfx import cache  # noqa: E402  (re-exported for scripts)

__all__ = ["cache", "__version__"]
