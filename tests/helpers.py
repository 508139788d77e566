"""Helpers for tests that run the solver (not fixtures: plain functions)."""

import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from foamfx.scene.model import LoadedScene, Scene, deep_merge, load

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "houdini_style_scenes"
TEST_SCENES = ROOT / "tests" / "scenes"


def assert_one_line(status, err, *needles):
    """Exit status 2 and exactly one stderr line, no traceback, containing every needle."""
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]


def scene_with(path, preset=None, **overrides):
    """Load a scene and deep-merge ``overrides`` (section -> dict) into it."""
    base = load(path, preset)
    merged = deep_merge(base.raw, overrides)
    return LoadedScene(Scene.model_validate(merged), base.path, preset, merged)


def run_solver(scene, frames):
    """A FlipSolver on ``scene`` advanced by ``frames`` frames; returns it."""
    from foamfx.solver.flip import FlipSolver

    solver = FlipSolver(scene)
    solver.initialize()
    for _ in range(frames):
        solver.advance_frame()
    return solver


def foamfx_cli(*args, timeout=600, **kwargs):
    """Run ``python -m foamfx ARGS`` and return the CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "foamfx", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, **kwargs)


def angular_momentum_about(x, v, mass, center):
    """Total orbital angular momentum (3,) of point masses about ``center``."""
    return mass * np.cross(x - np.asarray(center), v).sum(axis=0)


#: Thread-count comparisons mean nothing where numba has a single thread: skip them there.
needs_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                   reason="compares thread counts: needs >= 2 numba threads")


def write_old_layout(folder):
    """Rewrite the cache in ``folder`` as foamfx wrote caches before format 2: a manifest of
    ``format_version`` 1 without ``compression``, and each frame an uncompressed .npz holding one
    .npy per attribute plus ``__meta__`` (np.savez, as the old CacheWriter did). Returns
    {frame: {name: array}} of what the frames hold."""
    import json

    import foamfx.io.cache

    folder = Path(folder)
    cache = foamfx.io.cache.open(folder)
    held = {}
    for f in cache.frames:
        frame = cache[f]
        arrays = {name: np.array(frame[name]) for name in frame}
        meta = {k: v for k, v in frame.meta.items() if k != "encoding"}
        frame.close()
        with open(cache.path(f), "wb") as out:
            np.savez(out, **arrays, __meta__=np.array(json.dumps(meta, sort_keys=True)))
        held[f] = arrays
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["format_version"] = 1
    manifest.pop("compression", None)
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True))
    return held
