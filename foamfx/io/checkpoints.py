"""Where checkpoints live in a cache folder, shared by the water solver and the foam pass.

``CACHE/checkpoints/state_NNNNNN.npz``, one per checkpointed frame. What a
checkpoint holds is each pass's own (foamfx.solver.water_checkpoint,
foamfx.foam.foam_checkpoint); this module only names, lists and cleans them, so
the foam pass need not import the solver for it.
"""

import re
from pathlib import Path

import numpy as np

from foamfx.io.atomic import remove_stale_temporaries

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


def check_arrays(path, arrays, trailing):
    """Refuse a checkpoint whose particle arrays disagree in shape before a run resumes from it.

    ``arrays``: name -> array as loaded; ``trailing``: name -> the shape after
    the row axis (``(3,)``, ``()``, ...). CacheError naming the file and array.
    """
    from foamfx.core.errors import CacheError

    rows = None
    for name, a in arrays.items():
        want = tuple(trailing.get(name, ()))
        if a.ndim != 1 + len(want) or tuple(a.shape[1:]) != want:
            raise CacheError(f"{path}: {name}: shape {a.shape}, expected (n, {', '.join(map(str, want))})"
                             .replace(", )", ")") + "; rerun with --force")
        if rows is None:
            rows = a.shape[0]
        elif a.shape[0] != rows:
            raise CacheError(f"{path}: {name}: {a.shape[0]} rows where the other arrays have {rows}; "
                             "rerun with --force")


def load(path, prefix, trailing, extra=()):
    """(meta, arrays, extra_arrays) of the checkpoint file ``path``.

    ``arrays``: every array saved as ``prefix + name`` (checked against the
    per-row ``trailing`` shapes, :func:`check_arrays`); ``extra_arrays``: the
    arrays named in ``extra``; ``meta``: the JSON object saved as ``meta``.
    A missing or broken file is a CacheError naming it.
    """
    import json

    from foamfx.core.errors import CacheError
    from foamfx.core.paths import check_readable
    from foamfx.io.cache_schema import BROKEN_FILE_ERRORS

    check_readable(path, error=CacheError, missing="checkpoint missing")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise CacheError(f"{path}: not a checkpoint (a bare array); rerun with --force")
            meta = json.loads(str(data["meta"]))
            arrays = {k[len(prefix):]: data[k] for k in data.files if k.startswith(prefix)}
            others = {k: data[k] for k in extra}
    except BROKEN_FILE_ERRORS as e:
        raise CacheError(f"{path}: corrupt checkpoint ({e}); rerun with --force") from None
    if not isinstance(meta, dict):
        raise CacheError(f"{path}: meta: not a JSON object; rerun with --force")
    odd = [k for k, a in arrays.items() if a.dtype.kind not in "biuf"]
    if odd:
        raise CacheError(f"{path}: {prefix}{odd[0]}: {arrays[odd[0]].dtype} is not a number array; "
                         "rerun with --force")
    check_arrays(path, arrays, trailing)
    return meta, arrays, others


def restore_rng(path, rng, state):
    """Set ``rng`` to a checkpoint's saved state, or CacheError when it is not one of this generator."""
    from foamfx.core.errors import CacheError

    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as e:
        raise CacheError(f"{path}: rng: not a state of this random generator ({e}); rerun with --force") from None
