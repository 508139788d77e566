"""``foamfx import SRC --out DIR``."""

import sys
from pathlib import Path

from foamfx.cli import common as cli_common


def register(sub):
    p = sub.add_parser("import", help="turn another solver's particle sequence (USD, PLY/VTU) into DIR/water",
                       description="Read a particle sequence (a USD stage with UsdGeomPoints or a "
                                   "PointInstancer, or a PLY/VTU file sequence) and write DIR/water in "
                                   "foamfx's cache format, with ids, velocities, the frame acceleration, "
                                   "omega and L derived where the source lacks them. Resumes unless --force.")
    p.add_argument("src", metavar="SRC", help="a USD file, a folder, or a file pattern such as "
                                              "frames/frame_####.ply or cache/fluid.####.usdc")
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="output folder (the cache goes to DIR/water)")
    p.add_argument("--fps", type=float, metavar="F",
                   help="frames per second (default: the stage's timeCodesPerSecond; 24 for PLY/VTU)")
    cli_common.add_frames(p, "source frames to import")
    p.add_argument("--map", action="append", metavar="NAME=ATTR", default=[],
                   help="read foamfx's NAME (position, velocity, id) from the source attribute ATTR; repeatable")
    p.add_argument("--prim", metavar="PATH", help="USD prim to read (default: the only points prim)")
    p.add_argument("--omega", choices=("torque", "vorticity"),
                   help="how omega and L are derived: torque (Eqs. 11-13 on each frame's velocity change, "
                        "the default) or vorticity (1/2 curl v)")
    p.add_argument("--scene", metavar="FILE", help="a foamfx scene for the domain, cameras, colliders and [foam] "
                                                   "settings (default: the data's bounds, a default camera)")
    p.add_argument("--preset", metavar="NAME", help="a [presets.NAME] of the --scene file")
    p.add_argument("--collider", action="append", default=[], metavar="MESH",
                   help="a collider: an OBJ/STL/PLY file (in the source's units and axes) or a USD mesh "
                        "prim path of the source stage; repeatable")
    cli_common.add_force(p, "an existing imported cache")
    cli_common.add_threads(p)
    cli_common.add_quiet(p)
    p.set_defaults(func=_run)


def _run(args):
    cli_common.apply_threads(args)
    from foamfx.core.frames import parse_frames
    from foamfx.importer.readers import parse_map
    from foamfx.importer.convert import import_sequence

    summary = import_sequence(args.src, args.out, fps=args.fps, frames=parse_frames(args.frames),
                              mapping=parse_map(args.map), prim=args.prim, omega=args.omega, scene=args.scene,
                              preset=args.preset,
                              colliders=args.collider, force=args.force, quiet=args.quiet)
    if not args.quiet:
        a, b = summary["frames"]
        m = summary["manifest"]["import"]
        match = m["id_matching"]
        note = (f"; ids matched over {match['frames_matched']} frames, {100 * match['unmatched_fraction']:.2f} % "
                "unmatched") if match.get("frames_matched") else ""
        print(f"foamfx import: frames {a}-{b} in {summary['out']} ({summary['written']} written, "
              f"{summary['skipped']} already done; spacing {m['particles']['spacing']:.4g} m, "
              f"omega by {m['omega_method']}{note}; {summary['seconds']:.1f} s)", file=sys.stderr)
    return 0
