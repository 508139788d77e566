"""``foamfx render DIR --out DIR``: preview PNGs, an MP4 and a contact sheet of a cache.

See docs/rendering.md. Options are parsed here; the work is in
:mod:`foamfx.render.render` (layers, splatting) and :mod:`foamfx.render.output`.
"""

import re
import sys
from pathlib import Path

from foamfx.cache import open_shot
from foamfx.errors import FoamfxError
from foamfx.frames import parse_frames, select_frames
from foamfx.lock import locks_output

PNG_PATTERN = "frame_{:06d}.png"
VIDEO_NAME = "preview.mp4"
SHEET_NAME = "contact_sheet.png"


def register(sub):
    p = sub.add_parser("render", help="preview-render a water/foam cache (PNG, MP4, contact sheet)",
                       description="Ray-splat preview of a cache (paper §4, Eq. 16). DIR is a simulation "
                                   "output folder (its water/ and foam/ caches are drawn together) or one "
                                   "cache folder.")
    p.add_argument("dir", type=Path, metavar="DIR", help="OUT, OUT/water or OUT/foam")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the images")
    p.add_argument("--frames", metavar="A:B", help="inclusive frame range (A:B, A:, :B or N); default all")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="image size in pixels (default 1280x720)")
    p.add_argument("--camera", metavar="NAME", help="camera from the manifest (default: the first; "
                                                    "automatic framing of the domain if there is none)")
    p.add_argument("--color-by", metavar="ATTR",
                   help="colour by type (one colour per foam type), lifespan, age, omega, angular_momentum, "
                        "speed, acceleration or any cache attribute (blue = low, green = middle, red = high)")
    p.add_argument("--no-key", action="store_true", help="no colour key (legend) on --color-by images")
    p.add_argument("--range", metavar="LO:HI", help="fixed value range for --color-by (default: the "
                                                    "frame's min..max)")
    p.add_argument("--compare", type=Path, metavar="DIR2", help="second cache of the same shot to compare")
    p.add_argument("--compare-mode", choices=("overlay", "side-by-side"), default="overlay",
                   help="overlay: DIR white, DIR2 red in one image (paper Fig. 15); side-by-side: two "
                        "labelled images (default overlay)")
    p.add_argument("--labels", metavar="A,B", help="side-by-side labels (default: the folder names)")
    p.add_argument("--background", default="0,0,0", metavar="R,G,B", help="background colour, 0..1 (default black)")
    p.add_argument("--alpha", type=float, default=0.07, help="splat alpha c_a of Eq. (16) (default 0.07)")
    p.add_argument("--footprint", choices=("fixed", "radius"), default="fixed",
                   help="fixed: 3x3 pixels (paper); radius: round footprint of the projected particle "
                        "radius (default fixed)")
    p.add_argument("--radius", type=float, metavar="M", help="particle radius in metres for --footprint "
                                                             "radius (default manifest particle_radius)")
    p.add_argument("--srgb", action="store_true", help="treat colours as linear and sRGB-encode the output "
                                                       "(default: values written as given)")
    p.add_argument("--fps", type=float, help="MP4 frame rate (default: the cache's fps)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--sheet-max", type=int, default=36, help="most frames on the contact sheet (default 36)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_size(text):
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not m or not (1 <= int(m.group(1)) <= 16384 and 1 <= int(m.group(2)) <= 16384):
        raise FoamfxError(f"--size: {text!r} is not WxH in pixels (e.g. 1920x1080)")
    return int(m.group(1)), int(m.group(2))


def frames_to_render(text, available, where):
    """Frames of ``available`` inside the ``--frames`` range ``text`` (all when empty)."""
    if not available:
        raise FoamfxError(f"{where}: the cache has no frames")
    frames = select_frames(available, parse_frames(text or None))
    if not frames:
        raise FoamfxError(f"--frames: {text!r}: no frames there ({where} has {available[0]}..{available[-1]})")
    return frames


def _label(path):
    path = Path(path)
    return path.parent.name if path.name in ("water", "foam") else path.name


@locks_output(lambda a: a["args"].out, "render")
def run(args):
    from tqdm import tqdm

    from foamfx.render import colormap, output, render

    width, height = parse_size(args.size)
    if not 0.0 < args.alpha <= 1.0:
        raise FoamfxError(f"--alpha: {args.alpha} is not in (0, 1]")
    if args.radius is not None and not args.radius > 0:
        raise FoamfxError(f"--radius: {args.radius} is not a positive length in metres")
    if args.sheet_max < 1:
        raise FoamfxError(f"--sheet-max: {args.sheet_max} must be at least 1")
    overlay = args.compare is not None and args.compare_mode == "overlay"
    if overlay and args.color_by:
        raise FoamfxError("--color-by: cannot be combined with the overlay comparison; "
                          "use --compare-mode side-by-side")
    options = render.RenderOptions(width=width, height=height, background=colormap.parse_color(args.background),
                                   alpha=args.alpha, color_by=args.color_by, footprint=args.footprint,
                                   radius=args.radius)
    if args.range:
        options.value_range = colormap.parse_range(args.range)
        if args.color_by and colormap.attribute_name(args.color_by) in colormap.CATEGORIES:
            raise FoamfxError(f"--range: {args.range!r}: --color-by {args.color_by} has one colour per "
                              f"category, no range")
    shots = [open_shot(args.dir)]
    if args.compare is not None:
        shots.append(open_shot(args.compare))
    if args.color_by:
        render.check_color_by(shots, args.color_by)
    frames = frames_to_render(args.frames, render.shot_frames(shots[0]), shots[0][0].folder)
    camera = render.shot_camera(shots, args.camera, options, frames[0])
    labels = [_label(args.dir), _label(args.compare)] if args.compare is not None else []
    if args.labels:
        labels = [s.strip() for s in args.labels.split(",")]
        if len(labels) != 2:
            raise FoamfxError(f"--labels: {args.labels!r} is not two comma-separated labels")
    fps = args.fps if args.fps is not None else float(shots[0][0].manifest.get("fps", 24.0))
    if not fps > 0:
        raise FoamfxError(f"--fps: {fps} is not a positive frame rate")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    on_sheet = set(output.sheet_frames(frames, args.sheet_max))
    thumbs, thumb_frames = [], []
    thumb_width = max(16, min(320, width // 2))
    video = output.VideoWriter(out / VIDEO_NAME, fps) if not args.no_video else None
    progress = tqdm(frames, desc="render", unit="frame", file=sys.stderr, disable=args.quiet)
    if video is not None:
        video.__enter__()
    try:
        for f in progress:
            images, key = render.render_frame_with_key(shots, f, camera, options, overlay)
            pixels = [output.to_uint8(img, args.srgb) for img in images]
            pixels = output.side_by_side(pixels, labels) if len(pixels) > 1 else pixels[0]
            if key is not None and not args.no_key:
                pixels = output.draw_key(pixels, key)
            output.write_png(out / PNG_PATTERN.format(f), pixels)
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
    progress.close()
    output.write_png(out / SHEET_NAME, output.contact_sheet(thumbs, thumb_frames))
    if not args.quiet:
        written = f"{len(frames)} PNGs, {SHEET_NAME}" + ("" if args.no_video else f", {VIDEO_NAME}")
        print(f"foamfx render: {written} in {out}", file=sys.stderr)
    return 0
