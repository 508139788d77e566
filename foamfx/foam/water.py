"""The water as the foam pass sees it: one cached frame, by persistent id.

:class:`WaterFrame` holds float64 copies of the attributes the foam pass
reads from a water cache frame (positions, velocities, angular velocities,
accelerations, ids), checked for NaN/Inf at this stage boundary. It is all the
foam pass ever learns about the water: nothing here reaches the solver.
"""

from dataclasses import dataclass, field

import numpy as np

from foamfx.core.errors import NumericalError
from foamfx.kernels import particles


@dataclass
class WaterFrame:
    """One water frame.

    frame : int; time : float, s
    id : (n,) int64                 persistent ids (unique within the frame)
    x : (n, 3) float64, m           positions
    v : (n, 3) float64, m/s         velocities
    omega : (n, 3) float64, rad/s   angular velocities (Eq. 13)
    acceleration : (n,) float64, m/s^2   the frame acceleration d (paper §3.1.1)
    """

    frame: int
    time: float
    id: np.ndarray
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    acceleration: np.ndarray
    #: extent(h) of this frame, kept: a frame is the second of one pair and the first of the next
    _extents: dict = field(default_factory=dict, repr=False, compare=False)

    def __len__(self):
        return self.id.shape[0]

    def extent(self, h):
        """(lower (3,), upper (3,), largest |v| + h |omega|) of the positions (m) and speeds (m/s),
        computed once per frame and h (the arrays are not changed after the frame is read)."""
        if h not in self._extents:
            lo, hi, _ = particles.bounds(self.x)
            self._extents[h] = (lo, hi, particles.max_speed_scale(self.v, self.omega, h))
        return self._extents[h]

    @classmethod
    def from_cache_frame(cls, frame, scratch=None):
        """From a :class:`foamfx.io.cache.Frame`; NaN/Inf raise :class:`NumericalError` naming the file.

        scratch : None, or a dict of buffers the float64 copies are written into (kept by the
        caller: a frame read with it is overwritten by the next one read with the same dict).
        """
        arrays = {}
        for name, key in (("x", "position"), ("v", "velocity"), ("omega", "omega"),
                          ("acceleration", "acceleration")):
            shape = frame.shape(key)
            if frame.compressed:  # decoded into one float32 buffer kept in scratch, then widened
                src = frame.read(key, particles.scratch(scratch, "water_staging", shape, frame.dtype(key)))
            else:
                src = frame[key]
            a = particles.scratch(scratch, f"water_{name}", shape, np.float64)
            np.copyto(a, src, casting="same_kind")
            if particles.count_nonfinite(a):
                raise NumericalError(f"{frame.path}: {key}: NaN/Inf in the water cache")
            arrays[name] = a
        ids = np.ascontiguousarray(frame["id"], dtype=np.int64)
        return cls(frame=frame.frame, time=frame.time, id=ids, **arrays)
