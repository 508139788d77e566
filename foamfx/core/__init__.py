"""The bottom layer: what every other layer may use and that uses nothing of foamfx.

``jit`` (the one place numba options live), ``errors`` (user-facing error
types), ``models`` (strict pydantic building blocks), ``grid`` (MAC grid
geometry), ``frames`` (the ``--frames`` grammar), ``interrupt`` (quiet Ctrl-C).
"""
