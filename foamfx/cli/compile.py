"""Compile every foamfx kernel once, into numba's cache, before the first real run.

``foamfx compile`` (the Makefile's venv step runs it) runs tiny real work, so the kernels compile with exactly the argument types
a run uses, and numba keeps the code in ``__pycache__`` beside the sources:
later commands load it in milliseconds (foamfx.core.kernel_cache explains the cache).
numba compiles one kernel at a time per process, so the work is split over two
processes, one per core:

    solver      foamfx run dam_break --preset tiny: the FLIP solver's kernels first,
                then the foam, export and render stages on its water
    downstream  the same scene with its water moved by a formula ([prescribed]),
                no solver: the foam, export and render kernels, compiled while the
                other process compiles the solver's

What the second process compiles first, the first finds in the cache. Both write
into a temporary folder that is removed afterwards. Run again with everything
cached, it takes as long as the two tiny runs (seconds) and compiles nothing.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from foamfx.cli import common as cli_common

#: Wall seconds of the warm-up on 2 idle cores, for the progress line (an estimate: about half
#: the compile CPU seconds of docs/performance.md plus the tiny runs); the measured time is
#: printed at the end.
EXPECTED_SECONDS = 90

SCENE = Path(__file__).resolve().parents[2] / "houdini_style_scenes" / "dam_break.toml"

#: The water of the downstream group: a wave of particles across the dam break's tank (in 3D, so
#: the foam pass runs the same kernels on the same array types as on simulated water).
WAVE = """
[prescribed]
kind = "wave"
particles = 400
origin = [0.1, 0.45]
spacing = 0.0015
speed = 0.3
amplitude = 0.15
wavelength = 0.4
frequency = 2.0
"""


def wave_scene(text):
    """The dam break's scene text with its ``[[fluids]]`` replaced by the prescribed wave."""
    kept, skipping = [], False
    for line in text.splitlines():
        header = line.strip().startswith("[")
        if header:
            skipping = line.strip().startswith("[[fluids]]")
        if not skipping:
            kept.append(line)
    return "\n".join(kept) + "\n" + WAVE


def _run_group(name, folder):
    """Run group ``name``'s work in this process, recording what compiles into ``folder/NAME.json``."""
    from foamfx.cli.main import main
    from foamfx.core import kernel_cache

    folder = Path(folder)
    started = time.perf_counter()
    statuses = []
    with kernel_cache.CompileLog() as log:
        if name == "solver":
            from foamfx.solver import flip

            # the clump separation runs only where a cell packs more than CLUMP_THRESHOLD particles,
            # which the tiny run never does: every occupied cell counts here, so its kernels compile too
            flip.CLUMP_THRESHOLD = 0
            statuses.append(main(["run", SCENE, "--preset", "tiny", "--out", folder / "solver", "--quiet"]))
        elif name == "downstream":
            from foamfx.foam import water_field

            # the branch a large foam count takes (a dilated block mask, foamfx.kernels.water_reach),
            # which a tiny run never reaches: taken here for every query, so it compiles too
            water_field.MARK_BOXES_LIMIT = 0
            scene = folder / "wave.toml"
            scene.write_text(wave_scene(SCENE.read_text()))
            statuses.append(main(["run", scene, "--preset", "tiny", "--out", folder / "downstream", "--quiet"]))
        else:
            raise SystemExit(f"foamfx compile: unknown group {name!r}")
    record = {"group": name, "statuses": statuses, "wall_seconds": time.perf_counter() - started,
              "compile_seconds": log.seconds, "compile_cpu_seconds": log.cpu_seconds,
              "cpu_seconds": time.process_time(), "records": log.records}
    (folder / f"{name}.json").write_text(json.dumps(record, indent=1))
    return 0 if all(s == 0 for s in statuses) else 1


GROUPS = ("solver", "downstream")


def warm_up(jobs=2, quiet=False, folder=None, env=None):
    """Run the groups in ``jobs`` processes (1 or 2); returns ``(status, {group: record})``.

    ``folder``: where the tiny runs write a temporary folder (removed after; default the
    system's); ``env``: the children's environment (default this one).
    """
    say = (lambda line: None) if quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    started = time.perf_counter()
    say(f"compiling foamfx kernels, one time, ~{EXPECTED_SECONDS} s on 2 idle cores "
        f"({min(jobs, len(GROUPS))} processes; `foamfx compile` runs it again)")
    with tempfile.TemporaryDirectory(prefix="foamfx_compile_", dir=folder) as tmp:
        children = []
        order = list(GROUPS)
        for name in order:
            cmd = [sys.executable, "-m", "foamfx.cli.compile", "--group", name, "--folder", tmp]
            log = open(Path(tmp) / f"{name}.log", "w")
            children.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                                    env=env if env is not None else os.environ.copy()), log))
            if jobs < 2:
                children[-1][1].wait()
        status, records = 0, {}
        for name, child, log in children:
            child.wait()
            log.close()
            path = Path(tmp) / f"{name}.json"
            if child.returncode != 0 or not path.exists():
                status = 1
                tail = (Path(tmp) / f"{name}.log").read_text(errors="replace").strip().splitlines()[-5:]
                say(f"foamfx compile: the {name} warm-up failed (exit {child.returncode}):")
                for line in tail:
                    say(f"  {line}")
                continue
            records[name] = json.loads(path.read_text())
    wall = time.perf_counter() - started
    compiled = sum(len(r["records"]) for r in records.values())
    say(f"compiled {compiled} kernel signatures in {wall:.0f} s" if status == 0 else
        f"foamfx compile: incomplete after {wall:.0f} s; the first runs compile the rest")
    return status, records


def register(sub):
    p = sub.add_parser("compile", help="compile the numba kernels once, ahead of the first run (set-up does it)",
                       description="Compile every foamfx numba kernel into numba's cache (__pycache__ beside "
                                   "the sources) by running tiny real work in two processes, so later "
                                   "commands start at once; with everything compiled already it takes "
                                   "seconds. `make venv` runs it.")
    p.add_argument("--jobs", type=int, default=2, choices=(1, 2), help="processes to compile in (default 2)")
    cli_common.add_quiet(p)
    p.set_defaults(func=lambda args: warm_up(jobs=args.jobs, quiet=args.quiet)[0])


def main(argv=None):
    """The warm-up's child processes: ``python -m foamfx.cli.compile --group NAME --folder DIR``."""
    parser = argparse.ArgumentParser(prog="python -m foamfx.cli.compile")
    parser.add_argument("--group", choices=GROUPS, required=True)
    parser.add_argument("--folder", required=True)
    args = parser.parse_args(argv)
    return _run_group(args.group, args.folder)


if __name__ == "__main__":
    sys.exit(main())
