"""Solver checkpoints: the full state after a frame, so a killed run resumes exactly.

``OUT/water/checkpoints/state_NNNNNN.npz`` holds every particle array at the
solver's own precision (float64 positions, velocities and angular momentum,
float32 affine matrices), the time, the next free id, the RNG state and the
pressure warm start. Emitters and colliders are functions of time, so the time
is their whole state. Restoring a checkpoint and continuing gives the same
frames as a run that never stopped. Only the newest few are kept.
"""

import json
import re
import zipfile
from pathlib import Path

import numpy as np

from foamfx.atomic import atomic_open, remove_stale_temporaries
from foamfx.errors import CacheError
from foamfx.solver.state import Particles

FOLDER = "checkpoints"
PATTERN = re.compile(r"^state_(\d{6})\.npz$")
KEEP = 2


def path_for(cache_dir, frame):
    return Path(cache_dir) / FOLDER / f"state_{int(frame):06d}.npz"


def available(cache_dir):
    folder = Path(cache_dir) / FOLDER
    if not folder.is_dir():
        return []
    return sorted(int(m.group(1)) for p in folder.iterdir() if (m := PATTERN.match(p.name)))


def clean(cache_dir):
    """Remove temporaries a killed run left in the checkpoint folder."""
    remove_stale_temporaries(Path(cache_dir) / FOLDER)


def write(cache_dir, frame, solver):
    """Checkpoint ``solver`` as the state of ``frame``; prune older checkpoints."""
    path = path_for(cache_dir, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    p = solver.particles
    # a dropped C is a zero view: storing it would write 36 zero bytes per particle
    arrays = {f"particles_{k}": v for k, v in p.arrays().items() if not (k == "C" and p.affine_dropped)}
    meta = {"frame": int(frame), "time": solver.time, "next_id": int(solver.next_id),
            "rng": solver.rng.bit_generator.state}
    arrays["meta"] = np.array(json.dumps(meta))
    arrays["pressure"] = solver.pressure.warm_start
    with atomic_open(path) as f:
        np.savez(f, **arrays)
    for old in available(cache_dir)[:-KEEP]:
        path_for(cache_dir, old).unlink(missing_ok=True)
    return path


def restore(cache_dir, frame, solver):
    """Load the checkpoint of ``frame`` into ``solver`` (built from the same scene)."""
    path = path_for(cache_dir, frame)
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            particles = Particles.from_arrays({k[len("particles_"):]: data[k] for k in data.files
                                               if k.startswith("particles_")})
            pressure = data["pressure"]
    except FileNotFoundError:
        raise CacheError(f"{path}: checkpoint missing") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise CacheError(f"{path}: corrupt checkpoint ({e}); rerun with --force") from None
    if pressure.shape != solver.grid.shape:
        raise CacheError(f"{path}: pressure: grid {pressure.shape} does not match the scene's "
                         f"{solver.grid.shape}; rerun with --force")
    solver.particles = particles
    solver.time = float(meta["time"])
    solver.next_id = int(meta["next_id"])
    solver.rng.bit_generator.state = meta["rng"]
    solver.pressure.warm_start = pressure
    solver.resort()
