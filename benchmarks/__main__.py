"""Benchmark runner.

Each benchmark is a module ``benchmarks/<name>.py`` with::

    DESCRIPTION = "one line"
    def add_arguments(parser): ...          # its own options
    def run(args) -> list[dict]: ...        # one dict per table row

The runner prints the rows as a table and, with ``--json PATH``, writes
``{"machine": {...}, "benchmark": name, "rows": [...]}``. ``all`` runs every
benchmark with its defaults. Compare numbers as ratios within one run: the
machines are noisy.
"""

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

NAMES = ["water", "angular", "foam", "foam_nodes", "foam_motion", "foam_source", "foam_accuracy", "export", "render", "farm", "importer", "preflight",
         "threading_layer", "scene", "usd_solids", "compile", "cache"]


def machine_info():
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["processor"] = line.split(":", 1)[1].strip()
                    break
        with open("/proc/meminfo") as f:
            info["memory_gib"] = round(int(f.readline().split()[1]) / 2**20, 1)
    except OSError:
        pass
    import numba
    import numpy

    info["numpy"] = numpy.__version__
    info["numba"] = numba.__version__
    info["numba_threads"] = numba.get_num_threads()
    return info


def format_table(rows):
    if not rows:
        return "(no rows)"
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    widths = {c: max(len(c), *(len(fmt(r.get(c))) for r in rows)) for c in cols}
    lines = ["  ".join(c.rjust(widths[c]) for c in cols), "  ".join("-" * widths[c] for c in cols)]
    lines += ["  ".join(fmt(r.get(c)).rjust(widths[c]) for c in cols) for r in rows]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="name", required=True)
    modules = {}
    for name in NAMES:
        try:
            modules[name] = importlib.import_module(f"benchmarks.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"benchmarks.{name}":
                continue
            raise
        p = sub.add_parser(name, help=modules[name].DESCRIPTION)
        modules[name].add_arguments(p)
        p.add_argument("--json", type=Path, help="also write the results to this JSON file")
    p = sub.add_parser("all", help="every benchmark with its defaults")
    p.add_argument("--json", type=Path)
    args = parser.parse_args(argv)

    names = list(modules) if args.name == "all" else [args.name]
    report = {"machine": machine_info(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "results": {}}
    for name in names:
        if args.name == "all":
            sub_args = sub.choices[name].parse_args([])
        else:
            sub_args = args
        rows = modules[name].run(sub_args)
        report["results"][name] = rows
        print(f"\n== {name}: {modules[name].DESCRIPTION}")
        print(format_table(rows))
        sys.stdout.flush()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
