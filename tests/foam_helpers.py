"""Helpers for the foam-pass tests (plain functions, not fixtures).

The water cache's ``acceleration`` is being redefined as the frame acceleration
``d = |v(t_f) - v(t_f-1)| / dt_f`` per particle (by id; 0 at the first frame and
for particles new in a frame). :func:`with_frame_acceleration` rewrites a
simulated cache that way, so the foam tests measure the d the foam pass is
designed for whichever definition the solver on this branch writes.
"""

from pathlib import Path

import numpy as np

from foamfx.io import cache as cache_io
from foamfx.foam.foam_pass import run_foam
from foamfx.solver.simulate import simulate

from helpers import SCENES


def frame_acceleration(ids, v, prev_ids, prev_v, fps):
    """(n,) |v - v_prev| * fps matched by id; 0 where a particle has no previous frame."""
    d = np.zeros(len(ids))
    if prev_ids is None or len(prev_ids) == 0:
        return d
    order = np.argsort(prev_ids)
    pos = np.clip(np.searchsorted(prev_ids, ids, sorter=order), 0, len(prev_ids) - 1)
    found = prev_ids[order[pos]] == ids
    d[found] = np.linalg.norm(v[found].astype(np.float64) - prev_v[order[pos[found]]], axis=1) * fps
    return d


def with_frame_acceleration(src, dst):
    """Copy water cache ``src`` to ``dst`` (a cache folder) with d = the frame acceleration."""
    water = cache_io.open(src)
    writer = cache_io.CacheWriter(dst, water.attributes)
    manifest = dict(water.manifest)
    manifest.pop("attributes", None)
    writer.write_manifest(manifest)
    prev_ids = prev_v = None
    for f in water.frames:
        frame = water[f]
        arrays = {k: np.asarray(frame[k]) for k in water.attributes}
        v = arrays["velocity"].astype(np.float64)
        arrays["acceleration"] = frame_acceleration(arrays["id"], v, prev_ids, prev_v, water.fps)
        writer.write_frame(f, arrays, frame.meta)
        prev_ids, prev_v = arrays["id"], v
    return cache_io.open(dst)


def scene_file(folder, base, name=None, **presets):
    """A copy of ``SCENES/base`` with extra ``[presets.NAME]`` tables (dicts of dotted keys -> TOML text)."""
    text = (SCENES / base).read_text()
    for preset, keys in presets.items():
        text += f"\n[presets.{preset}]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items())
    path = Path(folder) / (name or base)
    path.write_text(text)
    return path


def shot_water(tmp_path_factory, base, preset, **presets):
    """(scene file, water cache folder with frame accelerations) of ``base`` [``preset``], made once per session.

    ``presets`` adds ``[presets.NAME]`` tables to a copy of the scene (dotted keys -> TOML text).
    """
    root = tmp_path_factory.getbasetemp() / "foam_shots"
    key = f"{Path(base).stem}_{preset}"
    scene = Path(root) / f"{key}.toml"
    water = Path(root) / f"{key}_d" / "water"
    if not (water / cache_io.MANIFEST).exists():
        root.mkdir(parents=True, exist_ok=True)
        scene = scene_file(root, base, f"{key}.toml", **presets)
        simulate(scene, root / key, preset=preset, quiet=True)
        with_frame_acceleration(root / key / "water", water)
    return scene, water


def births_per_frame(foam_dir):
    """{frame: particles born in that frame} of a foam cache."""
    foam = cache_io.open(foam_dir)
    return {f: int(foam[f].meta["born"]) for f in foam.frames}


def foam_pass(scene, water, out, **kwargs):
    """run_foam with quiet=True; returns the opened foam cache."""
    run_foam(scene, water, out, quiet=True, **kwargs)
    return cache_io.open(Path(out) / "foam")
