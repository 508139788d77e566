"""``foamfx run``: the stages of a shot (sim, foam, export, render) in order, resumable."""
