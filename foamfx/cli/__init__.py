"""The ``foamfx`` command line: one module per command, ``main`` dispatches.

The top layer: it may import anything below it, and nothing imports it.
"""
