"""``foamfx export`` and ``foamfx validate-export``.

Heavy imports (pxr, pyopenvdb, numba kernels) happen inside the commands so
``foamfx --help`` stays instant.
"""

import argparse
from pathlib import Path

from foamfx.cli import common as cli_common


def _positive_length(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive length in metres")
    return value


def register(sub):
    from foamfx.farm.client import add_farm_options

    p = sub.add_parser(
        "export", help="write USD / OpenVDB / PLY files from the caches in DIR",
        description="Read the shot DIR (its water/ and foam/ caches; DIR/water or DIR/foam mean DIR) and "
                    "write OUT/usd (point instancers, value-clip root OUT/usd/foamfx.usda), OUT/vdb (one "
                    ".vdb per frame), OUT/ply and OUT/vtu, where OUT is --out or DIR. "
                    "Defaults come from the scene's [export] section as recorded in the water manifest "
                    "(with none: --usd --vdb); the options given here override it. Frames whose files "
                    "exist are skipped.")
    cli_common.add_shot_dir(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="folder the usd/, vdb/, ply/, vtu/ files go to "
                                                           "(default: the shot folder DIR)")
    p.add_argument("--usd", action="store_true", help="USD frame layers and root stage (DIR/usd)")
    p.add_argument("--vdb", action="store_true", help="OpenVDB volumes, one file per frame (DIR/vdb)")
    p.add_argument("--ply", action="store_true", help="binary PLY point clouds per cache and frame (DIR/ply)")
    p.add_argument("--vtu", action="store_true", help="VTK .vtu point clouds per cache and frame (DIR/vtu)")
    p.add_argument("--points", action=argparse.BooleanOptionalAction, default=None,
                   help="UsdGeomPoints prims (waterPoints, foamPoints) next to the instancers; Blender reads "
                        "the attributes from these (default: export.points, on)")
    p.add_argument("--attributes", metavar="A,B", type=lambda t: [x.strip() for x in t.split(",") if x.strip()],
                   help="cache attributes that go to USD and VDB besides position and id, or 'all' "
                        "(default: export.attributes: velocity, omega, foam_type, lifespan, age, opacity)")
    cli_common.add_frames(p, "frames to export")
    p.add_argument("--voxel-size", type=_positive_length, metavar="M",
                   help="VDB voxel size in metres (default: export.voxel_size, else the simulation's dx)")
    p.add_argument("--full-float", action="store_true", help="store VDB float grids as 32-bit (default 16-bit)")
    cli_common.add_force(p, "the frames' existing files")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    add_farm_options(p)
    p.set_defaults(func=_export)

    v = sub.add_parser(
        "validate-export", help="check the USD and VDB files that `foamfx export` wrote",
        description="Runs USD's validators on DIR/usd/foamfx.usda and every frame layer, then foamfx's own "
                    "checks (array lengths, extents, volume fields, root metadata, vdb_print -l). "
                    "Prints one finding per line; exit status 1 if there is any.")
    v.add_argument("dir", type=Path, metavar="DIR", help="the folder `foamfx export` wrote into (its --out; "
                                                         "by default the shot folder OUT; OUT/water or "
                                                         "OUT/foam mean OUT)")
    cli_common.add_quiet(v)
    v.set_defaults(func=_validate)


def _export(args):
    from exporters.layout import open_caches
    from exporters.pipeline import export
    from foamfx.farm.client import farm_client
    from foamfx.farm.stage import task_runner
    from foamfx.scene.outputs import from_manifests

    cli_common.apply_threads(args)
    shot = cli_common.shot_root(args.dir)
    scene = from_manifests(open_caches(shot).values(), "export")  # the shot's [export]
    formats = {fmt for fmt in ("usd", "vdb", "ply", "vtu") if getattr(args, fmt)} or set(scene.formats)
    out = args.out if args.out is not None else shot
    with farm_client(args, paths=[shot], outputs=[out]) as client:
        report = export(args.dir, out=args.out, usd="usd" in formats, vdb="vdb" in formats,
                        ply="ply" in formats, vtu="vtu" in formats,
                        points=scene.points if args.points is None else args.points,
                        attributes=scene.attributes if args.attributes is None else args.attributes,
                        frames=args.frames,
                        voxel_size=args.voxel_size if args.voxel_size is not None else scene.voxel_size,
                        half=not (args.full_float or scene.full_float), force=args.force, quiet=args.quiet,
                        run_tasks=task_runner(client, args.quiet))
    if not args.quiet:
        parts = [f"{fmt} {report.count(fmt)} written, {report.count(fmt, False)} skipped"
                 for fmt in ("usd", "vdb", "ply", "vtu") if fmt in report.written or fmt in report.skipped]
        print(f"exported frames {report.frames[0]}..{report.frames[-1]}: " + "; ".join(parts))
        if report.root:
            print(f"root stage: {report.root}")
    return 0


def _validate(args):
    from exporters.checks import validate_export

    findings = validate_export(cli_common.shot_root(args.dir))
    for line in findings:
        print(line)
    if not args.quiet and not findings:
        print(f"{args.dir}: export is valid")
    return 1 if findings else 0
