"""Foam particle state: a flat structure of arrays, float64 where the pass integrates.

The foam cache gets float32 copies (:meth:`FoamParticles.frame_arrays`);
checkpoints keep these arrays bit-exactly, so a resumed foam pass equals an
uninterrupted one.
"""

from dataclasses import dataclass, fields

import numpy as np


@dataclass
class FoamParticles:
    """Foam particles, n rows in every array.

    id : (n,) int64                   persistent id, never reused within a foam cache
    x : (n, 3) float64, m             position
    v : (n, 3) float64, m/s           velocity (Eq. 15 included)
    foam_type : (n,) int32            cache.FOAM_TYPES
    lifespan : (n,) float64, s        remaining life (§3.2.3)
    age : (n,) float64, s             time since birth
    birth_frame : (n,) int32          frame of birth
    birth_criterion : (n,) int32      cache.BIRTH_CRITERIA
    omega : (n, 3) float64, rad/s     the water's weighted omega at the particle
    L : (n, 3) float64, kg m^2/s      I_f * omega
    omega_pf : (n, 3) float64, rad/s  weighted Eq. (14) relative angular velocity
    opacity : (n,) float64            0..1 fade in / fade out
    """

    id: np.ndarray
    x: np.ndarray
    v: np.ndarray
    foam_type: np.ndarray
    lifespan: np.ndarray
    age: np.ndarray
    birth_frame: np.ndarray
    birth_criterion: np.ndarray
    omega: np.ndarray
    L: np.ndarray
    omega_pf: np.ndarray
    opacity: np.ndarray

    DTYPES = {"id": np.int64, "x": np.float64, "v": np.float64, "foam_type": np.int32,
              "lifespan": np.float64, "age": np.float64, "birth_frame": np.int32,
              "birth_criterion": np.int32, "omega": np.float64, "L": np.float64,
              "omega_pf": np.float64, "opacity": np.float64}
    TRAILING = {"x": (3,), "v": (3,), "omega": (3,), "L": (3,), "omega_pf": (3,)}
    #: state field -> foam cache attribute (cache.FOAM_ATTRIBUTES)
    CACHE_NAMES = {"id": "id", "x": "position", "v": "velocity", "foam_type": "foam_type",
                   "lifespan": "lifespan", "age": "age", "birth_frame": "birth_frame",
                   "birth_criterion": "birth_criterion", "omega": "omega", "L": "angular_momentum",
                   "omega_pf": "omega_pf", "opacity": "opacity"}

    @classmethod
    def names(cls):
        return [f.name for f in fields(cls)]

    @classmethod
    def empty(cls, n=0):
        return cls(**{k: np.zeros((n,) + cls.TRAILING.get(k, ()), dtype=cls.DTYPES[k])
                      for k in cls.names()})

    @classmethod
    def from_arrays(cls, arrays):
        """From a dict of state-named arrays (a checkpoint); missing names raise KeyError."""
        missing = [k for k in cls.names() if k not in arrays]
        if missing:
            raise KeyError(f"foam state arrays missing {missing}")
        out = {k: np.ascontiguousarray(arrays[k], dtype=cls.DTYPES[k]) for k in cls.names()}
        n = out["id"].shape[0]
        for k, a in out.items():
            if a.shape != (n,) + cls.TRAILING.get(k, ()):
                raise ValueError(f"foam state {k}: shape {a.shape}, expected {(n,) + cls.TRAILING.get(k, ())}")
        return cls(**out)

    def __len__(self):
        return self.id.shape[0]

    def arrays(self):
        return {k: getattr(self, k) for k in self.names()}

    def append(self, other):
        """Add ``other``'s particles at the end (in place)."""
        for k in self.names():
            setattr(self, k, np.concatenate([getattr(self, k), getattr(other, k)]))

    def keep(self, mask):
        """Keep only the rows where ``mask`` (n,) bool is true (in place)."""
        for k in self.names():
            setattr(self, k, np.ascontiguousarray(getattr(self, k)[mask]))

    def frame_arrays(self):
        """The foam cache attributes of this state (the writer casts to float32 / int32)."""
        return {self.CACHE_NAMES[k]: a for k, a in self.arrays().items()}
