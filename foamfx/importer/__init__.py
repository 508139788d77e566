"""``foamfx import``: a water cache from another solver's particle sequence (docs/import.md)."""
