"""Exporters (installed as foamfx.exporters)."""
