"""External force fields from the scene: gravity plus uniform and tornado fields."""

import numpy as np

from foamfx.scene.model import GravityForce, TornadoForce


class ForceField:
    """Gravity (m/s^2) and tornado swirls, evaluated at a time in seconds."""

    def __init__(self, gravity, forces, planar):
        self.gravity = np.asarray(gravity, dtype=np.float64).copy()
        self.tornadoes = []
        for f in forces:
            if isinstance(f, GravityForce):
                self.gravity += np.asarray(f.acceleration)
            elif isinstance(f, TornadoForce):
                self.tornadoes.append(f)
        if planar:
            self.gravity[2] = 0.0

    @property
    def gravity_magnitude(self):
        return float(np.linalg.norm(self.gravity))

    def tornado_rows(self, t):
        """(m, 11) float64 rows for :mod:`foamfx.kernels.forces` at time ``t`` (s)."""
        rows = np.zeros((len(self.tornadoes), 11))
        for r, f in enumerate(self.tornadoes):
            axis = np.asarray(f.axis, dtype=np.float64)
            axis /= np.linalg.norm(axis)
            if t < f.start_time:
                strength = 0.0
            elif f.ramp_time > 0:
                strength = min((t - f.start_time) / f.ramp_time, 1.0)
            else:
                strength = 1.0
            rows[r] = [*f.center, *axis, f.radius, f.tangential, f.inward, f.updraft, strength]
        return rows
