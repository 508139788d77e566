"""Rewrite old foamfx module paths to the package layout of issue #24.

    python tools/relayout.py FILE...      # rewrite these files in place
    python tools/relayout.py              # every tracked .py/.md/.toml/.txt/.cfg file and the Makefile

Reads tools/relayout_map.txt (old module, new module per line). Rewrites
``from foamfx import X`` into the new parent package (with ``as X`` where the
leaf name changed), dotted names anywhere in the text (imports, strings,
``mock`` targets, docs) and file paths such as ``foamfx/cache.py``.
A one-off migration aid for branches made before the move.
"""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_map():
    pairs = []
    for line in (ROOT / "tools" / "relayout_map.txt").read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            old, new = line.split()
            pairs.append((old, new))
    return dict(pairs)


def _path(module):
    if module.startswith("foamfx.exporters"):
        module = module[len("foamfx."):]
    return module.replace(".", "/")


def build_rules(mapping):
    olds = sorted(mapping, key=len, reverse=True)
    # an old module that is now a package (foamfx.scene, foamfx.cli, ...) is left alone where a
    # new submodule follows it (foamfx.scene.foam): the rewrite is idempotent on new-layout code
    alternatives = []
    for o in olds:
        folder = ROOT / _path(o)
        children = sorted(p.stem if p.suffix == ".py" else p.name for p in folder.iterdir()
                          if p.name != "__pycache__" and (p.suffix == ".py" or p.is_dir())) if folder.is_dir() else []
        guard = r"(?!\.(?:" + "|".join(map(re.escape, children)) + r")(?![\w]))" if children else ""
        alternatives.append(re.escape(o) + r"(?![\w])" + guard)
    dotted = re.compile(r"(?<![\w.])(" + "|".join(alternatives) + r")")
    paths = {}
    for old, new in mapping.items():
        op, np_ = _path(old), _path(new)
        if op != np_:
            paths[op + ".py"] = np_ + ".py"
            paths[op + "/"] = np_ + "/"
    pold = sorted(paths, key=len, reverse=True)
    pathre = re.compile(r"(?<![\w/.])(" + "|".join(re.escape(p) for p in pold) + r")(?![\w])")
    return dotted, pathre, paths


FROM_LINE = re.compile(r"^(?P<indent>[ \t]*)from (?P<module>(?:foamfx|exporters)[\w.]*) import (?P<names>[^()\n#\\]+?)(?P<comment>[ \t]*#.*)?$")


def _from_line(m, mapping, dotted):
    """``from P import a, b as c``: P renamed, and each name that was a moved module filed under its new parent."""
    module = dotted.sub(lambda d: mapping[d.group(1)], m.group("module"))
    groups = {}
    for item in (n.strip() for n in m.group("names").split(",")):
        if not item:
            continue
        parts = item.split()
        name, alias = parts[0], (parts[2] if len(parts) == 3 else None)
        old = m.group("module") + "." + name
        if old in mapping:
            parent, leaf = mapping[old].rsplit(".", 1)
        else:
            parent, leaf = module, name
        bound = alias or name
        groups.setdefault(parent, []).append(leaf if leaf == bound else f"{leaf} as {bound}")
    lines = [f"{m.group('indent')}from {parent} import {', '.join(items)}" for parent, items in groups.items()]
    if m.group("comment"):
        lines[0] += m.group("comment")
    return "\n".join(lines)


def rewrite(text, mapping, rules):
    dotted, pathre, paths = rules
    out = []
    for line in text.split("\n"):
        m = FROM_LINE.match(line)
        if m:
            line = _from_line(m, mapping, dotted)
        else:
            line = dotted.sub(lambda d: mapping[d.group(1)], line)
        out.append(pathre.sub(lambda p: paths[p.group(1)], line))
    return "\n".join(out)


def main(argv):
    mapping = load_map()
    rules = build_rules(mapping)
    files = argv or subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                                   check=True).stdout.split()
    changed = 0
    for name in files:
        p = Path(name)
        if not p.is_absolute():
            p = Path.cwd() / p if (Path.cwd() / p).exists() else ROOT / p
        if p.name in ("relayout.py", "relayout_map.txt") or not p.is_file():
            continue
        if p.suffix not in (".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".sh") and p.name != "Makefile":
            continue
        old = p.read_text()
        new = rewrite(old, mapping, rules)
        if new != old:
            p.write_text(new)
            changed += 1
    print(f"relayout: {changed} file(s) rewritten")


if __name__ == "__main__":
    main(sys.argv[1:])
