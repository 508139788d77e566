"""``foamfx sim``: the cache it writes, bad input, and resuming a killed run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import foamfx
from helpers import ROOT, SCENES, foamfx_cli

DAM = SCENES / "dam_break.toml"


def assert_one_line_error(result, *needles):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def write_scene(path, text):
    path.write_text(text)
    return path


BASE = """
[scene]
name = "bad"
[domain]
resolution = 8
[[fluids]]
volume = { shape = "box", center = [0.5, 0.2, 0.5], size = [1.0, 0.4, 1.0] }
"""


@pytest.mark.parametrize("edit, key", [
    (("resolution = 8", "resolution = 8\nresolutoin = 4"), "domain.resolutoin"),
    (("resolution = 8", 'resolution = "eight"'), "domain.resolution"),
    (("resolution = 8", "resolution = -16"), "domain.resolution"),
    (('name = "bad"', 'name = "bad"\nfps = "fast"'), "scene.fps"),
    (('shape = "box"', 'shape = "teapot"'), "fluids.0.volume"),
    (("[[fluids]]", '[[colliders]]\nsolid = { shape = "mesh", file = "missing.obj" }\n[[fluids]]'),
     "colliders.0.solid.file"),
])
def test_bad_scene_exits_2_naming_file_and_key(tmp_path, edit, key):
    scene = write_scene(tmp_path / "scene.toml", BASE.replace(*edit))
    result = foamfx_cli("sim", scene, "--out", tmp_path / "out", "--quiet")
    assert_one_line_error(result, str(scene), key)


def test_missing_scene_file_and_unknown_preset(tmp_path):
    assert_one_line_error(foamfx_cli("sim", tmp_path / "none.toml", "--out", tmp_path), "none.toml")
    result = foamfx_cli("sim", DAM, "--preset", "huge", "--out", tmp_path)
    assert_one_line_error(result, str(DAM), "presets.huge", "tiny")
    result = foamfx_cli("sim", DAM, "--frames", "9:3", "--out", tmp_path)
    assert_one_line_error(result, "--frames")
    broken = write_scene(tmp_path / "broken.toml", "[scene\nname=")
    assert_one_line_error(foamfx_cli("sim", broken, "--out", tmp_path), str(broken), "TOML")


def test_sim_writes_a_complete_cache(tmp_path):
    result = foamfx_cli("sim", DAM, "--preset", "tiny", "--out", tmp_path, "--quiet")
    assert result.returncode == 0, result.stderr
    cache = foamfx.cache.open(tmp_path)
    m = cache.manifest
    assert cache.frames == list(range(1, 8))
    assert m["fps"] == 30.0 and m["dx"] == pytest.approx(1 / 16) and m["frame_end"] == 7
    assert m["domain"]["resolution"] == [16, 16, 16] and m["foamfx_version"] == foamfx.__version__
    assert m["parameters"]["solver"]["flip_ratio"] == 0.95
    assert [c["name"] for c in m["cameras"]] == ["main", "side"]
    first, last = cache[1], cache[7]
    assert first.time == 0.0 and last.time == pytest.approx(6 / 30)
    assert set(first["id"]) == set(last["id"])  # ids persist
    assert np.isfinite(last["omega"]).all() and np.abs(last["angular_momentum"]).max() > 0
    assert last["acceleration"].max() > 1.0  # the column is collapsing
    # running again finds nothing to do and changes nothing
    before = (tmp_path / "water" / "frame_000007.npz").read_bytes()
    again = foamfx_cli("sim", DAM, "--preset", "tiny", "--out", tmp_path, "--quiet")
    assert again.returncode == 0
    assert (tmp_path / "water" / "frame_000007.npz").read_bytes() == before
    # another scene into the same folder is refused without --force
    other = foamfx_cli("sim", SCENES / "water_box_rest.toml", "--preset", "tiny", "--out", tmp_path)
    assert_one_line_error(other, "--force")


def read_all(out):
    cache = foamfx.cache.open(out)
    return {f: {k: np.array(v) for k, v in cache[f].items()} for f in cache.frames}


def test_killed_run_resumes_to_the_same_cache(tmp_path):
    args = [DAM, "--preset", "tiny", "--frames", "1:16", "--quiet"]
    reference = tmp_path / "reference"
    assert foamfx_cli("sim", *args[:1], *args[1:], "--out", reference).returncode == 0
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "foamfx", "sim", *map(str, args), "--out", str(killed)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    target = killed / "water" / "frame_000006.npz"
    while not target.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = foamfx.cache.open(killed).frames
    assert partial and partial[-1] < 16, "the run finished before it could be killed"
    for f in partial:  # every frame on disk is whole
        frame = foamfx.cache.open(killed)[f]
        assert all(frame[k].shape[0] == frame.count for k in frame)
    result = foamfx_cli("sim", *args, "--out", killed)
    assert result.returncode == 0, result.stderr
    a, b = read_all(reference), read_all(killed)
    assert sorted(a) == sorted(b) == list(range(1, 17))
    for f in a:
        for k in a[f]:
            np.testing.assert_array_equal(a[f][k], b[f][k], err_msg=f"frame {f} {k}")
    assert not list((killed / "water").rglob(".*tmp*"))
