"""The one place numba options live.

Every kernel module does ``from foamfx.core.jit import njit, prange`` so caching,
fastmath or threading policy changes in one line. ``cache=True`` keeps the
compiled machine code in ``__pycache__`` so only the first run pays for
compilation.

Parallel kernels (``njit_parallel``) are only used where each output element is
written by exactly one iteration (gathers, per-particle updates) or where
reductions are split into fixed blocks summed in order, so results do not depend
on the thread count or scheduling.
"""

import os

import numba

#: numba's threading layer. On a machine whose cores are also busy with other work,
#: numba's default there (TBB, found through OpenVDB's libtbb) stalls in parallel
#: regions: ``foamfx validate fig6`` with 2 threads ran past 150 and 300 s (killed)
#: against 11-13 s with 1 thread and 9.7-15 s with 2 threads on the "workqueue"
#: layer (2 cores, load average 10-12); ``python -m benchmarks threading_layer``
#: (45 frames of that scene): workqueue 0.37 s, TBB 3.8 s and one run of three
#: stalled past 60 s; OpenMP was as bad (17.6 s against 0.18 s on a dam break).
#: The workqueue layer does not allow parallel kernels launched from two Python
#: threads at once or nested: foamfx launches them from one thread only.
#: NUMBA_THREADING_LAYER in the environment still chooses another.
THREADING_LAYER = "workqueue"
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = THREADING_LAYER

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
