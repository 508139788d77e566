"""Files on disk: the particle caches, their schema, checkpoints, atomic writes, locks.

``cache`` reads and writes water and foam caches (scripts use the public
:mod:`foamfx.io.cache`); ``cache_schema`` checks manifests and frames on open;
``water_manifest`` builds the one water manifest every producer writes;
``checkpoints`` files checkpoint states; ``atomic`` writes every output
through a temporary file; ``lock`` is one OS lock per output folder;
``failures`` records solver failures in a water cache.
"""
