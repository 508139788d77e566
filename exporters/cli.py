"""``foamfx export`` and ``foamfx validate-export``.

Heavy imports (pxr, pyopenvdb, numba kernels) happen inside the commands so
``foamfx --help`` stays instant.
"""

import argparse
from pathlib import Path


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
        description="Read DIR/water (and DIR/foam) and write DIR/usd (point instancers, value-clip root "
                    "DIR/usd/foamfx.usda), DIR/vdb (one .vdb per frame), DIR/ply and DIR/vtu. "
                    "With no format flag: --usd --vdb. Frames whose files exist are skipped.")
    p.add_argument("dir", type=Path, metavar="DIR", help="simulation output folder (holds water/, foam/)")
    p.add_argument("--usd", action="store_true", help="USD frame layers and root stage (DIR/usd)")
    p.add_argument("--vdb", action="store_true", help="OpenVDB volumes, one file per frame (DIR/vdb)")
    p.add_argument("--ply", action="store_true", help="binary PLY point clouds per cache and frame (DIR/ply)")
    p.add_argument("--vtu", action="store_true", help="VTK .vtu point clouds per cache and frame (DIR/vtu)")
    p.add_argument("--points", action="store_true",
                   help="also write UsdGeomPoints prims (waterPoints, foamPoints) next to the instancers")
    p.add_argument("--frames", metavar="A:B", help="frame range, inclusive (A:B, A:, :B or A); default all")
    p.add_argument("--voxel-size", type=_positive_length, metavar="M",
                   help="VDB voxel size in metres (default: the simulation's dx)")
    p.add_argument("--full-float", action="store_true", help="store VDB float grids as 32-bit (default 16-bit)")
    p.add_argument("--force", action="store_true", help="rewrite frames whose files already exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    add_farm_options(p)
    p.set_defaults(func=_export)

    v = sub.add_parser(
        "validate-export", help="check the USD and VDB files that `foamfx export` wrote",
        description="Runs USD's validators on DIR/usd/foamfx.usda and every frame layer, then foamfx's own "
                    "checks (array lengths, extents, volume fields, root metadata, vdb_print -l). "
                    "Prints one finding per line; exit status 1 if there is any.")
    v.add_argument("dir", type=Path, metavar="DIR", help="simulation output folder that was exported")
    v.add_argument("--quiet", action="store_true", help="print findings only, no summary line")
    v.set_defaults(func=_validate)


def _export(args):
    from foamfx.exporters.pipeline import export
    from foamfx.farm.client import farm_client

    usd, vdb = args.usd, args.vdb
    if not (usd or vdb or args.ply or args.vtu):
        usd = vdb = True
    with farm_client(args, paths=[args.dir], outputs=[args.dir]) as client:
        report = export(args.dir, usd=usd, vdb=vdb, ply=args.ply, vtu=args.vtu, points=args.points,
                        frames=args.frames, voxel_size=args.voxel_size, half=not args.full_float,
                        force=args.force, quiet=args.quiet, client=client)
    if not args.quiet:
        parts = [f"{fmt} {report.count(fmt)} written, {report.count(fmt, False)} skipped"
                 for fmt in ("usd", "vdb", "ply", "vtu") if fmt in report.written or fmt in report.skipped]
        print(f"exported frames {report.frames[0]}..{report.frames[-1]}: " + "; ".join(parts))
        if report.root:
            print(f"root stage: {report.root}")
    return 0


def _validate(args):
    from foamfx.exporters.validate import validate_export

    findings = validate_export(args.dir)
    for line in findings:
        print(line)
    if not args.quiet and not findings:
        print(f"{args.dir}: export is valid")
    return 1 if findings else 0
