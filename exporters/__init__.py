"""Exporters (installed as ``exporters``): caches to USD, OpenVDB, PLY and VTU.

They read only the caches (:func:`foamfx.io.cache.open`), never the solver::

    from exporters import export, validate_export
    report = export("out/dam_break")                # DIR/usd + DIR/vdb, skips existing frames
    problems = validate_export("out/dam_break")      # [] when DCCs will read it cleanly

Modules: :mod:`.usd` (frame layers), :mod:`.usd_root` (value-clip root and
volume prim), :mod:`.vdb` (grids), :mod:`.raster` (numba kernels),
:mod:`.ply` (meshio point clouds), :mod:`.checks` and :mod:`.cache_checks` (`validate-export`),
:mod:`.pipeline` (orchestration); the commands are in foamfx/cli/export.py.
File conventions are in docs/exporting.md.
"""

from exporters.pipeline import ExportReport, export
from exporters.checks import validate_export

__all__ = ["export", "validate_export", "ExportReport"]
