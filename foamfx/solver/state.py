"""Particle state of the water solver: flat structure-of-arrays.

Everything here is checkpointed bit-exactly (:mod:`foamfx.solver.water_checkpoint`);
the cache gets float32 copies of the exported attributes.
"""

from dataclasses import dataclass, fields

import numpy as np

from foamfx.kernels.particles import gather_rows, permute


def _zero_affine(n):
    view = np.broadcast_to(np.zeros((1, 3, 3), dtype=np.float32), (n, 3, 3))
    return view


@dataclass
class Particles:
    """Water particles. n rows everywhere.

    x : (n, 3) float64, m           position
    v : (n, 3) float64, m/s         velocity
    C : (n, 3, 3) float32, 1/s      APIC affine matrix, C[a, b] = d v_a / d x_b
    id : (n,) int64                 persistent id, never reused
    L : (n, 3) float64, kg m^2/s    angular momentum, Eq. (12)
    d : (n,) float32, m/s^2         |v(t_f) - v(t_f-1)| / frame dt over the last whole frame
    v_frame : (n, 3) float32, m/s   velocity at the start of the frame being simulated
                                    (the emission velocity for water born during it)
    """

    x: np.ndarray
    v: np.ndarray
    C: np.ndarray
    id: np.ndarray
    L: np.ndarray
    d: np.ndarray
    v_frame: np.ndarray

    DTYPES = {"x": np.float64, "v": np.float64, "C": np.float32, "id": np.int64, "L": np.float64,
              "d": np.float32, "v_frame": np.float32}
    TRAILING = {"x": (3,), "v": (3,), "C": (3, 3), "id": (), "L": (3,), "d": (), "v_frame": (3,)}

    @classmethod
    def empty(cls, n=0):
        return cls(**{name: np.zeros((n,) + cls.TRAILING[name], dtype=cls.DTYPES[name])
                      for name in cls.DTYPES})

    @classmethod
    def names(cls):
        return [f.name for f in fields(cls)]

    def __len__(self):
        return self.x.shape[0]

    def arrays(self):
        return {name: getattr(self, name) for name in self.names()}

    @property
    def affine_dropped(self):
        """True when C is a shared zero view (a solver that never reads C)."""
        return self.C.ndim == 3 and self.C.shape[0] > 0 and self.C.strides[0] == 0

    def drop_affine(self):
        """Replace C by a read-only zero view: saves 36 bytes per particle.

        For plain FLIP/PIC transfers with the torque source, nothing reads or
        writes C; every operation below keeps a dropped C dropped.
        """
        self.C = _zero_affine(len(self))

    def _each(self, make):
        dropped = self.affine_dropped
        for name in self.names():
            if name == "C" and dropped:
                continue
            setattr(self, name, make(name, getattr(self, name)))
        if dropped:
            self.drop_affine()

    #: the (n, 3) float64 rows :meth:`reorder` can permute through one spare array
    ROWS64 = ("x", "v", "L")

    def reorder(self, order, spare=None):
        """Permute every array into ``order`` (int64 indices).

        spare : optional C-contiguous (n, 3) float64 array not used elsewhere: x, v
        and L are permuted into it in turn (each old array becomes the next one's
        target), so those rows need no fresh memory. Returns the array left over
        (the same shape; None without ``spare``).
        """
        dropped = self.affine_dropped
        # the rows the spare takes go last: the one it frees at the end is not held while
        # the others are permuted into fresh arrays
        for name in sorted(self.names(), key=lambda n: n in self.ROWS64):
            if name == "C" and dropped:
                continue
            a = getattr(self, name)
            if (spare is not None and name in self.ROWS64 and spare.shape == a.shape
                    and spare.dtype == a.dtype and spare.flags.c_contiguous and a.flags.c_contiguous):
                gather_rows(a, order, spare)
                setattr(self, name, spare)
                spare = a
            else:
                setattr(self, name, permute(a, order))
        if dropped:
            self.drop_affine()
        return spare

    def append(self, other):
        if len(self) == 0:  # adopt the arrays: no copy of a freshly seeded block
            for name in self.names():
                setattr(self, name, getattr(other, name))
            return
        self._each(lambda name, a: np.concatenate([a, getattr(other, name)]))

    @classmethod
    def from_arrays(cls, arrays):
        """Particles from a dict of arrays; without "C" the affine matrices are dropped.

        Without "v_frame" (a checkpoint written before it existed) the frame
        starts from the current velocity.
        """
        missing = [n for n in cls.DTYPES if n not in arrays and n not in ("C", "v_frame")]
        if missing:
            raise KeyError(f"particle arrays missing {missing}")
        out = {n: np.ascontiguousarray(arrays[n], dtype=cls.DTYPES[n]) for n in cls.DTYPES
               if n in arrays}
        if "C" not in out:
            out["C"] = _zero_affine(out["x"].shape[0])
        if "v_frame" not in out:
            out["v_frame"] = out["v"].astype(np.float32)
        return cls(**out)
