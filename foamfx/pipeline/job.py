"""``foamfx run``: one scene file in; water, foam, USD, VDB and preview images out.

The job is a list of named stages run in order, each through its own Python
API, each resuming by itself when the job is run again after an interruption
(Ctrl-C, kill -9)::

    sim     foamfx.solver.simulate.simulate     OUT/water   from its newest checkpoint
    foam    foamfx.foam.foam_pass.run_foam       OUT/foam    from its last frame (one checkpoint a frame)
    export  exporters.pipeline      OUT/usd, OUT/vdb, OUT/ply, OUT/vtu: frames whose file exists
            .export                        are kept (every file is written atomically)
    render  render_frames (below)          OUT/render: PNGs, preview.mp4, contact_sheet.png

Both caches refuse to resume from other settings (``--force`` starts over);
the exports and renders are derived files, so the job keeps a small record,
``OUT/run.json``, of what each was made from: a fingerprint of the water and
foam caches' fingerprints and the scene's ``[export]`` / ``[render]`` section.
When it changes (the foam re-run with other settings, a new voxel size) the
stage's old files are removed before it runs, so no stale frame survives.
"""

import hashlib
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from foamfx.core import kernel_cache
from foamfx.core.errors import FoamfxError
from foamfx.io import cache as cache_io
from foamfx.io.atomic import write_text
from foamfx.farm.stage import task_runner

RECORD = "run.json"
EXPORT_FOLDERS = ("usd", "vdb", "ply", "vtu")
RENDER_FOLDER = "render"


@dataclass(frozen=True)
class Job:
    """One ``foamfx run``: the validated scene, where it writes, which frames, how.

    scene : LoadedScene (preset merged); frames : (first, last) inclusive, the
    frames the foam, export and render stages cover (the simulation always
    starts at the scene's first frame and runs to ``last``); force : redo the
    stages that run instead of resuming them; client : a ``distributed.Client``
    (foamfx.farm) the export and render frames run on, None = in this process
    (the simulation and the foam pass are sequential in time and always run here);
    skip_preflight : simulate although the memory / disk estimate says it will not fit.
    """

    scene: object
    out: Path
    frames: tuple
    force: bool = False
    quiet: bool = False
    client: object = None
    skip_preflight: bool = False

    @property
    def water_dir(self):
        return self.out / "water"

    @property
    def foam_dir(self):
        return self.out / "foam"

    @property
    def render_dir(self):
        return self.out / RENDER_FOLDER

    @property
    def sim_frames(self):
        return self.scene.model.scene.frames[0], self.frames[1]


@dataclass(frozen=True)
class Stage:
    """A named step of the job: ``run(job) -> dict`` of what it wrote; ``frames(job)`` for the header."""

    name: str
    run: Callable
    frames: Callable = lambda job: job.frames


# -- the stages -----------------------------------------------------------------------------------

def sim_stage(job):
    from foamfx.solver.simulate import load_scene, simulate

    scene = load_scene(job.scene.path, job.scene.preset, job.sim_frames)
    summary = simulate(scene, job.out, force=job.force, quiet=job.quiet, skip_preflight=job.skip_preflight)
    return {"water": job.water_dir, "particles": summary["particles"], "resumed_from": summary["resumed_from"]}


def foam_stage(job):
    from foamfx.foam.foam_pass import run_foam

    summary = run_foam(job.scene.path, job.water_dir, job.out, preset=job.scene.preset, frames=job.frames,
                       force=job.force, quiet=job.quiet, frame_lines=False)
    return {"foam": job.foam_dir, "foam_particles": summary["foam"], "resumed_from": summary["resumed_from"]}


def export_stage(job):
    from exporters.pipeline import export

    section = job.scene.model.export
    _made_from(job, "export", section.model_dump(mode="json"), [job.out / d for d in EXPORT_FOLDERS])
    formats = set(section.formats)
    report = export(job.out, usd="usd" in formats, vdb="vdb" in formats, ply="ply" in formats,
                    vtu="vtu" in formats, points=section.points, frames=job.frames,
                    voxel_size=section.voxel_size, half=not section.full_float, force=job.force,
                    quiet=job.quiet, run_tasks=task_runner(job.client, job.quiet),
                    attributes=section.attributes)
    return {"usd": report.root if "usd" in formats else None,
            "vdb": job.out / "vdb" if "vdb" in formats else None,
            **{fmt: job.out / fmt for fmt in ("ply", "vtu") if fmt in formats}}


def render_stage(job):
    from foamfx.render.job import PNG_PATTERN, SHEET_NAME, VIDEO_NAME

    section = job.scene.model.render
    folder = job.render_dir
    settings = {"render": section.model_dump(mode="json"), "frames": list(job.frames)}
    frames = [f for f in _shot_frames(job) if job.frames[0] <= f <= job.frames[1]]
    outputs = [folder / PNG_PATTERN.format(f) for f in frames] + [folder / SHEET_NAME]
    outputs += [folder / VIDEO_NAME] if section.video else []
    fingerprint = _fingerprint(job, settings)
    record = _read_record(job.out).get("render") or {}
    complete = record.get("fingerprint") == fingerprint and record.get("complete")
    if complete and all(p.exists() for p in outputs) and not job.force:
        if not job.quiet:
            print(f"render: frames {job.frames[0]}-{job.frames[1]} finished earlier, kept in {folder}",
                  file=sys.stderr)
    else:
        stale = [*folder.glob("frame_*.png"), folder / SHEET_NAME, folder / VIDEO_NAME]
        _made_from(job, "render", settings, stale, extra={"complete": False})
        render_frames(job, section, job.client)
        _write_record(job.out, "render", {"fingerprint": fingerprint, "complete": True})
    return {"png": folder, "png_count": len(frames), "mp4": folder / VIDEO_NAME if section.video else None}


def render_frames(job, section, client=None):
    """Every frame of ``job.frames`` into ``job.render_dir`` with ``section``'s settings (the scene
    file's [render], not the one recorded in the manifest); frames whose PNG was finished with the
    same settings are kept, so an interrupted render resumes."""
    from foamfx.render.job import render_shot

    a, b = job.frames
    render_shot(job.out, job.render_dir, frames=f"{a}:{b}", force=job.force, quiet=job.quiet,
                run_tasks=task_runner(client, job.quiet),
                size=f"{section.size[0]}x{section.size[1]}", camera=section.camera, color_by=section.color_by,
                key=section.key, range=section.range, background=section.background, alpha=section.alpha,
                footprint=section.footprint, radius=section.radius, srgb=section.srgb, fps=section.fps,
                video=section.video, sheet_max=section.sheet_max)


#: The job, in order. ``--stages`` picks a subset, in this order.
STAGES = [Stage("sim", sim_stage, lambda job: job.sim_frames), Stage("foam", foam_stage),
          Stage("export", export_stage), Stage("render", render_stage)]
STAGE_NAMES = [s.name for s in STAGES]


# -- what export and render were made from --------------------------------------------------------

def _read_record(out):
    path = Path(out) / RECORD
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as e:
        raise FoamfxError(f"{path}: unreadable ({e}); delete it to redo export and render") from None
    return record if isinstance(record, dict) else {}


def _write_record(out, stage, entry):
    record = _read_record(out)
    record[stage] = entry
    write_text(Path(out) / RECORD, json.dumps(record, indent=1, sort_keys=True))


def _fingerprint(job, settings):
    """Hash of ``settings`` and the fingerprints of the shot's caches (the stage's inputs)."""
    caches = {}
    for kind, folder in (("water", job.water_dir), ("foam", job.foam_dir)):
        if (folder / cache_io.MANIFEST).exists():
            caches[kind] = cache_io.open(folder).manifest.get("fingerprint")
    text = json.dumps({"settings": settings, "caches": caches}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _made_from(job, stage, settings, outputs, extra=None):
    """Record what ``stage`` is made from; when that changed, remove its old ``outputs`` first."""
    fingerprint = _fingerprint(job, settings)
    recorded = (_read_record(job.out).get(stage) or {}).get("fingerprint")
    if recorded != fingerprint:
        for path in outputs:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
    if recorded != fingerprint or extra:
        _write_record(job.out, stage, {"fingerprint": fingerprint, **(extra or {})})


def _shot_frames(job):
    return sorted(set().union(*(c.frames for c in cache_io.open_shot(job.out))))


# -- the job --------------------------------------------------------------------------------------

def parse_stages(text):
    """``"sim,foam"`` -> ["sim", "foam"]; FoamfxError for unknown, repeated, out-of-order or no stages."""
    if text is None:
        return list(STAGE_NAMES)
    names = [s.strip() for s in str(text).split(",")]
    if not any(names) or not all(names):
        raise FoamfxError(f"--stages: {text!r}: name one or more of {','.join(STAGE_NAMES)}")
    for name in names:
        if name not in STAGE_NAMES:
            raise FoamfxError(f"--stages: {name!r}: unknown stage (stages: {','.join(STAGE_NAMES)})")
    order = [STAGE_NAMES.index(n) for n in names]
    if len(set(order)) != len(order) or order != sorted(order):
        raise FoamfxError(f"--stages: {text!r}: stages run in the order {','.join(STAGE_NAMES)}, "
                          "each once")
    return names


def job_frames(scene, span):
    """(first, last) of ``--frames`` (``span`` from foamfx.core.frames.parse_frames, None = the scene's)."""
    first, last = scene.model.scene.frames
    a, b = span if span is not None else (None, None)
    a = first if a is None else a
    b = last if b is None else b
    if a < first:
        raise FoamfxError(f"--frames: {a}:{b}: starts before the scene's first frame {first} "
                          f"({scene.path}: scene.frames)")
    if b < a:
        raise FoamfxError(f"--frames: {a}:{b}: ends before it starts")
    return a, b


def check_inputs(job, names):
    """Before anything runs: the stages after a left-out sim (or foam) need caches holding their frames.

    A foam cache that stops short would give exports and previews without foam
    on its missing frames, kept as finished when the foam pass is completed later.
    """
    needs = [("water", job.water_dir, "sim")]
    if {"export", "render"} & set(names) and "foam" not in names and (job.foam_dir / cache_io.MANIFEST).exists():
        needs.append(("foam", job.foam_dir, "foam"))
    for kind, folder, stage in needs:
        if stage in names:
            continue
        if not (folder / cache_io.MANIFEST).exists():
            raise FoamfxError(f"{folder}: no {kind} cache here for --stages {','.join(names)}; "
                              f"run the {stage} stage first (--stages {stage},...)")
        have = set(cache_io.open(folder).frames)
        missing = [f for f in range(job.frames[0], job.frames[1] + 1) if f not in have]
        if missing:
            raise FoamfxError(f"{folder}: the {kind} cache lacks frame {missing[0]} of "
                              f"{job.frames[0]}-{job.frames[1]} ({len(missing)} missing); run the {stage} stage")


def run(job, names=None, log=None):
    """Run the stages ``names`` (default all) of ``job`` in order; ``{stage: what it wrote}``."""
    names = list(STAGE_NAMES) if names is None else names
    log = log or (lambda line: None if job.quiet else print(line, file=sys.stderr, flush=True))
    check_inputs(job, names)
    job.out.mkdir(parents=True, exist_ok=True)
    stages = [s for s in STAGES if s.name in names]
    results = {}
    for i, stage in enumerate(stages, 1):
        a, b = stage.frames(job)
        log(f"[{i}/{len(stages)}] {stage.name}: frames {a}-{b}")
        with kernel_cache.announce_compiling(f"[{i}/{len(stages)}] {stage.name}", log):
            results[stage.name] = stage.run(job)
    return results


def outputs(job):
    """``[(label, path)]`` of the job's outputs that exist now, for the summary."""
    from exporters.layout import ROOT_NAME
    from foamfx.render.job import VIDEO_NAME

    found = [("water cache", job.water_dir), ("foam cache", job.foam_dir),
             ("USD root", job.out / "usd" / ROOT_NAME), ("VDB folder", job.out / "vdb"),
             ("PLY folder", job.out / "ply"), ("VTU folder", job.out / "vtu"),
             ("PNG folder", job.render_dir if any(job.render_dir.glob("frame_*.png")) else None),
             ("MP4", job.render_dir / VIDEO_NAME)]
    return [(label, path) for label, path in found if path is not None and path.exists()]
