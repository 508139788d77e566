"""The public API for scripts: open water and foam caches and read their frames.

    import foamfx.cache
    with foamfx.cache.open("out/demo") as water:        # OUT or OUT/water
        frame = water[water.frames[-1]]
        frame["omega"]                                  # (n, 3) float32, rad/s, read-only

Everything here is implemented in :mod:`foamfx.io.cache`; this module is the
stable surface (docs/cache_format.md).
"""

from foamfx.io.cache import (  # noqa: F401  (the public names)
    BIRTH_CRITERIA,
    FOAM_ATTRIBUTES,
    FOAM_TYPES,
    WATER_ATTRIBUTES,
    Attribute,
    Cache,
    Frame,
    exists,
    open,
    open_shot,
)
from foamfx.core.errors import CacheError  # noqa: F401

#: ``from foamfx.cache import *`` gives these; ``open`` is left out so a star import
#: never shadows the builtin: call it as ``foamfx.cache.open``.
__all__ = ["open_shot", "exists", "Cache", "Frame", "Attribute", "CacheError",
           "WATER_ATTRIBUTES", "FOAM_ATTRIBUTES", "FOAM_TYPES", "BIRTH_CRITERIA"]
