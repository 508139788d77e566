"""A render as a plan plus independent frames: the API behind ``foamfx render`` and the farm.

::

    plan = plan_render(shot_dir, out, size="640x360", color_by="omega")
    for f in start_render(plan):          # the frames whose PNG is not on disk yet
        render_frame(plan, f)              # any process, any order, any number of times
    finish_render(plan)                    # MP4 and contact sheet from the PNGs on disk

:func:`plan_render` does all checking and every choice that must be the same
for all frames (frames, camera, size, colours, labels, fps); the plan holds
only paths and plain values, so it pickles and a worker process can render
any frame of it. :func:`render_frame` is idempotent and writes its PNG
atomically (foamfx.io.atomic): a frame rendered twice, or by a task re-run
after its worker died, is the same file. ``--color-by`` without ``--range``
colours each frame by its own min..max, so no frame needs another frame.
:func:`render_shot` is the serial path on top.
"""

import hashlib
import json
import sys
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path

from foamfx.io.atomic import remove_stale_temporaries
from foamfx.io.cache import open_shot
from foamfx.world.camera import Camera
from foamfx.core.errors import FoamfxError
from foamfx.core.frames import parse_frames, select_frames

PNG_PATTERN = "frame_{:06d}.png"
VIDEO_NAME = "preview.mp4"
SHEET_NAME = "contact_sheet.png"
#: PNG text chunk holding the settings fingerprint a frame was rendered with.
STAMP_KEY = "foamfx:render"


@dataclass
class RenderPlan:
    """Everything a frame of a render needs, as paths and plain values (it pickles).

    ``dirs``: the shot folder and, for a comparison, the second one (absolute);
    ``frames``: the frames to render, sorted; ``options``: the
    :class:`foamfx.render.render.RenderOptions` fields except scratch memory.
    """

    dirs: list
    out: Path
    frames: list
    camera: Camera
    options: dict
    overlay: bool = False
    labels: list = field(default_factory=list)
    key: bool = True
    srgb: bool = False
    fps: float = 24.0
    video: bool = True
    sheet_max: int = 36
    stamp: str = None  # fingerprint() of the plan, set by plan_render

    def png(self, frame):
        return self.out / PNG_PATTERN.format(int(frame))

    def fingerprint(self):
        """Hash of what the pixels depend on (not of which frames or the MP4/sheet settings)."""
        caches = [[str(c.folder), c.manifest.get("fingerprint")] for d in self.dirs for c in open_shot(d)]
        what = {"caches": caches, "camera": repr(self.camera), "options": self.options, "overlay": self.overlay,
                "labels": self.labels, "key": self.key, "srgb": self.srgb}
        return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]


def parse_size(text):
    """``"WxH"`` (or a (w, h) pair) -> (width, height) in pixels."""
    import re

    if isinstance(text, (tuple, list)) and len(text) == 2:
        text = f"{text[0]}x{text[1]}"
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not m or not (1 <= int(m.group(1)) <= 16384 and 1 <= int(m.group(2)) <= 16384):
        raise FoamfxError(f"--size: {text!r} is not WxH in pixels (e.g. 1920x1080)")
    return int(m.group(1)), int(m.group(2))


def frames_to_render(text, available, where):
    """Frames of ``available`` inside the ``--frames`` range ``text`` (all when empty)."""
    if not available:
        raise FoamfxError(f"{where}: the cache has no frames")
    span = text if isinstance(text, tuple) else parse_frames(text or None)
    frames = select_frames(available, span)
    if not frames:
        raise FoamfxError(f"--frames: {text!r}: no frames there ({where} has {available[0]}..{available[-1]})")
    return frames


def _label(path):
    path = Path(path)
    return path.parent.name if path.name in ("water", "foam") else path.name


def plan_render(dir, out, *, frames=None, size="1280x720", camera=None, color_by=None, key=True, range=None,
                compare=None, compare_mode="overlay", labels=None, background="0,0,0", alpha=0.07,
                footprint="fixed", radius=None, srgb=False, fps=None, video=True, sheet_max=36):
    """Check a render's options against the caches and fix every per-shot choice (``foamfx render --help``).

    ``dir``: OUT, OUT/water or OUT/foam; ``out``: the image folder. Option
    values are the command line's (strings such as ``"640x360"``, ``"0:5"``)
    or their parsed forms. Bad input raises FoamfxError naming the option.
    """
    from foamfx.render import colormap, render

    width, height = parse_size(size)
    if not 0.0 < alpha <= 1.0:
        raise FoamfxError(f"--alpha: {alpha} is not in (0, 1]")
    if radius is not None and not radius > 0:
        raise FoamfxError(f"--radius: {radius} is not a positive length in metres")
    if sheet_max < 1:
        raise FoamfxError(f"--sheet-max: {sheet_max} must be at least 1")
    overlay = compare is not None and compare_mode == "overlay"
    if overlay and color_by:
        raise FoamfxError("--color-by: cannot be combined with the overlay comparison; "
                          "use --compare-mode side-by-side")
    background = colormap.parse_color(background) if isinstance(background, str) else tuple(background)
    value_range = None
    if range is not None:
        value_range = colormap.parse_range(range) if isinstance(range, str) else tuple(float(x) for x in range)
        if color_by and colormap.attribute_name(color_by) in colormap.CATEGORIES:
            raise FoamfxError(f"--range: {range!r}: --color-by {color_by} has one colour per category, no range")
    options = render.RenderOptions(width=width, height=height, background=background, alpha=alpha,
                                   color_by=color_by, footprint=footprint, radius=radius, value_range=value_range)
    dirs = [Path(dir)] + ([Path(compare)] if compare is not None else [])
    shots = [open_shot(d) for d in dirs]
    if color_by:
        render.check_color_by(shots, color_by)
    chosen = frames_to_render(frames, render.shot_frames(shots[0]), shots[0][0].folder)
    cam = render.shot_camera(shots, camera, options, chosen[0])
    names = [_label(dir), _label(compare)] if compare is not None else []
    if labels:
        names = [s.strip() for s in labels.split(",")] if isinstance(labels, str) else list(labels)
        if len(names) != 2:
            raise FoamfxError(f"--labels: {labels!r} is not two comma-separated labels")
    fps = fps if fps is not None else float(shots[0][0].manifest.get("fps", 24.0))
    if not fps > 0:
        raise FoamfxError(f"--fps: {fps} is not a positive frame rate")
    plain = {k: v for k, v in asdict(options).items() if k not in ("timings", "workspace")}
    plan = RenderPlan(dirs=[d.resolve() for d in dirs], out=Path(out).resolve(), frames=chosen, camera=cam,
                      options=plain, overlay=overlay, labels=names, key=key, srgb=srgb, fps=float(fps),
                      video=video, sheet_max=int(sheet_max))
    plan.stamp = plan.fingerprint()
    return plan


def frame_done(plan, frame):
    """True when the PNG of ``frame`` is on disk and was rendered with this plan's settings."""
    from foamfx.render.output import png_text

    return png_text(plan.png(frame)).get(STAMP_KEY) == plan.stamp


def start_render(plan, force=False):
    """Prepare ``plan.out`` and return the frames still to render (all with ``force``).

    A PNG counts as done only when its ``foamfx:render`` text chunk holds this
    plan's :meth:`RenderPlan.fingerprint`: PNGs made with another size,
    camera, colouring or cache are rendered again. Call once, before any
    :func:`render_frame`, in the process that plans.
    """
    plan.out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(plan.out)
    return [f for f in plan.frames if force or not frame_done(plan, f)]


_local = threading.local()


def _workspace():
    """Scratch memory reused by the frames one thread renders (not shared between threads)."""
    from foamfx.render.render import Workspace

    if not hasattr(_local, "workspace"):
        _local.workspace = Workspace()
    return _local.workspace


def render_frame(plan, frame):
    """Render ``frame`` of ``plan`` to its PNG (atomic; the same file however often it runs). Returns the path."""
    from foamfx.render import output, render

    options = render.RenderOptions(**plan.options, workspace=_workspace())
    shots = [open_shot(d) for d in plan.dirs]
    images, key = render.render_frame_with_key(shots, frame, plan.camera, options, plan.overlay)
    pixels = [output.to_uint8(img, plan.srgb) for img in images]
    pixels = output.side_by_side(pixels, plan.labels) if len(pixels) > 1 else pixels[0]
    if key is not None and plan.key:
        pixels = output.draw_key(pixels, key)
    return output.write_png(plan.png(frame), pixels, {STAMP_KEY: plan.stamp})


def read_png(path):
    """uint8 (h, w, 3) pixels of a PNG (CacheError-style message when it is missing or unreadable)."""
    import numpy as np
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            return np.asarray(img.convert("RGB"))
    except (OSError, UnidentifiedImageError) as e:
        raise FoamfxError(f"{path}: cannot read the rendered frame ({e})") from None


def finish_render(plan):
    """The MP4 (unless ``plan.video`` is off) and the contact sheet, from the frames' PNGs on disk."""
    from foamfx.render import output

    missing = [f for f in plan.frames if not plan.png(f).exists()]
    if missing:
        raise FoamfxError(f"{plan.out}: frame {missing[0]} not rendered ({len(missing)} of {len(plan.frames)} "
                          f"PNGs missing)")
    on_sheet = set(output.sheet_frames(plan.frames, plan.sheet_max))
    thumb_width = max(16, min(320, plan.options["width"] // 2))
    thumbs, thumb_frames = [], []
    video = output.VideoWriter(plan.out / VIDEO_NAME, plan.fps) if plan.video else None
    if video is not None:
        video.__enter__()
    try:
        for f in plan.frames:
            if video is None and f not in on_sheet:
                continue
            pixels = read_png(plan.png(f))
            if video is not None:
                video.append(pixels)
            if f in on_sheet:
                thumbs.append(output.thumbnail(pixels, thumb_width))
                thumb_frames.append(f)
    except BaseException as e:
        if video is not None:
            video.__exit__(type(e), e, e.__traceback__)
        raise
    if video is not None:
        video.__exit__(None, None, None)
    output.write_png(plan.out / SHEET_NAME, output.contact_sheet(thumbs, thumb_frames))
    return plan.out


def render_shot(dir, out, *, frames=None, force=False, quiet=False, run_tasks=None, **options):
    """Render a shot: plan, the frames not on disk yet (all with ``force``), MP4 and sheet.

    ``run_tasks(stage, fn, arglists, names)``: runs the frames elsewhere and
    returns their results in order (the farm's, :func:`foamfx.farm.stage.task_runner`);
    None renders them here, one after another. Returns the plan.
    """
    plan = plan_render(dir, out, frames=frames, **options)
    todo = start_render(plan, force)
    if run_tasks is None:
        from tqdm import tqdm

        for f in tqdm(todo, desc="render", unit="frame", file=sys.stderr, disable=quiet):
            render_frame(plan, f)
    else:
        run_tasks("render", render_frame, [(plan, f) for f in todo], [f"frame {f}" for f in todo])
        remove_stale_temporaries(plan.out)  # left by writers on workers that were lost
    finish_render(plan)
    return plan
