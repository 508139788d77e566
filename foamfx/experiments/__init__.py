"""foamfx.experiments"""
