"""foamfx.kernels"""
