"""``foamfx render DIR [--out DIR]``: preview PNGs, an MP4 and a contact sheet of a cache.

See docs/rendering.md. Options are parsed here; the work is in
:mod:`foamfx.render.job` (plan, frames, MP4 and sheet; also the farm's tasks),
:mod:`foamfx.render.render` (layers, splatting) and :mod:`foamfx.render.output`.
"""

import sys
from pathlib import Path

from foamfx.cli import common as cli_common
from foamfx.io.cache import open_shot, shot_root
from foamfx.farm.client import add_farm_options
from foamfx.io.lock import locks_output
from foamfx.render.job import SHEET_NAME, VIDEO_NAME


def register(sub):
    p = sub.add_parser("render", help="preview-render a water/foam cache (PNG, MP4, contact sheet)",
                       description="Ray-splat preview of a cache (paper §4, Eq. 16). DIR is a simulation "
                                   "output folder (its water/ and foam/ caches are drawn together) or one "
                                   "cache folder. Defaults come from the scene's [render] section as recorded "
                                   "in the water manifest; the options given here override it.")
    cli_common.add_shot_dir(p, "shot folder OUT (water and foam drawn together), or OUT/water or OUT/foam "
                               "(that cache alone)")
    p.add_argument("--out", type=Path, metavar="DIR", help="folder for the images (default: OUT/render, or "
                                                           "OUT/render_water / OUT/render_foam for one cache)")
    cli_common.add_frames(p, "frames to render")
    p.add_argument("--size", metavar="WxH", help="image size in pixels (default render.size, 1280x720)")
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
    p.add_argument("--background", metavar="R,G,B", help="background colour, 0..1 (default black)")
    p.add_argument("--alpha", type=float, help="splat alpha c_a of Eq. (16) (default 0.07)")
    p.add_argument("--footprint", choices=("fixed", "radius"),
                   help="fixed: 3x3 pixels (paper); radius: round footprint of the projected particle "
                        "radius (default fixed)")
    p.add_argument("--radius", type=float, metavar="M", help="particle radius in metres for --footprint "
                                                             "radius (default manifest particle_radius)")
    p.add_argument("--srgb", action="store_true", help="treat colours as linear and sRGB-encode the output "
                                                       "(default: values written as given)")
    p.add_argument("--fps", type=float, help="MP4 frame rate (default: the cache's fps)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--sheet-max", type=int, help="most frames on the contact sheet (default 36)")
    cli_common.add_force(p, "the PNGs already rendered with the same settings (render every frame again)")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    add_farm_options(p)
    p.set_defaults(func=run)


def default_out(shot_dir):
    """Where ``render DIR`` writes without ``--out``: OUT/render, or OUT/render_KIND for OUT/KIND alone."""
    shot_dir = Path(shot_dir)
    root = shot_root(shot_dir)
    return root / "render" if root == shot_dir else root / f"render_{shot_dir.name}"


def with_scene_defaults(args, section):
    """``args`` with every option not given on the command line taken from ``section`` (RenderSection).

    On/off flags (``--srgb``, ``--no-key``, ``--no-video``) can only switch
    their feature on or off against the section's value, never back.
    """
    given = vars(args)
    values = dict(given)
    values["size"] = given["size"] or f"{section.size[0]}x{section.size[1]}"
    values["background"] = given["background"] or ",".join(repr(float(c)) for c in section.background)
    if given["range"] is None and section.range is not None:
        values["range"] = f"{section.range[0]!r}:{section.range[1]!r}"
    for name in ("camera", "color_by", "alpha", "footprint", "radius", "fps", "sheet_max"):
        if given[name] is None:
            values[name] = getattr(section, name)
    values["srgb"] = given["srgb"] or section.srgb
    values["no_key"] = given["no_key"] or not section.key
    values["no_video"] = given["no_video"] or not section.video
    return type(args)(**values)


def run(args):
    """The render command. ``args.scene_render`` (a RenderSection), when set, replaces the shot's
    recorded [render] section as the source of defaults (``foamfx run`` passes the scene file's)."""
    from foamfx.scene.outputs import from_manifests

    cli_common.apply_threads(args)
    # the shot is opened before the image folder is made (and locked): a missing shot stays missing
    section = getattr(args, "scene_render", None) or from_manifests(open_shot(args.dir), "render")
    args = with_scene_defaults(args, section)
    out = Path(args.out) if args.out is not None else default_out(args.dir)
    plan = _render(args, out)
    if not args.quiet:
        written = f"{len(plan.frames)} PNGs, {SHEET_NAME}" + ("" if args.no_video else f", {VIDEO_NAME}")
        print(f"foamfx render: {written} in {out}", file=sys.stderr)
    return 0


@locks_output("out", "render")
def _render(args, out):
    from foamfx.farm.client import farm_client
    from foamfx.farm.stage import task_runner
    from foamfx.render.job import render_shot

    with farm_client(args, paths=[args.dir, args.compare], outputs=[out]) as client:
        return render_shot(args.dir, out, frames=args.frames, force=getattr(args, "force", False),
                           quiet=args.quiet, run_tasks=task_runner(client, args.quiet), size=args.size, camera=args.camera,
                           color_by=args.color_by, key=not args.no_key, range=args.range, compare=args.compare,
                           compare_mode=args.compare_mode, labels=args.labels, background=args.background,
                           alpha=args.alpha, footprint=args.footprint, radius=args.radius, srgb=args.srgb,
                           fps=args.fps, video=not args.no_video, sheet_max=args.sheet_max)
