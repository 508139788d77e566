"""foamfx.solver"""
