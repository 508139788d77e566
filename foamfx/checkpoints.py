"""Where checkpoints live in a cache folder, shared by the water solver and the foam pass.

``CACHE/checkpoints/state_NNNNNN.npz``, one per checkpointed frame. What a
checkpoint holds is each pass's own (foamfx.solver.checkpoint,
foamfx.foam.checkpoint); this module only names, lists and cleans them, so
the foam pass need not import the solver for it.
"""

import re
from pathlib import Path

from foamfx.atomic import remove_stale_temporaries

FOLDER = "checkpoints"
PATTERN = re.compile(r"^state_(\d{6})\.npz$")


def path_for(cache_dir, frame):
    return Path(cache_dir) / FOLDER / f"state_{int(frame):06d}.npz"


def available(cache_dir):
    """Sorted frames of ``cache_dir`` that have a checkpoint."""
    folder = Path(cache_dir) / FOLDER
    if not folder.is_dir():
        return []
    return sorted(int(m.group(1)) for p in folder.iterdir() if (m := PATTERN.match(p.name)))


def clean(cache_dir):
    """Remove temporaries a killed run left in the checkpoint folder."""
    remove_stale_temporaries(Path(cache_dir) / FOLDER)
