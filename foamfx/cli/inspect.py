"""``foamfx inspect PATH``: the command line and text report of :mod:`foamfx.inspect.report`.

``--frames N`` reports frame N: its particle counts and the statistics of
its attributes. ``--frames A:B`` reports the counts of every frame from A to
B and the statistics of the last of them (B, or the last frame there is);
without ``--frames``: the counts of every frame, the statistics of the last.
For a USD file the frames are time codes; a VDB file is one frame.
"""

import json
import sys
from pathlib import Path

from foamfx.cli import common as cli_common
from foamfx.io import failures
from foamfx.core.errors import FoamfxError
from foamfx.inspect.report import histogram, inspect_path
from foamfx.inspect.stats import PERCENTILES, fmt as _fmt

FRAMES_WHAT = "frames to report (counts of each, statistics of the last)"


def _stats_lines(stats, indent="    "):
    cols = ["min", "mean", "max"] + [f"p{q}" for q in PERCENTILES] + ["nan", "inf"]
    rows = [[name + (" |v|" if s.get("of") == "magnitude" else "")] + [_fmt(s.get(c)) for c in cols]
            for name, s in stats.items() if "min" in s]
    table = [["attribute"] + cols] + rows
    widths = [max(len(r[i]) for r in table) for i in range(len(cols) + 1)]
    return [indent + "  ".join(x.ljust(w) if i == 0 else x.rjust(w) for i, (x, w) in enumerate(zip(r, widths)))
            for r in table]


def _storage_line(s):
    """``codec blosc2 (zstd 1, shuffle + bytedelta), lossless: 43.4 B per particle per frame (72 B uncompressed)``."""
    codecs = []
    for codec in s["codec"]:
        detail = s.get("compression") or {}
        if codec == "blosc2" and detail.get("blosc2_codec"):
            codec += f" ({detail['blosc2_codec']} {detail.get('clevel')}, {' + '.join(detail.get('filters', []))})"
        elif codec == "none":
            codec = "none (format 1 frames)"
        codecs.append(codec)
    bpp = s["bytes_per_particle"]
    size = "no particles" if bpp is None else f"{bpp:.1f} B per particle per frame"
    return (f"codec {' and '.join(codecs) or 'none'}, {' and '.join(s['precision']) or 'lossless'}: {size} "
            f"({s['uncompressed_bytes_per_particle']} B uncompressed), {s['bytes'] / 2**20:.1f} MiB in these frames")


def format_report(report):
    """The text ``foamfx inspect`` prints for a report of :func:`inspect_path`."""
    lines = []
    if report["type"] == "cache":
        for kind, c in report["caches"].items():
            fr = c["frames"]
            lines.append(f"{c['folder']}: {kind} cache, format {c['format_version']}, {_fmt(c['fps'])} fps, "
                         f"dx {_fmt(c['dx'])} m")
            lines.append(f"  frames {fr['first']}..{fr['last']} ({fr['count']} frames"
                         + (f", missing {fr['missing']})" if fr["missing"] else ")"))
            lines.append("  " + _storage_line(c["storage"]))
            if "failures" in c:
                lines.append("  " + failures.summary_line(c["failures"]))
            per = c["per_frame"]
            # long caches: the first and last five frames, and every frame with a solver failure
            keep = [len(per) <= 20 or i < 5 or i >= len(per) - 5 or bool(failures.frame_note(p))
                    for i, p in enumerate(per)]
            for i, p in enumerate(per):
                if not keep[i]:
                    if keep[i - 1]:
                        lines.append("    ...")
                    continue
                types = ", ".join(f"{k} {v}" for k, v in p["counts_by_type"].items())
                bpp = "" if p.get("bytes_per_particle") is None else f"  {p['bytes_per_particle']:5.1f} B/particle"
                lines.append(f"    frame {p['frame']:>6}  t {_fmt(p['time']):>8} s  {p['count']:>9} particles"
                             f"  ({types}){bpp}{failures.frame_note(p)}")
            if c["stats"]:
                lines.append(f"  attributes at frame {c['stats_frame']}:")
                lines += _stats_lines(c["stats"])
            if "foam" in c:
                from foamfx.inspect.foam import foam_lines

                lines += foam_lines(c["foam"])
    elif report["type"] == "usd":
        lines.append(f"{report['path']}: USD, time {_fmt(report['start'])}..{_fmt(report['end'])}, "
                     f"{_fmt(report['fps'])} fps, upAxis {report['up_axis']}, "
                     f"metersPerUnit {_fmt(report['meters_per_unit'])}")
        for path, prim in report["prims"].items():
            counts = ", ".join(f"{_fmt(c['time'])}: {c['count']}" for c in prim["counts"][:8])
            more = " ..." if len(prim["counts"]) > 8 else ""
            lines.append(f"  {path} ({prim['type']}): points per time sample {counts}{more}")
            lines.append(f"  at time {_fmt(prim['stats_time'])}:")
            lines += _stats_lines(prim["stats"])
            if "counts_by_type" in prim:
                lines.append("    by foamType: " + ", ".join(f"{k} {v}" for k, v in prim["counts_by_type"].items()))
    else:
        lines.append(f"{report['path']}: VDB, {len(report['grids'])} grids")
        for name, g in report["grids"].items():
            lines.append(f"  {name}: {g['type']} {g['class']}, voxel size {_fmt(g['voxel_size'][0])}, "
                         f"{g['active_voxels']} active voxels, values {_fmt(g['min'])}..{_fmt(g['max'])}")
    return "\n".join(lines)


def register(sub):
    p = sub.add_parser("inspect", help="frame range, counts and attribute statistics of a cache, USD or VDB file",
                       description="Inspect a cache folder (OUT, OUT/water, OUT/foam), a USD file or a VDB file. "
                                   "--frames N: that frame's counts and attribute statistics; --frames A:B: the "
                                   "counts of every frame in A..B and the statistics of the last of them; "
                                   "default: every frame's counts, the last frame's statistics.")
    p.add_argument("path", type=Path, metavar="PATH",
                   help="what to inspect: a shot folder OUT (its water and foam caches), a cache folder "
                        "OUT/water or OUT/foam, one frame_NNNNNN.npz, a USD file (.usd/.usda/.usdc/.usdz; "
                        "frames are time codes) or a VDB file (.vdb)")
    cli_common.add_frames(p, FRAMES_WHAT)
    p.add_argument("--json", action="store_true", help="machine-readable JSON on stdout (nothing else)")
    p.add_argument("--hist", metavar="ATTR", help="write a histogram of ATTR at the last reported frame "
                                                  "(needs --out)")
    p.add_argument("--out", type=Path, metavar="FILE.png", help="where --hist writes its PNG")
    p.set_defaults(func=_run)


def _run(args):
    if args.hist:
        if args.out is None:
            raise FoamfxError("--hist: needs --out FILE.png")
        result = histogram(args.path, args.hist, args.out, frames=args.frames)
        print(json.dumps(result) if args.json else f"wrote {result['out']} ({result['count']} values of "
              f"{result['attribute']}, frame {result['frame']})")
        return 0
    report = inspect_path(args.path, frames=args.frames)
    if args.json:
        json.dump(report, sys.stdout, indent=2, sort_keys=True)
        sys.stdout.write("\n")
    else:
        print(format_report(report))
    return 0
