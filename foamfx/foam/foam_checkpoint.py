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

from foamfx.io import cache_schema, checkpoints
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
    meta = cache_schema.validate_checkpoint_meta(meta, path)
    missing = [k for k in FoamParticles.names() if k not in arrays]
    if missing:
        raise CacheError(f"{path}: foam_{missing[0]}: array missing from the checkpoint; rerun with --force")
    foam = FoamParticles.from_arrays(arrays)
    if meta.fingerprint != fingerprint:
        raise CacheError(f"{path}: fingerprint: the checkpoint is of other settings; rerun with --force")
    checkpoints.restore_rng(path, rng, meta.rng)
    return foam, int(meta.next_id)
