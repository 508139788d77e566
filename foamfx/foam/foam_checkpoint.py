"""Foam-pass checkpoints: the full state after a frame, so a killed pass resumes exactly.

``OUT/foam/checkpoints/state_NNNNNN.npz`` holds every :class:`FoamParticles`
array at full precision (float64 positions, velocities, lifespans ...), the
next free id, the RNG's bit-generator state and the pass fingerprint, written
atomically after the frame file. Restoring the newest one and going on gives
the frames an uninterrupted pass would have written. The newest two are kept.
(The solver keeps its own, :mod:`foamfx.solver.water_checkpoint`; the foam pass may
not import it.)
"""

import json

import numpy as np

from foamfx.io import checkpoints
from foamfx.io.atomic import atomic_open
from foamfx.core.errors import CacheError
from foamfx.foam.state import FoamParticles

from foamfx.io.checkpoints import FOLDER, available, clean, path_for  # noqa: F401 (re-exported)

KEEP = 2


def write(foam_dir, frame, foam, rng, next_id, fingerprint):
    """Checkpoint the state after ``frame``; prune all but the newest :data:`KEEP`."""
    path = path_for(foam_dir, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"foam_{k}": v for k, v in foam.arrays().items()}
    meta = {"frame": int(frame), "next_id": int(next_id), "rng": rng.bit_generator.state,
            "fingerprint": fingerprint}
    arrays["meta"] = np.array(json.dumps(meta))
    with atomic_open(path) as f:
        np.savez(f, **arrays)
    for old in available(foam_dir)[:-KEEP]:
        path_for(foam_dir, old).unlink(missing_ok=True)
    return path


def restore(foam_dir, frame, rng, fingerprint):
    """(FoamParticles, next_id) of the checkpoint of ``frame``; sets ``rng``'s state."""
    path = path_for(foam_dir, frame)
    meta, arrays, _ = checkpoints.load(path, "foam_", FoamParticles.TRAILING)
    foam = FoamParticles.from_arrays(arrays)
    if meta.get("fingerprint") != fingerprint:
        raise CacheError(f"{path}: fingerprint: the checkpoint is of other settings; rerun with --force")
    checkpoints.restore_rng(path, rng, meta.get("rng"))
    try:
        return foam, int(meta["next_id"])
    except (TypeError, ValueError, KeyError) as e:
        raise CacheError(f"{path}: next_id: corrupt checkpoint metadata ({e}); rerun with --force") from None
