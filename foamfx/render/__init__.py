"""foamfx.render"""
