"""The one place numba options live.

Every kernel module does ``from foamfx._jit import njit, prange`` so caching,
fastmath or threading policy changes in one line. ``cache=True`` keeps the
compiled machine code in ``__pycache__`` so only the first run pays for
compilation.

Parallel kernels (``njit_parallel``) are only used where each output element is
written by exactly one iteration (gathers, per-particle updates) or where
reductions are split into fixed blocks summed in order, so results do not depend
on the thread count or scheduling.
"""

import numba

_OPTIONS = {"cache": True, "fastmath": False, "error_model": "numpy"}


def _decorator(defaults):
    def decorate(func=None, **extra):
        options = {**defaults, **extra}
        if func is None:  # used as @njit(inline="always")
            return numba.njit(**options)
        return numba.njit(**options)(func)

    return decorate


#: Serial kernel: scatter loops, triangular solves, anything order-dependent.
njit = _decorator(_OPTIONS)

#: Parallel kernel: every write in a ``prange`` body goes to a distinct element.
njit_parallel = _decorator({**_OPTIONS, "parallel": True})

#: Small helper called from kernels' inner loops, inlined at numba IR level: an
#: ordinary call passes every array through a reference-count round trip, which
#: made parallel kernels 5-30x slower in measurements.
njit_inline = _decorator({**_OPTIONS, "inline": "always"})

prange = numba.prange

#: Block size of the deterministic blocked reductions (partial sums per block, added in order).
REDUCTION_BLOCK = 4096
