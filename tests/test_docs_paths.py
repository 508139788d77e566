"""Every file path and module that README.md and docs/ name exists in the project.

Paths are taken from inline code and plain text (``foamfx/...py``,
``exporters/...``, ``tests/...``, ``benchmarks/...``, ``houdini_style_scenes/...``,
``docs/...``, ``tools/...``); modules are dotted ``foamfx.x.y`` / ``exporters.x``
names, resolved to a module or to a name defined in one.
"""

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PATH = re.compile(r"(?<![\w./-])((?:foamfx|exporters|tests|benchmarks|houdini_style_scenes|docs|tools|\.ci)"
                  r"/[\w./*-]*[\w*])")
MODULE = re.compile(r"(?<![\w./-])((?:foamfx|exporters)(?:\.[A-Za-z_]\w*)+)")


#: ``foamfx.usda``, ``foamfx.0001.vdb``: file names, not modules.
FILE_SUFFIXES = {"usd", "usda", "usdc", "vdb", "npz", "json", "toml", "png", "mp4", "py"}


def _resolves(dotted):
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ModuleNotFoundError:
            continue
        for attr in parts[n:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_paths_named_in_docs_exist(page):
    missing = []
    for m in PATH.finditer(page.read_text()):
        text = m.group(1).rstrip(".")
        if any(ch in text for ch in "*"):
            found = list(ROOT.glob(text))
        else:
            found = [ROOT / text] if (ROOT / text).exists() else []
        if not found and not re.search(r"NNNN|_N+\.|\{|/[A-Z]+\.", text):  # placeholders: NNNN, {frame}, NAME
            missing.append(text)
    assert not missing, f"{page.name} names paths that do not exist: {sorted(set(missing))}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_modules_named_in_docs_exist(page):
    names = {m.group(1).rstrip(".") for m in MODULE.finditer(page.read_text())}
    missing = sorted(n for n in names if n.rsplit(".", 1)[-1] not in FILE_SUFFIXES and not _resolves(n))
    assert not missing, f"{page.name} names modules or functions that do not exist: {missing}"
