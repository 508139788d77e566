"""``foamfx sim``: simulate a scene into OUT/water, resuming from the last checkpoint.

Frame ``frames[0]`` is the initial state (t = 0); frame f is the state at
``(f - frames[0]) / fps`` seconds. Every frame's cache file is written; a
checkpoint follows :class:`foamfx.solver.water_checkpoint.Schedule` and always the
last frame. Both are atomic, their fsync overlapping the next frame's
simulation (:class:`foamfx.io.atomic.BackgroundSync`). A run killed at any moment
keeps every finished frame; the next ``foamfx sim`` restores the newest
checkpoint whose frames are all on disk and simulates on from there, writing
the frames after it again with the same content (the solver is
deterministic). ``force=True`` starts over.

Solver failures (a pressure solve stopped at its iteration cap, a frame that
needed more substeps than ``max_substeps``) print one warning line per frame,
are counted in the frame's metadata and, as running totals, in the manifest,
and with ``strict=True`` stop the run after that frame is written
(NumericalError, exit status 3).
"""

import contextlib
import math
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from foamfx.io import cache as cache_io
from foamfx.solver import preflight
from foamfx.io.failures import FailureLog
from foamfx.io.atomic import BackgroundSync
from foamfx.io.lock import locks_output
from foamfx.scene.storage import precision_of
from foamfx.core.errors import CacheError, NumericalError, SceneError
from foamfx.scene.model import LoadedScene, Scene, deep_merge, load
from foamfx.solver import water_checkpoint as checkpoint
from foamfx.solver.flip import FlipSolver
from foamfx.solver.manifest import build_manifest, clear_water, fingerprint


def load_scene(path, preset=None, frames=None):
    """The scene at ``path`` with ``preset``; ``frames`` (first, last) overrides ``scene.frames``,
    an end that is None keeping the scene's (``--frames A:``, ``:B``)."""
    scene = load(path, preset)
    if frames is not None:
        frames = [own if given is None else given for given, own in zip(frames, scene.model.scene.frames)]
        if frames[1] < frames[0]:
            raise SceneError(f"--frames: {frames[0]}:{frames[1]} (with {scene.path}'s scene.frames "
                             f"{list(scene.model.scene.frames)}): the last frame is before the first")
        merged = deep_merge(scene.raw, {"scene": {"frames": frames}})
        scene = LoadedScene(Scene.model_validate(merged), scene.path, preset, merged)
    return scene


def _resume_frame(water_dir, scene):
    """The newest checkpoint (up to the last frame) whose frames are all on disk, or None."""
    if not (water_dir / cache_io.MANIFEST).exists():
        return None
    existing = cache_io.open(water_dir)
    if not existing.frames:
        return None  # a run that stopped before its first frame (e.g. seeding): nothing to keep
    if existing.manifest.get("fingerprint") != fingerprint(scene):
        raise SceneError(f"{water_dir}: holds a cache of a different scene or parameters "
                         f"(was {existing.manifest.get('scene', {}).get('name')!r}); "
                         "use --force to start over")
    first, last = scene.model.scene.frames
    frames = set(existing.frames)
    for k in reversed(checkpoint.available(water_dir)):
        if k <= last and frames.issuperset(range(first, k + 1)):
            return k
    return None


def frame_meta(solver, stats, seconds):
    """The ``__meta__`` of a frame file; ``stats`` is the frame's FrameStats (None for the first)."""
    meta = {"time": solver.time, "seconds": seconds, "substeps": len(stats or ())}
    if stats:
        meta["pressure_iterations"] = [s.pressure_iterations for s in stats]
        meta["pressure_residual"] = max(s.pressure_residual for s in stats)
        meta["pressure_converged"] = [s.pressure_converged for s in stats]
        meta["max_speed"] = stats.max_speed
        meta["substeps_needed"] = stats.substeps_needed
        meta["cells_per_substep"] = stats.cells_per_substep
        meta["failures"] = {"pressure_unconverged": stats.pressure_unconverged,
                            "substeps_capped": stats.substeps_capped}
        stages = {}
        for s in stats:
            for k, v in s.seconds.items():
                stages[k] = stages.get(k, 0.0) + v
        meta["stage_seconds"] = stages
    return meta


def failure_message(frame, stats, params):
    """One line saying what went wrong in ``frame``, or None."""
    parts = []
    unconverged = stats.pressure_unconverged
    if unconverged:
        worst = max(s.pressure_residual for s in stats if not s.pressure_converged)
        parts.append(f"pressure solve stopped at max_iterations = {params.pressure.max_iterations} in "
                     f"{unconverged} of {len(stats)} substeps (relative residual {worst:.2g}, tolerance "
                     f"{params.pressure.tolerance:g}); raise solver.pressure.max_iterations")
    if stats.substeps_capped:
        band = math.ceil(params.cfl) + 2
        parts.append(f"needs {stats.substeps_needed} substeps (max |v| {stats.max_speed:.3g} m/s, cfl "
                     f"{params.cfl:g}) but max_substeps = {stats.max_substeps}: particles may cross "
                     f"{stats.cells_per_substep:.1f} cells per substep, velocities reach {band} cells "
                     "past the water; raise solver.max_substeps")
    return f"frame {frame}: " + "; ".join(parts) if parts else None


class FrameSnapshot:
    """The cache attributes of the solver's state, copied into arrays kept from frame to frame.

    The background writer reads them while the next frame simulates, so they
    must be copies; reusing them rather than allocating each frame saves the
    page faults of fresh memory (1.2 s a frame of the 1.5 s the writing cost at
    128^3 on the development machine). :meth:`take` waits until the previous
    frame's file is written before it overwrites the arrays.
    """

    def __init__(self, attributes):
        self.attributes = attributes
        self._store = {}
        self._written = None

    def _array(self, name, n):
        spec = self.attributes[name]
        store = self._store.get(name)
        if store is None or store.shape[0] < n:
            store = self._store[name] = np.empty(spec.shape(n + n // 4), dtype=spec.dtype)
        return store[:n]

    def take(self, solver):
        if self._written is not None:
            self._written.wait()
        n = len(solver.particles)
        out = {name: self._array(name, n) for name in self.attributes}
        for name, a in solver.frame_arrays(omega_out=out["omega"],
                                           acceleration_vector_out=out["acceleration_vector"]).items():
            if a is not out[name]:
                np.copyto(out[name], a, casting="same_kind")
        return out

    def handed_over(self, written):
        """``written``: the writer's event for the frame made of these arrays."""
        self._written = written


def _interval(name, value, default, minimum):
    value = default if value is None else value
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= minimum):
        raise SceneError(f"--{name.replace('_', '-')}: must be a number >= {minimum}, got {value!r}")
    return value


@locks_output("out", "sim")
def simulate(scene, out, preset=None, frames=None, force=False, quiet=False, strict=False,
             checkpoint_every=None, checkpoint_seconds=None, skip_preflight=False, cache_precision=None):
    """Run (or resume) a simulation; returns a summary dict.

    scene : scene file path, or a loaded :class:`foamfx.scene.model.LoadedScene`
    (then ``preset`` and ``frames`` are ignored). force : discard an existing
    cache and start over. skip_preflight : run although the memory or disk
    estimate says it will not fit (``--no-preflight``; the scene checks still
    apply). strict : stop with NumericalError (exit 3) after the first frame
    with a solver failure.
    checkpoint_every (frames), checkpoint_seconds (wall seconds, 0 = off):
    override the scene's ``[solver]`` keys. The summary holds the frame range,
    the frame resumed from, the particle count, wall seconds, the failure
    totals, each simulated frame's FrameStats (``frame_stats``) and its
    seconds of simulation, cache writing and checkpointing (``timings``).
    cache_precision : "lossless" or "quantized" frames (``--cache-precision``); None: the
    scene's ``[cache] precision``. Checkpoints keep the solver's full precision either way.
    """
    if not isinstance(scene, LoadedScene):
        scene = load_scene(scene, preset, frames)
    if scene.model.prescribed is not None:  # water from a formula (Fig. 9's wave), not the solver
        from foamfx.solver.prescribed import simulate_prescribed

        return simulate_prescribed(scene, out, force=force, quiet=quiet, cache_precision=cache_precision)
    params = scene.model.solver
    every = int(_interval("checkpoint_every", checkpoint_every, params.checkpoint_every, 1))
    seconds = float(_interval("checkpoint_seconds", checkpoint_seconds, params.checkpoint_seconds, 0))
    out = Path(out)
    water_dir = out / "water"
    if out.exists() and not out.is_dir():
        raise CacheError(f"{out}: --out exists and is not a directory")
    first, last = scene.model.scene.frames
    written = len(list(water_dir.glob("frame_*.npz"))) if water_dir.is_dir() and not force else 0
    # checked before --force discards anything: a run refused here leaves the old cache alone
    for line in preflight.check(scene, out, frames_left=max(1, last - first + 1 - written),
                                force=skip_preflight):
        print(f"foamfx sim: warning: {line}", file=sys.stderr)
    if force:
        clear_water(water_dir)
    solver = FlipSolver(scene)
    writer = cache_io.CacheWriter(water_dir, cache_io.WATER_ATTRIBUTES,  # cleans its temporaries
                                  precision_of(scene.model, cache_precision))
    checkpoint.clean(water_dir)
    resume = _resume_frame(water_dir, scene)
    sync = BackgroundSync()
    try:
        return _run(scene, solver, writer, water_dir, sync, resume, quiet, strict,
                    checkpoint.Schedule(first, last, every, seconds))
    except BaseException:
        # keep what is finished (a frame written before the error, --strict's checkpoint),
        # and report the error that stopped the run, not a later one of the writer
        with contextlib.suppress(Exception):
            sync.wait()
        raise


def _run(scene, solver, writer, water_dir, sync, resume, quiet, strict, schedule):
    first, last = schedule.first, schedule.last
    started = time.perf_counter()
    snapshot = FrameSnapshot(writer.attributes)
    if resume is None:
        failures = FailureLog()
        solver.initialize()  # seeding can refuse the scene: no manifest is written before it succeeds
        writer.write_manifest(build_manifest(scene, solver, failures))
        snapshot.handed_over(writer.write_frame(first, snapshot.take(solver), frame_meta(solver, None, 0.0),
                                                sync=sync))
        if first == last:
            checkpoint.write(water_dir, first, solver, {"failures": failures.as_dict()}, sync)
        resume = first
    else:
        failures = FailureLog(checkpoint.restore(water_dir, resume, solver).get("failures"))
        writer.write_manifest(build_manifest(scene, solver, failures))
    bar = tqdm(total=last - first, initial=min(resume, last) - first, unit="frame", disable=quiet,
               desc=f"sim {scene.model.scene.name}", dynamic_ncols=True, leave=True)
    frame_stats, timings = [], []
    try:
        for frame in range(resume + 1, last + 1):
            t0 = time.perf_counter()
            stats = solver.advance_frame()
            t1 = time.perf_counter()
            snapshot.handed_over(writer.write_frame(frame, snapshot.take(solver),
                                                    frame_meta(solver, stats, t1 - t0), sync=sync))
            failed = failures.record(frame, stats)
            if failed:  # the running totals, after the frame in the write order
                writer.write_manifest(build_manifest(scene, solver, failures), sync=sync)
                bar.write(f"foamfx sim: warning: {failure_message(frame, stats, scene.model.solver)}",
                          file=sys.stderr)
            t2 = time.perf_counter()
            saved = (failed and strict) or schedule.due(frame)
            if saved:
                checkpoint.write(water_dir, frame, solver, {"failures": failures.as_dict()}, sync)
                schedule.written()
            t3 = time.perf_counter()
            frame_stats.append(stats)
            timings.append({"frame": frame, "simulate_s": t1 - t0, "write_s": t2 - t1,
                            "checkpoint_s": t3 - t2, "checkpointed": saved})
            iters = [s.pressure_iterations for s in stats]
            bar.set_postfix_str(f"frame {frame} | {len(stats)} substeps | {len(solver.particles):,} particles"
                                f" | pcg {max(iters)} it | {t1 - t0:.2f} s/frame"
                                + (f" | {failures.frames} failed frames" if failures.frames else ""))
            bar.update(1)
            if failed and strict:
                raise NumericalError(f"{writer.folder / cache_io.frame_filename(frame)}: --strict: "
                                     f"{failure_message(frame, stats, scene.model.solver)}")
    finally:
        bar.close()
    t_wait = time.perf_counter()
    sync.wait()
    return {"out": str(water_dir), "frames": (first, last), "resumed_from": resume,
            "particles": len(solver.particles), "seconds": time.perf_counter() - started,
            "failures": failures.as_dict(), "frame_stats": frame_stats, "timings": timings,
            "final_sync_s": time.perf_counter() - t_wait}
