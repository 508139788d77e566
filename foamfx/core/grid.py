"""The MAC (staggered marker-and-cell) grid: geometry only, no solver logic.

Conventions used by every kernel:

- The domain is the box ``origin + [0, shape) * dx``; cell ``(i, j, k)`` spans
  ``origin + [i, i+1] * dx`` (and likewise in y, z). y is up.
- Cell-centred arrays have shape ``(nx, ny, nz)``, centre of cell ``(i, j, k)`` at
  ``origin + (i + 0.5, j + 0.5, k + 0.5) * dx``.
- Face velocities: ``u`` on x-faces, shape ``(nx+1, ny, nz)``, located at
  ``origin + (i, j + 0.5, k + 0.5) * dx``; ``v`` ``(nx, ny+1, nz)`` at
  ``(i + 0.5, j, k + 0.5) * dx``; ``w`` ``(nx, ny, nz+1)`` at ``(i + 0.5, j + 0.5, k) * dx``.
- The domain's outer faces are solid walls.
- 2D runs are a one-cell slab: ``nz == 1``, every particle sits at the slab's
  mid-plane ``z = origin_z + dx / 2`` and ``w`` is zero, so the 3D code runs
  unchanged and nothing moves out of plane.

Cell types (``int8``): :data:`AIR`, :data:`FLUID`, :data:`SOLID`.
"""

from dataclasses import dataclass

import numpy as np

AIR = 0
FLUID = 1
SOLID = 2


@dataclass(frozen=True)
class MacGrid:
    """Shape, spacing (m) and origin (m) of the simulation grid."""

    shape: tuple  # (nx, ny, nz) cells
    dx: float  # m
    origin: tuple = (0.0, 0.0, 0.0)  # m

    @property
    def nx(self):
        return self.shape[0]

    @property
    def ny(self):
        return self.shape[1]

    @property
    def nz(self):
        return self.shape[2]

    @property
    def is_2d(self):
        return self.shape[2] == 1

    @property
    def size(self):
        """Domain extent in metres, (3,) float64."""
        return np.asarray(self.shape, dtype=np.float64) * self.dx

    @property
    def origin_array(self):
        return np.asarray(self.origin, dtype=np.float64)

    @property
    def upper(self):
        return self.origin_array + self.size

    @property
    def u_shape(self):
        return (self.nx + 1, self.ny, self.nz)

    @property
    def v_shape(self):
        return (self.nx, self.ny + 1, self.nz)

    @property
    def w_shape(self):
        return (self.nx, self.ny, self.nz + 1)

    @property
    def cell_volume(self):
        return self.dx ** 3

    def cell_centers(self):
        """World positions of all cell centres, (nx, ny, nz, 3) float64."""
        return self._positions(self.shape, (0.5, 0.5, 0.5))

    def face_positions(self, axis):
        """World positions of the faces normal to ``axis`` (0, 1, 2), (..., 3) float64."""
        shape = [self.u_shape, self.v_shape, self.w_shape][axis]
        offset = [0.5, 0.5, 0.5]
        offset[axis] = 0.0
        return self._positions(shape, offset)

    def _positions(self, shape, offset):
        axes = [self.origin[a] + (np.arange(shape[a]) + offset[a]) * self.dx for a in range(3)]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack(grid, axis=-1)

    def mid_plane_z(self):
        """z of the slab mid-plane for 2D runs (m)."""
        return self.origin[2] + 0.5 * self.dx
