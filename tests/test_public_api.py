"""The scripting API's edges: what ``foamfx.cache`` exports, read-only frames, context managers,
manifest accessors, an importable ``exporters``, and an API reference built from the docstrings."""

import builtins
import subprocess
import sys

import numpy as np
import pytest

import foamfx.cache
from helpers import ROOT


def test_star_import_does_not_shadow_builtins():
    names = {}
    exec("from foamfx.cache import *", names)
    assert "open" not in names
    assert not (set(names) - {"__builtins__"}) & set(dir(builtins))
    assert set(foamfx.cache.__all__) <= set(dir(foamfx.cache))


def test_frames_are_read_only_and_reads_stay_unchanged(water_cache):
    with foamfx.cache.open(water_cache[0]) as water:
        frame = water[water.frames[-1]]
        before = frame["position"].copy()
        with pytest.raises(ValueError, match="read-only"):
            frame["position"][0] = 99.0
        assert np.array_equal(water[water.frames[-1]]["position"], before)
        mine = frame["position"].copy()  # a copy is the script's own
        mine[0] = 99.0
        assert np.array_equal(frame["position"], before)


def test_frame_context_manager_closes_the_file(water_cache):
    water = foamfx.cache.open(water_cache[0])
    with water[water.frames[0]] as frame:
        n = frame.count
        first = frame["id"]
    assert frame._npz.fid is None or frame._npz.fid.closed
    assert first.shape == (n,)  # what was read stays usable


def test_manifest_accessors(water_cache):
    water = foamfx.cache.open(water_cache[0])
    m = water.manifest
    assert water.fps == m["fps"] and water.dx == m["dx"]
    assert water.frame_range == (m["frame_start"], m["frame_end"])
    assert water.particle_radius == m["particle_radius"]
    assert water.particle_mass == m["particle_mass"]
    assert water.cameras == m["cameras"] and water.kind == "water"


def test_exporters_import_from_a_plain_checkout():
    out = subprocess.run([sys.executable, "-c", "import exporters; print(exporters.__file__)"], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(ROOT / "exporters" / "__init__.py")


def test_the_cli_never_hides_a_command():
    out = subprocess.run([sys.executable, "-m", "foamfx", "--help"], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    for command in ("sim", "foam", "export", "validate-export", "render", "run", "wedge", "import", "inspect"):
        assert f"    {command} " in out.stdout or f"    {command}\n" in out.stdout, command


def test_api_reference_builds_without_warnings(tmp_path):
    pytest.importorskip("pdoc")
    out = subprocess.run([sys.executable, "-W", "error::UserWarning", "-m", "pdoc", "-o", str(tmp_path),
                          "foamfx.cache", "foamfx.inspect.report", "exporters"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Warn" not in out.stderr, out.stderr[-2000:]
    page = (tmp_path / "foamfx" / "cache.html").read_text()
    for name in ("open_shot", "Frame", "Cache"):
        assert name in page
