"""foamfx.validate"""
