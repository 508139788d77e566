"""``foamfx run SCENE --out DIR``: sim, foam, export and render in one resumable command."""

import sys
from pathlib import Path

from foamfx.cli import common as cli_common
from foamfx.farm.client import add_farm_options


def register(sub):
    p = sub.add_parser("run", help="the whole job: simulate, foam, export USD/VDB, render previews into DIR",
                       description="Run the stages sim -> foam -> export -> render of SCENE into DIR "
                                   "(DIR/water, DIR/foam, DIR/usd, DIR/vdb, DIR/render). Run it again after "
                                   "an interruption and every stage resumes from its last complete frame. "
                                   "The scene's [foam], [export] and [render] sections set the stages; "
                                   "see docs/scene_format.md.")
    p.add_argument("scene", type=Path, metavar="SCENE", help="scene file (.toml), e.g. houdini_style_scenes/dam_break.toml")
    p.add_argument("--preset", metavar="NAME", help="a [presets.NAME] of the scene, e.g. tiny or preview")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder of the shot")
    p.add_argument("--stages", metavar="LIST",
                   help="comma-separated subset of sim,foam,export,render, in that order (default all)")
    cli_common.add_frames(p, "frames of the foam, export and render stages (the simulation runs from "
                             "the scene's first frame to the last of these)")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    cli_common.add_force(p, "the output of every stage that runs (all, or those named in --stages)")
    cli_common.add_no_preflight(p)
    add_farm_options(p)
    p.set_defaults(func=_run)


def _run(args):
    cli_common.apply_threads(args)
    from foamfx.pipeline import job as pipeline
    from foamfx.farm.client import farm_client
    from foamfx.core.frames import parse_frames
    from foamfx.scene.model import load

    names = pipeline.parse_stages(args.stages)
    scene = load(args.scene, args.preset)
    frames = pipeline.job_frames(scene, parse_frames(args.frames))
    with farm_client(args, outputs=[args.out]) as client:
        job = pipeline.Job(scene=scene, out=args.out, frames=frames, force=args.force, quiet=args.quiet,
                           client=client, skip_preflight=args.no_preflight)
        pipeline.run(job, names)
    if not args.quiet:
        preset = f" [preset {args.preset}]" if args.preset else ""
        lines = [f"foamfx run: {scene.model.scene.name}{preset}, frames {frames[0]}-{frames[1]}, "
                 f"stages {','.join(names)}, in {args.out}"]
        lines += [f"  {label:<12} {path}" for label, path in pipeline.outputs(job)]
        print("\n".join(lines), file=sys.stderr)
    return 0
