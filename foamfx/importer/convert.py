"""``foamfx import``: another solver's particle sequence -> OUT/water in foamfx's cache format.

The frames are read in order (:mod:`foamfx.importer.readers`), their missing
ids and velocities filled in and d, omega and L derived by id
(:mod:`foamfx.importer.derive`), and each frame written atomically through
:class:`foamfx.io.cache.CacheWriter` as ``foamfx sim`` writes them. Every
``checkpoint_every`` frames and at the last one a full-precision state
(``import_state.npz``: ids, positions, velocities, L of that frame) is saved;
a rerun resumes after the newest state whose frames are all on disk and skips
finished frames, ``force=True`` starts over. The manifest carries what the
foam pass needs (dx, particle radius / mass / inertia, fps, domain, cameras,
the scene ``parameters`` with colliders and ``[foam]``) and, under ``import``,
where it came from and what was measured (spacing, id matching).

This module imports nothing from foamfx.solver: the kernels it shares with
the solver live in foamfx.kernels.
"""

import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from foamfx.io import cache as cache_io
from foamfx.core import limits
from foamfx.io import cache_schema
from foamfx.core.paths import check_readable
from foamfx.io.atomic import BackgroundSync
from foamfx.core.errors import CacheError, FoamfxError, SceneError
from foamfx.io.water_manifest import clear_water, water_manifest
from foamfx.core.frames import select_frames
from foamfx.importer import derive
from foamfx.importer.readers import open_source
from foamfx.importer.scene import ImportScene

STATE = "import_state.npz"
OMEGA_METHODS = ("torque", "vorticity")
#: Default omega method: the one whose omega correlates best with foamfx's own in-solver omega
#: on the dam break (docs/import.md, "Which omega").
DEFAULT_OMEGA = "torque"
#: Id matching searches within this many particle spacings of the prediction.
MATCH_RADIUS = 1.0


def fingerprint(source, first, method, scene_hash, colliders):
    text = json.dumps({"source": source.describe(), "first": first, "method": method, "fps": source.fps,
                       "map": source.mapping, "scene": scene_hash, "colliders": colliders}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _clear(water_dir):
    clear_water(water_dir, STATE)


def _load_state(water_dir, fp, frames):
    """The saved state to resume after, or None (start at the first frame)."""
    manifest_path = water_dir / cache_io.MANIFEST
    if not os.path.lexists(manifest_path):  # a broken link is refused by the open below
        return None, None
    old = cache_io.open(water_dir).manifest
    if old.get("fingerprint") != fp:
        raise SceneError(f"{manifest_path}: fingerprint: {water_dir} holds an import of another source or "
                         "with other options (or a simulation); use --force to start over")
    cache_schema.validate_import_resume(old, manifest_path)  # what the resumed frames are derived with
    path = water_dir / STATE
    if not os.path.lexists(path):
        return None, old
    check_readable(path, error=CacheError)
    try:
        with np.load(path, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise CacheError(f"{path}: not an import state (a bare array); rerun with --force")
            state = {k: z[k] for k in z.files}
    except cache_schema.BROKEN_FILE_ERRORS as e:
        raise CacheError(f"{path}: corrupt import state ({e}); rerun with --force") from None
    cache_schema.check_import_state(state, path)
    k = int(state["frame"])
    done = set(cache_io.open(water_dir).frames)
    if k not in frames or not done.issuperset(f for f in frames if f <= k):
        return None, old
    return state, old


def _save_state(water_dir, frame, track, next_id, bounds, sync):
    """Queue the full-precision state after ``frame`` behind the frame files (``sync``: BackgroundSync)."""
    arrays = {"frame": np.int64(frame), "next_id": np.int64(next_id), "lower": bounds[0], "upper": bounds[1],
              **{k: track[k] for k in ("ids", "x", "v", "pred_v", "L")}}
    sync.write(water_dir / STATE, lambda f: np.savez(f, **arrays))


def import_sequence(src, out, fps=None, frames=None, mapping=None, prim=None, omega=None, scene=None, preset=None,
                    colliders=(), force=False, quiet=False, checkpoint_every=10):
    """Import ``src`` into ``out``/water; returns a summary dict (frames, particles, seconds, stats)."""
    omega = omega or DEFAULT_OMEGA
    if omega not in OMEGA_METHODS:
        raise FoamfxError(f"--omega: {omega!r}: expected one of {', '.join(OMEGA_METHODS)}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CacheError(f"{out}: --out exists and is not a directory")
    source = open_source(src, mapping, prim, fps)
    frames = select_frames(source.frames, frames, within=src)
    water_dir = out / "water"
    setup = ImportScene(scene, source, water_dir, colliders, preset)
    fp = fingerprint(source, frames[0], omega, [setup.scene_hash, preset], setup.collider_keys)
    if force:
        _clear(water_dir)
    writer = cache_io.CacheWriter(water_dir, cache_io.WATER_ATTRIBUTES)
    state, old = _load_state(water_dir, fp, frames)
    started = time.perf_counter()
    run = _Run(source, frames, setup, writer, omega, fp, quiet, checkpoint_every)
    if state is not None and state["frame"] == frames[-1]:
        return {"out": str(water_dir), "frames": (frames[0], frames[-1]), "skipped": len(frames), "written": 0,
                "seconds": time.perf_counter() - started, "manifest": old}
    return run.go(state, old, started)


class _Run:
    """One import: the frame loop and the state carried through it."""

    def __init__(self, source, frames, setup, writer, omega, fp, quiet, checkpoint_every):
        self.source, self.frames, self.setup, self.writer = source, frames, setup, writer
        self.omega, self.fp, self.quiet, self.every = omega, fp, quiet, int(checkpoint_every)
        self.dt = 1.0 / source.fps
        self.work = {}
        self.stats = {"matched": 0, "unmatched": 0, "frames_matched": 0, "new_ids": 0}
        self.timings = []
        #: seconds spent per stage over the whole run (the benchmark's breakdown)
        self.seconds = {"read": 0.0, "ids": 0.0, "velocity": 0.0, "derive": 0.0, "write": 0.0}

    # -- the frame loop --------------------------------------------------------------------------

    def go(self, state, old, started):
        frames, first = self.frames, self.frames[0]
        if state is None:
            sf = self.source.read(first)
            distinct = np.unique(sf.position, axis=0).shape[0] if sf.position.shape[0] >= 8 else 0
            if distinct < 8:
                raise FoamfxError(f"{sf.where}: spacing: {distinct} distinct points (fewer than 8): cannot estimate "
                                  "the particle spacing")
            extent = sf.position.max(axis=0) - sf.position.min(axis=0)
            if not (extent > derive.MIN_SPACING).all():
                raise FoamfxError(f"{sf.where}: spacing: the points span {extent.min():.3g} m along one axis: "
                                  "flat or coincident points have no particle spacing")
            limits.check_memory(limits.import_memory(sf.position.shape[0]), sf.where,
                                f"importing frames of {sf.position.shape[0]:,} points", "import fewer points")
            self.spacing = derive.estimate_spacing(sf.position)
            if not derive.MIN_SPACING <= self.spacing["spacing"] < np.inf or not self.spacing["nearest_median"] > 0:
                raise FoamfxError(f"{sf.where}: spacing: {self.spacing['spacing']:.3g} m from a nearest-neighbour "
                                  f"distance of {self.spacing['nearest_median']:.3g} m: the points coincide "
                                  "(or lost their precision)")
            self.props = self.setup.particle_properties(self.spacing["spacing"])
            self.bounds = [sf.position.min(axis=0), sf.position.max(axis=0)]
            read, track, self.next_id, todo = None, None, 0, frames
            self.pending = sf
        else:
            imp = old["import"]
            self.spacing, self.props = imp["spacing"], imp["particles"]
            self.stats.update(imp.get("id_matching", {}))
            self.bounds = [state["lower"], state["upper"]]
            k = int(state["frame"])
            track = {n: state[n] for n in ("ids", "x", "v", "pred_v", "L")}
            read = {"x": track["x"], "ids": track["ids"], "pred_v": track["pred_v"], "frame": k}
            self.next_id = int(state["next_id"])
            todo = [f for f in frames if f > k]
            self.pending = None
        if state is not None:  # a fresh import writes its manifest behind its first frame (never one alone)
            self.writer.write_manifest(self.manifest())
        bar = tqdm(total=len(frames), initial=len(frames) - len(todo), unit="frame", disable=self.quiet,
                   desc="import", dynamic_ncols=True)
        written = 0
        sync = self.sync = BackgroundSync()  # frame files fsync while the next frame is read and derived
        try:
            for frame, cur in self._resolved(todo, read):
                t0 = time.perf_counter()
                track = self._emit(frame, cur, track)
                written += 1
                if written == 1 and state is None:
                    self.writer.write_manifest(self.manifest(), sync=sync)
                if frame == frames[-1] or (frame != first and (frame - first) % self.every == 0):
                    _save_state(self.writer.folder, frame, track, self.next_id, self.bounds, sync)
                    self.writer.write_manifest(self.manifest(), sync=sync)
                self.timings.append(time.perf_counter() - t0)
                bar.set_postfix_str(f"frame {frame} | {cur['x'].shape[0]:,} particles")
                bar.update(1)
        except BaseException:
            with contextlib.suppress(Exception):  # keep what is finished; report the first error
                sync.wait()
            raise
        finally:
            bar.close()
        sync.wait()
        return {"out": str(self.writer.folder), "frames": (frames[0], frames[-1]),
                "skipped": len(frames) - len(todo), "written": written,
                "seconds": time.perf_counter() - started, "stage_seconds": dict(self.seconds),
                "manifest": self.manifest()}

    def _read(self, frame):
        if self.pending is not None and self.pending.frame == frame:
            sf, self.pending = self.pending, None
            return sf
        t0 = time.perf_counter()
        sf = self.source.read(frame)
        self.seconds["read"] += time.perf_counter() - t0
        return sf

    def _resolved(self, todo, before):
        """(frame, {x, ids, v, pred_v, matched}) with ids and velocities filled in, in order.

        ``before``: the frame before ``todo[0]`` as read (x, ids, pred_v), or None.
        A frame without velocities is handed on once the next one is read
        (central differences need it).
        """
        prev, waiting = before, None
        for frame in todo:
            sf = self._read(frame)
            self.bounds = [np.minimum(self.bounds[0], sf.position.min(axis=0, initial=np.inf)),
                           np.maximum(self.bounds[1], sf.position.max(axis=0, initial=-np.inf))]
            cur = {"frame": frame, "x": sf.position, "v": sf.velocity, "matched": None, "where": sf.where}
            t0 = time.perf_counter()
            if sf.ids is not None:
                cur["ids"] = sf.ids
            elif prev is None:
                cur["ids"] = np.arange(self.next_id, self.next_id + sf.position.shape[0], dtype=np.int64)
                self.next_id += sf.position.shape[0]
            else:
                radius = MATCH_RADIUS * self.spacing["spacing"]
                ids, matched, self.next_id = derive.match_ids(prev["x"], prev["pred_v"], prev["ids"], sf.position,
                                                              sf.velocity, self.dt, radius, self.next_id)
                cur["ids"], cur["matched"] = ids, matched
                self._count_matches(matched, prev["x"].shape[0], sf.position.shape[0])
            if sf.ids is not None:
                self.next_id = max(self.next_id, int(sf.ids.max(initial=-1)) + 1)
            self.seconds["ids"] += time.perf_counter() - t0
            if sf.velocity is not None:
                cur["pred_v"] = sf.velocity
            elif prev is not None:
                cur["pred_v"], _ = derive.difference_velocity(prev["x"], prev["ids"], sf.position, cur["ids"], self.dt)
            else:
                cur["pred_v"] = np.zeros_like(sf.position)
            if waiting is not None:
                yield waiting["frame"], self._finish(waiting, waiting.get("before"), cur)
                waiting = None
            if cur["v"] is not None:
                yield frame, cur
            else:
                cur["before"] = prev
                waiting = cur
            prev = {"x": cur["x"], "ids": cur["ids"], "pred_v": cur["pred_v"], "frame": frame}
        if waiting is not None:
            yield waiting["frame"], self._finish(waiting, waiting.get("before"), None)

    def _finish(self, cur, before, nxt):
        t0 = time.perf_counter()
        pair = (lambda c: None if c is None else (c["x"], c["ids"]))
        cur["v"] = derive.central_velocity(pair(before), (cur["x"], cur["ids"]), pair(nxt), self.dt)
        self.seconds["velocity"] += time.perf_counter() - t0
        return cur

    def _count_matches(self, matched, before, now):
        s = self.stats
        s["matched"] += int(matched)
        s["unmatched"] += int(min(before, now) - matched)
        s["new_ids"] += int(now - matched)
        s["frames_matched"] += 1

    def _emit(self, frame, cur, track):
        """Derive d, omega, L of one frame and write it; returns the track for the next frame."""
        t0 = time.perf_counter()
        x, v, ids = cur["x"], np.ascontiguousarray(cur["v"], dtype=np.float64), cur["ids"]
        n = x.shape[0]
        rows = np.full(n, -1, dtype=np.int64) if track is None else derive.index_by_id(track["ids"], ids)
        p, g = self.props, self.setup.gravity
        empty = np.zeros((1, 3))
        v_before, L_before, a, d = derive.frame_change(v, rows, track["v"] if track else empty,
                                                       track["L"] if track else empty, g, self.dt)
        if self.omega == "torque" and track is not None:
            L, om = derive.torque_step(x, v, v_before, L_before, g, p["mass"], self.dt, p["h"],
                                       self.setup.lattice_origin, p["inertia"], self.work)
        elif self.omega == "torque":
            L, om = np.zeros_like(x), np.zeros_like(x)
        else:
            L, om = derive.vorticity_omega(x, v, p["h"], p["inertia"])
        meta = {"time": (frame - self.frames[0]) / self.source.fps, "source": cur.get("where"),
                "ids_matched": cur["matched"]}
        t1 = time.perf_counter()
        self.seconds["derive"] += t1 - t0
        self.writer.write_frame(frame, {"id": ids, "position": x, "velocity": v, "omega": om,
                                        "angular_momentum": L, "acceleration": d, "acceleration_vector": a},
                                meta, sync=self.sync)
        self.seconds["write"] += time.perf_counter() - t1
        return {"ids": ids, "x": x, "v": v, "pred_v": cur["pred_v"], "L": L}

    # -- manifest --------------------------------------------------------------------------------

    def _cameras(self, parameters):
        """The manifest cameras: the scene's, USD references read (foamfx.world.camera_usd)."""
        from foamfx.world.camera_usd import scene_camera_dicts
        from foamfx.scene.model import Scene

        model = Scene.model_validate(parameters)
        where = self.setup.scene_path if self.setup.scene_path is not None else "import"
        return scene_camera_dicts(model.cameras, where, self.source.fps)

    def manifest(self):
        s, p = self.setup, self.props
        domain, parameters = s.domain_and_parameters(self.bounds, p["dx"], self.frames, self.source.fps)
        s_ = self.stats
        pairs = s_["matched"] + s_["unmatched"]
        return water_manifest(
            scene_name=parameters["scene"]["name"], scene_path=s.scene_path, preset=s.preset,
            parameters=parameters, fingerprint=self.fp, fps=self.source.fps,
            frames=(self.frames[0], self.frames[-1]), dx=p["dx"], dim=3, domain=domain,
            particle_radius=p["radius"], particle_volume=p["volume"], particle_mass=p["mass"],
            particle_inertia=p["inertia"], cameras=self._cameras(parameters), seed=0,
            **{"import": {"source": self.source.describe(), "omega_method": self.omega, "spacing": self.spacing,
                          "particles": p,
                          "bounds": [list(map(float, self.bounds[0])), list(map(float, self.bounds[1]))],
                          "id_matching": dict(s_, unmatched_fraction=(s_["unmatched"] / pairs if pairs else 0.0)),
                          "colliders": s.collider_keys}})
