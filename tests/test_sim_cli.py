"""``foamfx sim``: the cache it writes, bad input, and resuming a killed run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import foamfx
from foamfx.solver import water_checkpoint as checkpoint
from helpers import ROOT, SCENES, foamfx_cli, needs_threads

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
    # the density projection reuses the uniform pressure system: refused with the reason
    (("[domain]", '[solver]\npressure = { face_density = "particles" }\n[domain]'), "pressure.face_density"),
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
    cache = foamfx.io.cache.open(tmp_path)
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
    # checkpoints every 10 frames by default, and always the last: frames 1..7 keep only frame 7's
    assert checkpoint.available(tmp_path / "water") == [7]
    # running again finds nothing to do and changes nothing
    before = (tmp_path / "water" / "frame_000007.npz").read_bytes()
    again = foamfx_cli("sim", DAM, "--preset", "tiny", "--out", tmp_path, "--quiet")
    assert again.returncode == 0
    assert (tmp_path / "water" / "frame_000007.npz").read_bytes() == before
    # another scene into the same folder is refused without --force
    other = foamfx_cli("sim", SCENES / "water_box_rest.toml", "--preset", "tiny", "--out", tmp_path)
    assert_one_line_error(other, "--force")


def read_all(out):
    cache = foamfx.io.cache.open(out)
    return {f: {k: np.array(v) for k, v in cache[f].items()} for f in cache.frames}


def assert_same_arrays(a, b):
    assert sorted(a) == sorted(b)
    for f in a:
        for k in a[f]:
            np.testing.assert_array_equal(a[f][k], b[f][k], err_msg=f"frame {f} {k}")


#: 16 frames, a checkpoint every 6: checkpoints land on frames 7, 13 and 16 (the last)
RESUME_ARGS = [DAM, "--preset", "tiny", "--frames", "1:16", "--checkpoint-every", "6", "--quiet"]


def test_killed_between_checkpoints_resumes_to_the_same_cache(tmp_path):
    reference = tmp_path / "reference"
    assert foamfx_cli("sim", *RESUME_ARGS, "--out", reference).returncode == 0
    assert checkpoint.available(reference / "water") == [13, 16]  # the newest two are kept
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "foamfx", "sim", *map(str, RESUME_ARGS), "--out", str(killed)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    target = killed / "water" / "frame_000009.npz"  # two frames past checkpoint 7, four before 13
    while not target.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = foamfx.io.cache.open(killed).frames
    saved = checkpoint.available(killed / "water")
    assert partial and partial[-1] < 16, "the run finished before it could be killed"
    assert saved == [7] and partial[-1] >= 9, (saved, partial)  # frames on disk past the last checkpoint
    for f in partial:  # every frame on disk is whole
        frame = foamfx.io.cache.open(killed)[f]
        assert all(frame[k].shape[0] == frame.count for k in frame)
    result = foamfx_cli("sim", *RESUME_ARGS, "--out", killed)
    assert result.returncode == 0, result.stderr
    resumed = read_all(killed)
    assert sorted(resumed) == list(range(1, 17))
    assert_same_arrays(read_all(reference), resumed)
    assert checkpoint.available(killed / "water") == [13, 16]
    assert not list((killed / "water").rglob(".*tmp*"))


def test_resume_needs_every_frame_up_to_its_checkpoint(tmp_path):
    """A frame deleted below every checkpoint: the run cannot resume past it, so it starts over
    and writes the same cache again; with every frame present a rerun changes nothing."""
    assert foamfx_cli("sim", *RESUME_ARGS, "--out", tmp_path).returncode == 0
    before = read_all(tmp_path)
    (tmp_path / "water" / "frame_000010.npz").unlink()  # checkpoints 13 and 16 both lie past it
    frame_2 = tmp_path / "water" / "frame_000002.npz"
    stamp = frame_2.stat().st_mtime_ns
    assert foamfx_cli("sim", *RESUME_ARGS, "--out", tmp_path).returncode == 0
    assert frame_2.stat().st_mtime_ns != stamp  # re-simulated from the start
    assert_same_arrays(before, read_all(tmp_path))
    stamp = frame_2.stat().st_mtime_ns
    assert foamfx_cli("sim", *RESUME_ARGS, "--out", tmp_path).returncode == 0
    assert frame_2.stat().st_mtime_ns == stamp


@needs_threads
def test_one_thread_and_all_threads_write_the_same_cache(tmp_path):
    """The whole solver (the angular stage's chunked scheduling included) and the background
    writer: the thread count changes no byte of any array."""
    args = [DAM, "--preset", "tiny", "--frames", "1:6", "--quiet"]
    assert foamfx_cli("sim", *args, "--out", tmp_path / "all").returncode == 0
    assert foamfx_cli("sim", *args, "--threads", "1", "--out", tmp_path / "one").returncode == 0
    assert_same_arrays(read_all(tmp_path / "all"), read_all(tmp_path / "one"))


def test_checkpoint_schedule_frames_and_wall_time():
    clock = [0.0]
    every_5 = checkpoint.Schedule(1, 23, every=5, seconds=0, clock=lambda: clock[0])
    assert [f for f in range(2, 24) if every_5.due(f)] == [6, 11, 16, 21, 23]
    timed = checkpoint.Schedule(1, 100, every=50, seconds=60, clock=lambda: clock[0])
    clock[0] = 59.0
    assert not timed.due(2)
    clock[0] = 60.0
    assert timed.due(3)
    timed.written()
    clock[0] = 119.0
    assert not timed.due(4) and timed.due(51) and timed.due(100)
