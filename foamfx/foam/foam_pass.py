"""``foamfx foam``: the foam pass over a finished water cache, frame by frame, resumable.

One pass reads ``WATER`` (never writes it) and writes ``OUT/foam``::

    OUT/foam/manifest.json          kind "foam", the water it read, its own parameters
    OUT/foam/frame_NNNNNN.npz       the foam of frame N (cache.FOAM_ATTRIBUTES)
    OUT/foam/checkpoints/           full-precision state after the newest frames
    OUT/foam/maps/                  with --maps: Z, D, F, C, C* per frame (foam/maps.py)

Per frame f (the first frame of the pass gets births only)::

    water = WaterFrame.from_cache_frame(cache[f])
    for name, stage in stages:            # motion, dissolution (issue 11), in order
        stats[name] = stage(foam, water_prev, water, ctx, rng)
    born, stats["birth"] = birth.emit(water, ctx, rng, next_id, f)
    foam.append(born); write frame f; write checkpoint f

A stage is any ``fn(foam, water_prev, water, ctx, rng) -> dict`` that updates
``foam`` (FoamParticles) in place; :func:`default_stages` lists them. A pass
killed at any point resumes after the last frame that has both its file and
its checkpoint and writes the same frames an uninterrupted pass would.
"""

import hashlib
import json
import os
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from foamfx import __version__
from foamfx.core import limits
from foamfx.io import cache as cache_io
from foamfx.io import cache_schema
from foamfx.core.paths import check_readable
from foamfx.world.camera import select_camera
from foamfx.core.errors import CacheError, FoamfxError, SceneError
from foamfx.foam import foam_checkpoint as checkpoint, diagnostics, dissolution, motion
from foamfx.foam.birth import Birth, load_mask
from foamfx.foam.context import context_from_water
from foamfx.scene.foam import RUN_SETTINGS
from foamfx.foam.settings import load_settings
from foamfx.foam.state import FoamParticles
from foamfx.foam.water import WaterFrame
from foamfx.core.frames import select_frames
from foamfx.io.lock import locks_output


def _dissolution_stage(foam, water_prev, water, ctx, rng):
    return dissolution.dissolve(foam, ctx, rng)


def default_stages():
    """The stages run on the living foam before birth, in order: ``[(name, fn), ...]``.

    motion (advection by the id-interpolated water, Eqs. 14-15, types, solids),
    then dissolution (lifespan, screen-density culling, opacity ramps).
    """
    return [("motion", motion.advance), ("dissolution", _dissolution_stage)]


def frame_digest(path):
    """Content digest of one cache frame: the CRC-32 of every array, from the npz's zip directory.

    np.savez stores a CRC-32 of each array it writes; reading the zip's central
    directory gets them all without reading the data. Unlike sizes or mtimes it
    changes when a frame is re-simulated with the same particle count, and stays
    the same when the cache is copied or moved.
    """
    check_readable(path, error=CacheError, missing="frame file is missing")
    try:
        with zipfile.ZipFile(path) as z:
            entries = sorted((i.filename, i.CRC, i.file_size) for i in z.infolist())
    except cache_schema.BROKEN_FILE_ERRORS as e:
        raise CacheError(f"{path}: corrupt or truncated frame file ({e})") from None
    return hashlib.sha256(json.dumps(entries).encode()).hexdigest()[:16]


def _hash(obj):
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _file_hash(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _water_density(manifest):
    solver = (manifest.get("parameters") or {}).get("solver") or {}
    return float(solver.get("density", 1000.0))


def pass_fingerprint(settings, camera, water, first_frame, mask_hash):
    """Hash of everything that shapes this pass's frames except its last frame number."""
    foam = {k: v for k, v in settings.params.model_dump(mode="json").items() if k not in RUN_SETTINGS}
    return _hash({"foam": foam, "camera": camera.to_dict(),
                  "water": water.manifest.get("fingerprint"), "first_frame": int(first_frame),
                  "mask": mask_hash, "format": cache_io.FORMAT_VERSION})


def open_water(water_dir):
    """The water cache at ``water_dir`` (OUT or OUT/water); CacheError if it is not one."""
    water = cache_io.open(water_dir, "water")
    if water.kind != "water":
        raise CacheError(f"{water.folder / cache_io.MANIFEST}: kind: {water.kind!r}, expected a water cache")
    missing = [a for a in ("id", "position", "velocity", "omega", "acceleration") if a not in water.attributes]
    if missing:
        raise CacheError(f"{water.folder / cache_io.MANIFEST}: attributes: {missing[0]!r} missing")
    return water


def _clear(foam_dir):
    for p in foam_dir.glob("frame_*.npz"):
        p.unlink()
    for sub in (checkpoint.FOLDER, "maps"):
        shutil.rmtree(foam_dir / sub, ignore_errors=True)
    (foam_dir / cache_io.MANIFEST).unlink(missing_ok=True)


def _previous(foam_dir, fingerprint, digests, force):
    """The existing pass's manifest when it may be resumed (None: start fresh); refuses other settings."""
    manifest_path = foam_dir / cache_io.MANIFEST
    if not os.path.lexists(manifest_path):  # a broken link is a manifest to refuse, not none
        return None
    old = cache_io.open(foam_dir).manifest
    if force:
        _clear(foam_dir)
        return None
    if old.get("fingerprint") != fingerprint:
        if not isinstance(old.get("fingerprint"), str):
            cache_schema.validate_foam_resume(old, manifest_path)
        raise SceneError(f"{manifest_path}: fingerprint: {foam_dir} holds a foam pass of other settings "
                         "(or of another water cache); use another --out or --force to start over")
    cache_schema.validate_foam_resume(old, manifest_path)  # what a resumed pass reuses, before it does
    for frame, digest in old["water"]["frames"].items():
        if int(frame) in digests and digests[int(frame)] != digest and (foam_dir / cache_io.frame_filename(
                int(frame))).exists():
            raise SceneError(f"{manifest_path}: water.frames.{frame}: the water cache changed since this "
                             "foam pass read it; use --force to start over")
    return old


def _resume_frame(foam_dir, frames):
    done = set(cache_io.open(foam_dir).frames) & set(checkpoint.available(foam_dir)) & set(frames)
    return max(done) if done else None


def build_manifest(settings, ctx, water, camera, fingerprint, digests, frames, auto, mask_hash):
    m = water.manifest
    radius = settings.params.particle_radius or 0.5 * ctx.particle_radius
    return {
        "kind": "foam", "foamfx_version": __version__,
        "scene": {"path": str(settings.scene_path.resolve()), "preset": settings.preset},
        "parameters": settings.params.model_dump(mode="json"),
        "fingerprint": fingerprint, "fps": ctx.fps, "frame_start": frames[0], "frame_end": frames[-1],
        "dx": ctx.dx, "dim": m.get("dim", ctx.dim), "domain": m.get("domain"),
        "particle_radius": radius, "particle_inertia": motion.foam_inertia(ctx), "up_axis": m.get("up_axis", "Y"),
        "meters_per_unit": m.get("meters_per_unit", 1.0), "cameras": [camera.to_dict()],
        "seed": settings.params.seed,
        "water": {"path": str(water.folder.resolve()), "fingerprint": _hash([m.get("fingerprint"), digests]),
                  "manifest_fingerprint": m.get("fingerprint"),
                  "frames": {str(f): d for f, d in digests.items()}},
        "auto": auto,
        "mask": None if settings.mask is None else {"path": str(settings.mask), "sha256": mask_hash},
        "projective_space": {"nodes": list(settings.params.nodes), "spacing": settings.params.spacing,
                             "image": [ctx.width, ctx.height]},
    }


def _counts(foam):
    types = np.bincount(foam.foam_type, minlength=len(cache_io.FOAM_TYPES)) if len(foam) else \
        np.zeros(len(cache_io.FOAM_TYPES), dtype=np.int64)
    return {"foam": len(foam), **{name: int(types[code]) for name, code in cache_io.FOAM_TYPES.items()}}


def _fmt(value):
    return "-" if value is None or not np.isfinite(value) else f"{value:.2f}"


def _summary_row(diag, born, seconds):
    """One frame's line of the manifest's ``diagnostics`` table (``wall_seconds``, the frame with its
    writes, is added once its checkpoint is written)."""
    return {"count": diag["count"], "born": born, "seconds": seconds, "types": diag["types"],
            "clumping_screen": diag.get("clumping_screen"), "clumping_3d": diag.get("clumping_3d"),
            "rotational_energy_J": diag.get("rotational_energy_J"),
            "speed_ratio_max": (diag.get("speed_ratio") or {}).get("max")}


def _preflight(settings, water, frames):
    """Refuse a pass whose projective space and water frames cannot fit in memory (foamfx.limits)."""
    import numba

    per_particle = sum(a.components * np.dtype(a.dtype).itemsize for a in water.attributes.values()) or 1
    largest = max((os.stat(water.path(f)).st_size for f in frames if water.path(f).is_file()), default=0)
    nodes = settings.params.nodes
    limits.check_memory(limits.foam_memory(nodes, largest // per_particle, numba.get_num_threads()),
                        f"{settings.scene_path}", f"foam.nodes: a projective space of {nodes[0]} x {nodes[1]} nodes "
                        f"over water frames of up to {largest // per_particle:,} particles",
                        "lower foam.nodes")


@locks_output("out", "foam")
def run_foam(scene_path, water_dir, out, preset=None, sets=(), gamma=None, beta=None, auto=None, mask=None,
             camera=None, maps=False, frames=None, force=False, quiet=False, stages=None, frame_lines=True,
             cache_precision=None):
    """Run (or resume) a foam pass; returns a summary dict. See the module docstring.

    frame_lines : print one line of counts per frame under the progress bar (unless ``quiet``).
    cache_precision : how the foam frames are stored, "lossless" or "quantized" (``--cache-precision``);
    None: the scene's ``[cache] precision``. The foam checkpoints keep full precision either way.
    """
    settings = load_settings(scene_path, preset, sets, gamma, beta, auto, mask, camera)
    water = open_water(water_dir)
    params = settings.params
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FoamfxError(f"{out}: --out exists and is not a directory")
    foam_dir = out / "foam"
    checkpoints_dir = foam_dir / checkpoint.FOLDER
    if os.path.lexists(checkpoints_dir) and not checkpoints_dir.is_dir():
        raise FoamfxError(f"{checkpoints_dir}: --out: checkpoints: a file where the foam pass keeps its checkpoints "
                          "folder; move it away")
    if water.folder.resolve() in (foam_dir.resolve(), *foam_dir.resolve().parents):
        raise FoamfxError(f"{out}: --out: would write the foam into the water cache {water.folder}")
    chosen = select_frames(water.frames, frames)
    if not chosen:
        raise FoamfxError(f"--frames: no water frames there ({water.folder} has "
                          f"{water.frames[0] if water.frames else 'none'}..{water.frames[-1] if water.frames else ''})")
    _preflight(settings, water, chosen)
    width, height = params.nodes[0] * params.spacing, params.nodes[1] * params.spacing
    where = settings.scene_path if settings.cameras else water.folder / cache_io.MANIFEST
    cam = select_camera({"cameras": settings.cameras or water.manifest.get("cameras") or [],
                         "domain": water.manifest.get("domain"), "up_axis": water.manifest.get("up_axis", "Y")},
                        params.camera, width / height, where)
    ctx = context_from_water(water, params, cam)
    mask_where = "--mask" if mask is not None else f"{settings.scene_path}: foam.birth.mask"
    mask_nodes = None if settings.mask is None else load_mask(settings.mask, params.nodes, mask_where)
    mask_hash = None if settings.mask is None else _file_hash(settings.mask)
    digests = {f: frame_digest(water.path(f)) for f in chosen}
    fingerprint = pass_fingerprint(settings, cam, water, chosen[0], mask_hash)
    writer = cache_io.CacheWriter(foam_dir, cache_io.FOAM_ATTRIBUTES,
                                  cache_precision if cache_precision is not None else settings.cache_precision)
    checkpoint.clean(foam_dir)
    previous = _previous(foam_dir, fingerprint, digests, force)
    birth = Birth(ctx, _water_density(water.manifest), mask=mask_nodes, keep_maps=maps)
    auto_chosen = (previous or {}).get("auto") if params.birth.auto else None
    if params.birth.auto and auto_chosen is None:
        from foamfx.foam.auto import choose_thresholds

        with tqdm(total=min(params.birth.auto_frames, len(chosen)), unit="frame", disable=quiet,
                  desc="foam auto thresholds", dynamic_ncols=True, leave=False) as bar:
            auto_chosen = choose_thresholds(water, chosen, ctx, birth, lambda: bar.update(1), gamma, beta)
    if auto_chosen is not None:
        birth.gamma, birth.beta = auto_chosen["gamma"], auto_chosen["beta"]
    manifest = build_manifest(settings, ctx, water, cam, fingerprint, digests, chosen, auto_chosen, mask_hash)
    writer.encode_for(manifest)  # a fresh pass writes its first frame before its manifest
    # per-frame diagnostics of the frames already written (a resumed pass keeps them)
    summary = {k: v for k, v in ((previous or {}).get("diagnostics") or {}).items()
               if cache_io.open(foam_dir).has_frame(int(k))} if previous is not None else {}
    if summary:  # a fresh pass writes its manifest with its first frame: never a manifest without frames
        writer.write_manifest({**manifest, "diagnostics": summary})
    stages = default_stages() if stages is None else list(stages)
    rng = np.random.default_rng(params.seed)
    resume = _resume_frame(foam_dir, chosen) if previous is not None else None
    if resume is None:
        foam, next_id, todo = FoamParticles.empty(), 0, chosen
    else:
        foam, next_id = checkpoint.restore(foam_dir, resume, rng, fingerprint)
        todo = [f for f in chosen if f > resume]
    started = time.perf_counter()
    bar = tqdm(total=len(chosen), initial=len(chosen) - len(todo), unit="frame", disable=quiet,
               desc=f"foam {foam_dir}", dynamic_ncols=True, leave=True)
    # two sets of buffers for the water frames, taken in turn: a frame is read into the set the
    # frame before the previous one used (fresh memory for 2.5 M particles costs its page faults)
    slots = ({}, {})
    water_prev = None if resume is None else WaterFrame.from_cache_frame(water[resume], slots[1])
    for i, f in enumerate(todo):
        t0 = time.perf_counter()
        water_now = WaterFrame.from_cache_frame(water[f], slots[i % 2])
        stats = {}
        if water_prev is not None:
            for name, stage in stages:
                stats[name] = stage(foam, water_prev, water_now, ctx, rng)
        born, stats["birth"] = birth.emit(water_now, ctx, rng, next_id, f)
        foam.append(born)
        next_id += len(born)
        t_diag = time.perf_counter()
        def due(every):  # a run setting's frame: every n-th from the pass's first, and its last
            return f == chosen[-1] or (f - chosen[0]) % every == 0

        if due(params.diagnostics_every):
            diag = diagnostics.frame_diagnostics(foam, water_now, ctx)
        else:
            diag = diagnostics.frame_counts(foam)
        stats["diagnostics_seconds"] = time.perf_counter() - t_diag
        seconds = time.perf_counter() - t0
        counts = _counts(foam)
        writer.write_frame(f, foam.frame_arrays(), {"time": water_now.time, "seconds": seconds,
                                                    "counts": counts, "born": len(born), "stages": stats,
                                                    "diagnostics": diag})
        summary[str(f)] = _summary_row(diag, len(born), seconds)
        writer.write_manifest({**manifest, "diagnostics": summary})
        if maps:
            from foamfx.foam.maps import write_maps

            write_maps(foam_dir, f, birth.last_maps)
        if due(params.checkpoint_every):
            checkpoint.write(foam_dir, f, foam, rng, next_id, fingerprint)
        # the frame as `foamfx foam` waits for it: reading the water, the stages, the writes
        summary[str(f)]["wall_seconds"] = time.perf_counter() - t0
        writer.write_manifest({**manifest, "diagnostics": summary})
        water_prev = water_now
        bar.set_postfix_str(f"frame {f} | {counts['foam']:,} foam | +{len(born):,} born | "
                            f"clumping {_fmt(diag.get('clumping_screen'))} | {seconds:.2f} s/frame")
        if frame_lines and not quiet and "clumping_3d" in diag:
            bar.write(f"frame {f}: {counts['foam']:,} foam (+{len(born):,}), clumping "
                      f"{_fmt(diag['clumping_screen'])} screen / {_fmt(diag['clumping_3d'])} 3D, "
                      f"rotational energy {diag['rotational_energy_J']:.3g} J")
        bar.update(1)
    bar.close()
    return {"out": str(foam_dir), "frames": (chosen[0], chosen[-1]), "resumed_from": resume,
            "foam": len(foam), "auto": auto_chosen, "diagnostics": summary,
            "seconds": time.perf_counter() - started}
