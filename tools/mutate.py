"""Mutation testing of the foam pass: change the code one small way at a time, see a test fail.

Two modes, both re-runnable (``python tools/mutate.py --help``):

- ``named``: the mutations listed in :data:`NAMED` (each issue-23 bug a test
  must catch), each with the tests that must kill it;
- ``sample``: operator and constant mutations generated from the source of
  ``foamfx/foam/*.py`` and the foam kernels (``+ -> -``, ``< -> <=``,
  ``min -> max``, ``0.5 -> 1.0``, ``True -> False``, ...), one per line,
  sampled deterministically (``--count``, ``--seed``); each mutant runs the
  fast tests mapped to its module in :data:`TESTS_FOR` with a time limit.

A mutant is *killed* when the tests fail (or time out), *survives* when they
pass. The file is restored after every mutant (also on Ctrl-C); numba's cache
notices the changed source and recompiles, so the first test of a kernel
mutant pays its compilation. Results go to ``--json``. ``--root COPY`` runs on a
copy of the repository (``git worktree add`` or ``cp -r``), with COPY first on
``PYTHONPATH``, so the checkout stays usable meanwhile.
"""

import argparse
import ast
import json
import os
import random
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

#: (name, file, old text, new text, pytest selection): the bugs issue 23 found tests blind to.
NAMED = [
    ("emission dt = 1/24", "foamfx/foam/birth.py", "p.rate * phi * area * ctx.frame_dt",
     "p.rate * phi * area * (1.0 / 24.0)", ["tests/test_foam_birth_emission.py", "-k", "rate_times_area"]),
    ("dissolution dt = 1/30", "foamfx/foam/dissolution.py", "dt = float(ctx.frame_dt)", "dt = 1.0 / 30.0",
     ["tests/test_foam_dissolution.py"]),
    ("no tangential projection", "foamfx/kernels/foam_sample.py", "if t == SURFACE and tangential_surface:",
     "if False:", ["tests/test_foam_motion.py", "-k", "tangential"]),
    ("no fast-decay clamp", "foamfx/kernels/foam_dissolve.py", "life = max(life + change, fade_start - dt)",
     "life = life + change", ["tests/test_foam_dissolution.py", "-k", "fast_decay"]),
    ("no h/2 surface-hold limit", "foamfx/kernels/foam_integrate.py", "if length > 0.5 * h:", "if length > 1e9 * h:",
     ["tests/test_foam_motion.py", "-k", "surface_hold"]),
    ("Eq. 14 sign of r x v_p", "foamfx/kernels/foam_sample.py", "omega_pf_out[f, 0] = (ay * wz - az * wy - cx) * inv",
     "omega_pf_out[f, 0] = (ay * wz - az * wy + cx) * inv",
     ["tests/test_foam_motion_diagnostics.py", "-k", "spinning"]),
    ("clumping in 3D, not in the plane", "foamfx/foam/diagnostics.py", "if flat.any():", "if False:",
     ["tests/test_foam_motion_diagnostics.py", "-k", "spinning"]),
    ("speed ratios count newborns", "foamfx/foam/diagnostics.py",
     "keep = carried & (foam.age > 0.0) & (sample.local_speed > RATIO_FLOOR)",
     "keep = carried & (sample.local_speed > RATIO_FLOOR)", ["tests/test_foam_motion_diagnostics.py", "-k", "newborn"]),
    ("reversed cross product in the transfer", "foamfx/kernels/foam_sample.py",
     "bx += w * vx - wr * rv * rx + w * (oy * rz - oz * ry)", "bx += w * vx - wr * rv * rx - w * (oy * rz - oz * ry)",
     ["tests/test_foam_motion.py", "-k", "co_rotating or one_sided"]),
    ("birth switched off", "foamfx/foam/birth.py", "counts = emission.stochastic_round(expected, rng)",
     "counts = emission.stochastic_round(0.0 * expected, rng)",
     ["tests/test_foam_birth_shots.py", "-k", "rest_tank"]),
    ("culling chance doubled", "foamfx/foam/dissolution.py", "1.0 - capacity / np.maximum(crowd, 1.0)",
     "1.0 - 0.5 * capacity / np.maximum(crowd, 1.0)", ["tests/test_foam_dissolution.py", "-k", "culling"]),
    ("smoothing per node again", "foamfx/foam/birth.py",
     "smoothed, F = curvature.curvature_flow(distance, space, iterations, tau, jump)",
     "smoothed, F = curvature.curvature_flow(distance, space, 40, 0.4, jump)",
     ["tests/test_foam_birth_maps.py", "-k", "same_part"]),
    ("mean curvature's mixed term", "foamfx/foam/curvature.py",
     "return -(e * n - 2.0 * f * m + g * l_) / (2.0 * (e * g - f * f))",
     "return -(e * n + 2.0 * f * m + g * l_) / (2.0 * (e * g - f * f))",
     ["tests/test_foam_birth_maps.py", "-k", "planes_is_zero"]),
    ("birth timings", "foamfx/foam/birth.py", 'seconds["emission"] = time.perf_counter() - t0 - seconds["triangulate"]',
     'seconds["emission"] = time.perf_counter() + t0 - seconds["triangulate"]',
     ["tests/test_foam_birth_emission.py", "-k", "timings"]),
    ("projection's y row sign", "foamfx/foam/projection.py",
     "yc = P[1, 0] * px + P[1, 1] * py + P[1, 2] * pz + P[1, 3]", "yc = P[1, 0] * px + P[1, 1] * py - P[1, 2] * pz + P[1, 3]",
     ["tests/test_foam_birth_maps.py", "-k", "tilted"]),
    ("splat radius row norm", "foamfx/foam/projection.py",
     "row0 = math.sqrt(P[0, 0] ** 2 + P[0, 1] ** 2 + P[0, 2] ** 2)\n    for p in prange",
     "row0 = math.sqrt(P[0, 0] ** 2 + P[0, 1] ** 2 - P[0, 2] ** 2)\n    for p in prange",
     ["tests/test_foam_birth_maps.py", "-k", "tilted"]),
    ("renderer pixel off by one", "foamfx/render/splat.py", "ix = int(math.floor(px))",
     "ix = int(math.floor(px)) + 1", ["tests/test_render.py", "-k", "many_particles"]),
    ("no fixed-speed translation on the fig. 9 wave", "foamfx/kernels/foam_sample.py",
     "ux, uy, uz = svx * inv, svy * inv, svz * inv", "ux, uy, uz = svx * inv * 0.99, svy * inv, svz * inv",
     ["tests/test_fig9.py", "-k", "rides"]),
    ("dissolution dt = 1/30 at 60 fps (frame rate)", "foamfx/foam/dissolution.py", "dt = float(ctx.frame_dt)",
     "dt = 1.0 / 30.0", ["tests/test_foam_frame_rate.py"]),
    ("emission dt = 1/30 (frame rate)", "foamfx/foam/birth.py", "p.rate * phi * area * ctx.frame_dt",
     "p.rate * phi * area * (1.0 / 30.0)", ["tests/test_foam_frame_rate.py"]),
    ("triangles across depth jumps", "foamfx/foam/birth.py", "expected[across] = 0.0", "pass",
     ["tests/test_foam_birth_emission.py", "-k", "hides"]),
    ("wave_only by motion type, not birth", "foamfx/kernels/foam_sample.py",
     "(not wave_only or criterion[f] == WAVE_BORN)", "(t == FAST_SURFACE or not wave_only)",
     ["tests/test_foam_motion.py", "-k", "wave_only"]),
]

#: module -> fast tests that exercise it (pytest arguments) for the sampled mutants.
TESTS_FOR = {
    "foamfx/foam/projection.py": ["tests/test_foam_birth_maps.py", "-k", "not particle_sphere and not ball"],
    "foamfx/foam/curvature.py": ["tests/test_foam_birth_maps.py", "-k", "curvature or flow"],
    "foamfx/foam/regions.py": ["tests/test_foam_birth_regions.py", "tests/test_foam_birth_emission.py"],
    "foamfx/foam/emission.py": ["tests/test_foam_birth_emission.py"],
    "foamfx/foam/birth.py": ["tests/test_foam_birth_emission.py", "tests/test_foam_birth_maps.py", "-k",
                             "sheet or cap or hides or mask or slow or same_part"],
    "foamfx/foam/dissolution.py": ["tests/test_foam_dissolution.py"],
    "foamfx/kernels/foam_dissolve.py": ["tests/test_foam_dissolution.py"],
    "foamfx/foam/diagnostics.py": ["tests/test_foam_motion_diagnostics.py", "-k", "not every_frame"],
    "foamfx/foam/types.py": ["tests/test_foam_motion.py", "-k", "types or hold or integrat or spray or bubble"],
    "foamfx/kernels/foam_integrate.py": ["tests/test_foam_motion.py", "-k",
                                         "types or hold or integrat or spray or bubble or orbit"],
    "foamfx/foam/spin_transfer.py": ["tests/test_foam_motion.py", "-k", "eq14 or eq15 or transfer or rotating"],
    "foamfx/kernels/foam_sample.py": ["tests/test_foam_motion.py"],
    "foamfx/kernels/foam_nearest.py": ["tests/test_foam_motion_diagnostics.py", "-k", "nearest or clark"],
}

#: text mutations per token: (regex, replacement)
OPERATORS = [
    (r" \+ ", " - "), (r" - ", " + "), (r" \* ", " / "), (r" / ", " * "),
    (r" < ", " <= "), (r" <= ", " < "), (r" > ", " >= "), (r" >= ", " > "),
    (r" == ", " != "), (r" != ", " == "), (r"\bmin\(", "max("), (r"\bmax\(", "min("),
    (r"\band\b", "or"), (r"\bor\b", "and"), (r"\bTrue\b", "False"), (r"\bFalse\b", "True"),
    (r"(?<![\w.])0\.5(?![\d])", "1.0"), (r"(?<![\w.])1\.0(?![\d])", "2.0"), (r"(?<![\w.])2\.0(?![\d])", "1.0"),
    (r"(?<![\w.])0\.0(?![\d])", "1.0"), (r"(?<![\w.\[])1(?![\w.\]])", "2"), (r"(?<![\w.\[])0(?![\w.\]])", "1"),
    (r"\+= ", "-= "), (r"-= ", "+= "),
]


def code_lines(text):
    """Line numbers (1-based) holding code, not docstrings, comments or blank lines."""
    tree = ast.parse(text)
    doc = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(getattr(node, "value", None), ast.Constant) and \
                isinstance(node.value.value, str):
            doc.update(range(node.lineno, node.end_lineno + 1))
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#") and i not in doc and not s.startswith(("import ", "from ", "@", "def ",
                                                                               "class ", "assert ")):
            out.append(i)
    return out


def candidates(path):
    """Every single-site mutation of ``path``: (path, line, column, old line, new line)."""
    text = (ROOT / path).read_text()
    lines = text.splitlines()
    out = []
    for i in code_lines(text):
        line = lines[i - 1]
        code = line.split("  #")[0]
        for pattern, repl in OPERATORS:
            for m in re.finditer(pattern, code):
                new = line[:m.start()] + re.sub(pattern, repl, m.group(0)) + line[m.end():]
                if new != line:
                    out.append((path, i, m.start(), line, new))
    return out


def run_tests(selection, timeout):
    cmd = [PYTHON, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *selection]
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)
        # 1: a test failed; 2: collection failed (the mutant broke an import): both caught
        status = "survived" if r.returncode == 0 else ("killed" if r.returncode in (1, 2) else f"error {r.returncode}")
        if r.returncode == 5:
            status = "no tests"
    except subprocess.TimeoutExpired:
        status = "timeout"  # not counted as killed: on a loaded machine it may only be slow
    return status, time.perf_counter() - t0


def apply(path, old, new, count_check=True):
    """Replace ``old`` by ``new`` in ``path`` once; returns the original text."""
    target = ROOT / path
    text = target.read_text()
    if count_check and text.count(old) != 1:
        raise SystemExit(f"{path}: {old!r} occurs {text.count(old)} times, expected once")
    target.write_text(text.replace(old, new, 1))
    return text


def run_named(args):
    rows = []
    for name, path, old, new, selection in NAMED:
        if args.only and not any(o in name for o in args.only):
            continue
        original = apply(path, old, new)
        try:
            status, seconds = run_tests(selection, args.timeout)
        finally:
            (ROOT / path).write_text(original)
        rows.append({"mutation": name, "file": path, "tests": " ".join(selection), "status": status,
                     "seconds": round(seconds, 1)})
        print(f"{status:>18}  {seconds:6.1f} s  {name}  ({path})", flush=True)
    return rows


def run_sample(args):
    pool = []
    for path in sorted(args.modules or TESTS_FOR):
        pool += candidates(path)
    rng = random.Random(args.seed)
    chosen = sorted(rng.sample(pool, min(args.count, len(pool))), key=lambda c: (c[0], c[1], c[2]))
    print(f"{len(pool)} candidate mutants in {len(args.modules or TESTS_FOR)} modules, {len(chosen)} sampled "
          f"(seed {args.seed})",
          flush=True)
    rows = []
    for path, line, col, old, new in chosen:
        target = ROOT / path
        original = target.read_text()
        lines = original.splitlines(keepends=True)
        lines[line - 1] = new + ("\n" if lines[line - 1].endswith("\n") else "")
        target.write_text("".join(lines))
        try:
            status, seconds = run_tests(TESTS_FOR[path], args.timeout)
        finally:
            target.write_text(original)
        rows.append({"file": path, "line": line, "old": old.strip(), "new": new.strip(), "status": status,
                     "seconds": round(seconds, 1)})
        if args.json:  # after every mutant, so an interrupted run keeps what it measured
            args.json.write_text(json.dumps(rows, indent=1) + "\n")
        print(f"{status:>18}  {seconds:6.1f} s  {path}:{line}  {new.strip()}", flush=True)
    killed = sum(r["status"] == "killed" for r in rows)
    print(f"killed {killed} of {len(rows)}; survived {sum(r['status'] == 'survived' for r in rows)}; "
          f"timed out {sum(r['status'] == 'timeout' for r in rows)}")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=["named", "sample"])
    parser.add_argument("--count", type=int, default=200, help="sampled mutants (sample mode)")
    parser.add_argument("--seed", type=int, default=23)
    parser.add_argument("--timeout", type=float, default=300.0, help="s per mutant's tests")
    parser.add_argument("--only", nargs="*", help="named mode: mutations whose name contains one of these")
    parser.add_argument("--modules", nargs="*", help="sample mode: only these files (default: all mapped)")
    parser.add_argument("--root", type=Path, help="work on this copy of the repository (default: this one), "
                        "so the checkout stays usable while mutants run")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    global ROOT
    if args.root is not None:
        ROOT = args.root.resolve()
    rows = run_named(args) if args.mode == "named" else run_sample(args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
