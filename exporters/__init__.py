"""Exporters (installed as ``foamfx.exporters``): caches to USD, OpenVDB, PLY and VTU.

They read only the caches (:func:`foamfx.cache.open`), never the solver::

    from foamfx.exporters import export, validate_export
    report = export("out/dam_break")                # DIR/usd + DIR/vdb, skips existing frames
    problems = validate_export("out/dam_break")      # [] when DCCs will read it cleanly

Modules: :mod:`.usd` (frame layers), :mod:`.usd_root` (value-clip root and
volume prim), :mod:`.vdb` (grids), :mod:`.raster` (numba kernels),
:mod:`.ply` (meshio point clouds), :mod:`.validate`, :mod:`.pipeline`
(orchestration), :mod:`.cli` (``foamfx export``, ``foamfx validate-export``).
File conventions are in docs/exporting.md.
"""

from foamfx.exporters.pipeline import ExportReport, export
from foamfx.exporters.validate import validate_export

__all__ = ["export", "validate_export", "ExportReport"]
