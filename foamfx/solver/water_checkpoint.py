"""Solver checkpoints: the full state after a frame, so a killed run resumes exactly.

``OUT/water/checkpoints/state_NNNNNN.npz`` holds every particle array at the
solver's own precision (float64 positions, velocities and angular momentum,
float32 affine matrices), the time, the next free id, the RNG state, the
pressure warm start and the run's failure totals so far. Emitters and
colliders are functions of time, so the time is their whole state. Restoring
a checkpoint and continuing gives the same frames as a run that never
stopped. Only the newest few are kept.

A checkpoint costs about 84 bytes per particle (352 MB at 4.2 M particles),
more than the frame itself, so ``foamfx sim`` writes one on a
:class:`Schedule`: every ``checkpoint_every`` frames, after
``checkpoint_seconds`` of wall time, and always after the last frame.
"""

import json
import time

import numpy as np

from foamfx.io import checkpoints
from foamfx.io.atomic import atomic_open
from foamfx.core.errors import CacheError
from foamfx.solver.state import Particles

from foamfx.io.checkpoints import FOLDER, available, clean, path_for  # noqa: F401 (re-exported)

KEEP = 2


def write(cache_dir, frame, solver, extra=None, sync=None):
    """Checkpoint ``solver`` as the state of ``frame``; prune older checkpoints.

    extra : JSON-ready dict stored with it (returned by :func:`restore`);
    sync : a :class:`foamfx.io.atomic.BackgroundSync` to fsync and rename on
    (pruning then waits for the rename), else written synchronously.
    """
    path = path_for(cache_dir, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    p = solver.particles
    # a dropped C is a zero view: storing it would write 36 zero bytes per particle
    arrays = {f"particles_{k}": v for k, v in p.arrays().items() if not (k == "C" and p.affine_dropped)}
    meta = {"frame": int(frame), "time": solver.time, "next_id": int(solver.next_id),
            "rng": solver.rng.bit_generator.state, "extra": extra or {}}
    arrays["meta"] = np.array(json.dumps(meta))
    arrays["pressure"] = solver.pressure.warm_start

    def prune():
        for old in available(cache_dir)[:-KEEP]:
            path_for(cache_dir, old).unlink(missing_ok=True)

    if sync is None:
        with atomic_open(path) as f:
            np.savez(f, **arrays)
        prune()
    else:
        with sync.open(path, then=prune) as f:
            np.savez(f, **arrays)
    return path


def restore(cache_dir, frame, solver):
    """Load the checkpoint of ``frame`` into ``solver`` (built from the same scene)."""
    path = path_for(cache_dir, frame)
    meta, arrays, others = checkpoints.load(path, "particles_", Particles.TRAILING, extra=("pressure",))
    particles = Particles.from_arrays(arrays)
    pressure = others["pressure"]
    if pressure.shape != solver.grid.shape:
        raise CacheError(f"{path}: pressure: grid {pressure.shape} does not match the scene's "
                         f"{solver.grid.shape}; rerun with --force")
    try:
        time_s, next_id = float(meta["time"]), int(meta["next_id"])
    except (TypeError, ValueError, KeyError) as e:
        raise CacheError(f"{path}: corrupt checkpoint metadata ({e}); rerun with --force") from None
    checkpoints.restore_rng(path, solver.rng, meta.get("rng"))
    solver.particles = particles
    solver.time = time_s
    solver.next_id = next_id
    solver.pressure.warm_start = pressure
    solver.resort()
    return meta.get("extra", {})


class Schedule:
    """When ``foamfx sim`` checkpoints: the frames ``first + k * every``, the first
    frame after ``seconds`` of wall time since the last checkpoint (0: never
    by time), and ``last`` always. The frame rule does not depend on where a run
    resumed, so checkpoints land on the same frames run after run.
    """

    def __init__(self, first, last, every, seconds, clock=time.monotonic):
        self.first, self.last = int(first), int(last)
        self.every, self.seconds = int(every), float(seconds)
        self._clock = clock
        self._since = clock()

    def due(self, frame):
        if frame >= self.last or (frame - self.first) % self.every == 0:
            return True
        return self.seconds > 0 and self._clock() - self._since >= self.seconds

    def written(self):
        """Call after each checkpoint: the wall-time rule counts from here."""
        self._since = self._clock()
