"""``foamfx sim``: simulate a scene into OUT/water, resuming after the last finished frame.

Frame ``frames[0]`` is the initial state (t = 0); frame f is the state at
``(f - frames[0]) / fps`` seconds. After each frame the cache file and a
checkpoint are written (both atomically): a run killed at any moment keeps
every finished frame, and the next ``foamfx sim`` continues from the last frame
that has both. ``force=True`` starts over.
"""

import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from foamfx import __version__
from foamfx import cache as cache_io
from foamfx.frames import parse_frames as parse_frame_range
from foamfx.errors import CacheError, SceneError
from foamfx.scene import deep_merge, load
from foamfx.solver import checkpoint
from foamfx.solver.flip import FlipSolver


def parse_frames(text):
    """``"A:B"`` -> (A, B) inclusive: the shared grammar, both ends required."""
    span = parse_frame_range(text)
    if span is None or None in span or ":" not in text:
        raise SceneError(f"--frames: expected A:B with whole numbers, got {text!r}")
    return span


def load_scene(path, preset=None, frames=None):
    scene = load(path, preset)
    if frames is not None:
        merged = deep_merge(scene.raw, {"scene": {"frames": list(frames)}})
        from foamfx.scene import LoadedScene, Scene

        scene = LoadedScene(Scene.model_validate(merged), scene.path, preset, merged)
    return scene


def fingerprint(scene):
    """Hash of everything that shapes the simulation except the last frame number."""
    params = scene.model.model_dump(mode="json")
    params["scene"]["frames"] = params["scene"]["frames"][0]
    params["cameras"] = None  # cameras do not change the water
    params["foam"] = None  # nor do foam settings: re-tuning foam never re-simulates
    text = json.dumps(params, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def default_camera(solver):
    g = solver.grid
    center = g.origin_array + 0.5 * g.size
    extent = float(g.size.max())
    position = center + np.array([0.35 * extent, 0.45 * extent, 1.9 * extent])
    if g.is_2d:
        position = center + np.array([0.0, 0.0, 1.6 * extent])
    return {"name": "main", "position": position.tolist(), "look_at": center.tolist(),
            "up": [0.0, 1.0, 0.0], "fov_deg": 45.0}


def build_manifest(scene, solver):
    m = scene.model
    g = solver.grid
    cameras = [c.model_dump(mode="json") for c in m.cameras] or [default_camera(solver)]
    return {
        "kind": "water",
        "foamfx_version": __version__,
        "scene": {"name": m.scene.name, "path": str(scene.path.resolve()), "preset": scene.preset},
        "parameters": m.model_dump(mode="json"),
        "fingerprint": fingerprint(scene),
        "fps": m.scene.fps,
        "frame_start": m.scene.frames[0],
        "frame_end": m.scene.frames[1],
        "dx": g.dx,
        "dim": m.domain.dim,
        "domain": {"origin": list(g.origin), "size": g.size.tolist(), "resolution": list(g.shape)},
        "particle_radius": solver.particle_radius,
        "particle_volume": solver.particle_volume,
        "particle_mass": solver.particle_mass,
        "up_axis": "Y",
        "meters_per_unit": 1.0,
        "cameras": cameras,
        "seed": m.scene.seed,
    }


def _clear(water_dir):
    if not water_dir.exists():
        return
    for p in water_dir.glob("frame_*.npz"):
        p.unlink()
    shutil.rmtree(water_dir / checkpoint.FOLDER, ignore_errors=True)
    (water_dir / cache_io.MANIFEST).unlink(missing_ok=True)


def _resume_frame(water_dir, scene):
    """Last frame with both a frame file and a checkpoint, or None to start fresh."""
    if not (water_dir / cache_io.MANIFEST).exists():
        return None
    existing = cache_io.open(water_dir)
    if existing.manifest.get("fingerprint") != fingerprint(scene):
        raise SceneError(f"{water_dir}: holds a cache of a different scene or parameters "
                         f"(was {existing.manifest.get('scene', {}).get('name')!r}); "
                         "use --force to start over")
    done = set(existing.frames) & set(checkpoint.available(water_dir))
    return max(done) if done else None


def frame_meta(solver, stats, seconds):
    meta = {"time": solver.time, "seconds": seconds, "substeps": len(stats)}
    if stats:
        meta["pressure_iterations"] = [s.pressure_iterations for s in stats]
        meta["pressure_residual"] = max(s.pressure_residual for s in stats)
        stages = {}
        for s in stats:
            for k, v in s.seconds.items():
                stages[k] = stages.get(k, 0.0) + v
        meta["stage_seconds"] = stages
    return meta


def simulate(scene_path, out, preset=None, frames=None, force=False, quiet=False):
    """Run (or resume) a simulation; returns a summary dict."""
    scene = load_scene(scene_path, preset, frames)
    out = Path(out)
    water_dir = out / "water"
    if out.exists() and not out.is_dir():
        raise CacheError(f"{out}: --out exists and is not a directory")
    if force:
        _clear(water_dir)
    solver = FlipSolver(scene)
    writer = cache_io.CacheWriter(water_dir, cache_io.WATER_ATTRIBUTES)  # cleans its temporaries
    checkpoint.clean(water_dir)
    first, last = scene.model.scene.frames
    resume = _resume_frame(water_dir, scene)
    writer.write_manifest(build_manifest(scene, solver))
    started = time.perf_counter()
    if resume is None:
        solver.initialize()
        writer.write_frame(first, solver.frame_arrays(), frame_meta(solver, [], 0.0))
        checkpoint.write(water_dir, first, solver)
        resume = first
    else:
        checkpoint.restore(water_dir, resume, solver)
    bar = tqdm(total=last - first, initial=min(resume, last) - first, unit="frame", disable=quiet,
               desc=f"sim {scene.model.scene.name}", dynamic_ncols=True, leave=True)
    for frame in range(resume + 1, last + 1):
        t0 = time.perf_counter()
        stats = solver.advance_frame()
        seconds = time.perf_counter() - t0
        writer.write_frame(frame, solver.frame_arrays(), frame_meta(solver, stats, seconds))
        checkpoint.write(water_dir, frame, solver)
        iters = [s.pressure_iterations for s in stats]
        bar.set_postfix_str(f"frame {frame} | {len(stats)} substeps | {len(solver.particles):,} particles"
                            f" | pcg {max(iters)} it | {seconds:.2f} s/frame")
        bar.update(1)
    bar.close()
    return {"out": str(water_dir), "frames": (first, last), "resumed_from": resume,
            "particles": len(solver.particles), "seconds": time.perf_counter() - started}
