"""Validation at the door (issue 14): every bad scene value is one line naming the file and the key.

One test per cause of the issue's "Tracebacks", "Exit 0 on bad input" and
"Messages without file and key" lists, run through the real command line in
this process (``foamfx.cli.main``). The cases that fail before the solver
starts cost milliseconds; the few that need seeding run a 8-cell scene.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from foamfx.io import cache
from foamfx.cli.main import main
from helpers import ROOT

BASE = """\
[scene]
name = "door"
frames = [1, 2]
fps = 24.0
seed = 0

[domain]
origin = [0.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
resolution = 8

[solver]
cfl = 5.0
gravity = [0.0, -9.81, 0.0]

[solver.pressure]
tolerance = 1e-6

[angular]
enabled = false

[[fluids]]
volume = { shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0] }
velocity = [0.0, 0.0, 0.0]

[[cameras]]
name = "main"
position = [0.5, 0.6, 2.5]
look_at = [0.5, 0.3, 0.5]
"""


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def edit(old, new, text=BASE):
    assert old in text, old
    return text.replace(old, new, 1)


def run_cli(capsys, *args):
    """(exit status, stderr lines) of ``foamfx ARGS`` run in this process."""
    try:
        status = main([str(a) for a in args])
    except SystemExit as e:  # argparse's usage errors
        status = e.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, err.strip().splitlines()


def assert_refused(capsys, scene, key, *args, command="sim", status=2):
    out = scene.parent / "out"
    code, lines = run_cli(capsys, command, scene, "--out", out, "--quiet", *args)
    assert code == status, lines
    assert len(lines) == 1, lines
    assert str(scene) in lines[0] and key in lines[0], lines[0]
    return lines[0]


# -- values that used to pass the door and crash later (a traceback, exit 1) ----------------------

@pytest.mark.parametrize("old, new, key", [
    ("fps = 24.0", "fps = inf", "scene.fps"),                                      # inf reaching int()
    ("cfl = 5.0", "cfl = inf", "solver.cfl"),
    ("gravity = [0.0, -9.81, 0.0]", "gravity = [0.0, nan, 0.0]", "solver.gravity.1"),
    ("[angular]", '[[forces]]\ntype = "uniform"\nacceleration = [-inf, 0.0, 0.0]\n[angular]',
     "forces.0.acceleration.0"),
    ("size = [1.0, 1.0, 1.0]", "size = [1.0, inf, 1.0]", "domain.size.1"),
    ("seed = 0", "seed = -1", "scene.seed"),                                       # negative RNG seed
    ("cfl = 5.0", "cfl = 1e9", "solver.cfl"),                                      # absurd ranges
    ("tolerance = 1e-6", "tolerance = 1e-300", "solver.pressure.tolerance"),
    ("size = [1.0, 1.0, 1.0]", "size = [1e300, 1e300, 1e300]", "domain.size.0"),
    ("[angular]", '[[colliders]]\nsolid = { shape = "mesh", file = "m.obj", translate = [1e30, 0.0, 0.0] }'
                  "\n[angular]", "colliders.0.solid.translate.0"),
    ("[angular]", '[[colliders]]\nsolid = { shape = "mesh", file = "m.obj", scale = 1e6 }\n[angular]',
     "colliders.0.solid.scale"),
])
def test_out_of_range_and_non_finite_values_name_the_key(tmp_path, capsys, old, new, key):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    assert_refused(capsys, write(tmp_path, edit(old, new)), key)


def test_preset_that_is_not_a_table(tmp_path, capsys):
    scene = write(tmp_path, BASE + "\n[presets]\ntiny = 5\n")
    assert "must be a table" in assert_refused(capsys, scene, "presets.tiny")
    assert "must be a table" in assert_refused(capsys, scene, "presets.tiny", "--preset", "tiny")


def test_deeply_nested_toml(tmp_path, capsys):
    depth = 5000
    scene = write(tmp_path, BASE + "deep = " + "[" * depth + "]" * depth + "\n")
    assert "nested too deeply" in assert_refused(capsys, scene, "")


def test_symlink_loop_as_scene(tmp_path, capsys):
    loop = tmp_path / "loop.toml"
    os.symlink(loop, loop)
    assert "cannot open" in assert_refused(capsys, loop, "")


def test_fifo_as_scene_does_not_block(tmp_path):
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    result = subprocess.run([sys.executable, "-m", "foamfx", "sim", str(fifo), "--out", str(tmp_path / "o")],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "not a regular file" in result.stderr, result.stderr


# -- bad input that used to exit 0 ---------------------------------------------------------------

def test_base_value_that_a_preset_overrides_is_still_validated(tmp_path, capsys):
    domain = BASE[BASE.index("[domain]"):BASE.index("[solver]")]
    text = "domain = 5\n" + BASE.replace(domain, "") + "\n[presets.tiny]\ndomain = { resolution = 8 }\n"
    line = assert_refused(capsys, write(tmp_path, text), "domain", "--preset", "tiny")
    assert "[preset tiny]" not in line  # the base file is wrong, whichever preset runs


@pytest.mark.parametrize("old, new, key", [
    ("origin = [0.0, 0.0, 0.0]", "origin = [nan, 0.0, 0.0]", "domain.origin.0"),
    ("position = [0.5, 0.6, 2.5]", "position = [0.5, nan, 2.5]", "cameras.0.position.1"),
    ("velocity = [0.0, 0.0, 0.0]", "velocity = [nan, 0.0, 0.0]", "fluids.0.velocity.0"),  # not a cache file
    ("[angular]", '[[emitters]]\nvolume = { shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.2 }\n'
                  "frames = [5, 1]\n[angular]", "emitters.0.frames"),
    ("frames = [1, 2]", "frames = [-1, 2]", "scene.frames.0"),                     # outside 0..999999
    ("frames = [1, 2]", "frames = [1, 1000000]", "scene.frames.1"),
])
def test_bad_values_that_used_to_run(tmp_path, capsys, old, new, key):
    assert_refused(capsys, write(tmp_path, edit(old, new)), key)


@pytest.mark.parametrize("args, needle", [
    (["--frames", ""], "--frames: empty"),
    (["--frames="], "--frames: empty"),
    (["--out", ""], "--out: empty"),
    (["--frames=-3:2"], "outside 0..999999"),
    (["--frames", "1:1000000"], "outside 0..999999"),
])
@pytest.mark.parametrize("command", ["sim", "foam", "run"])
def test_empty_and_out_of_range_options(tmp_path, capsys, command, args, needle):
    scene = write(tmp_path, BASE)
    out = [] if "--out" in args else ["--out", tmp_path / "out"]
    water = ["--water", tmp_path / "out" / "water"] if command == "foam" else []
    code, lines = run_cli(capsys, command, scene, *water, *out, *args, "--quiet")
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "out").exists() and sorted(os.listdir(tmp_path)) == ["scene.toml"]


# -- geometry and motion checks name the whole key ------------------------------------------------

@pytest.mark.parametrize("old, new, key", [
    ('shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0]',
     'shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.0, 1.0]', "fluids.0.volume.size.1"),
    ('shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0]',
     'shape = "cylinder", center = [0.5, 0.25, 0.5], radius = 0.2, height = 0.3, axis = [0.0, 0.0, 0.0]',
     "fluids.0.volume.axis"),
    ('shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0]',
     'shape = "sphere", center = [0.5, 0.25, 0.5], radius = -0.2', "fluids.0.volume.radius"),
    ("[angular]", '[[colliders]]\nsolid = { shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.1 }\n'
                  "motion = { start_time = 2.0, end_time = 1.0 }\n[angular]", "colliders.0.motion.end_time"),
    ("[angular]", '[[forces]]\ntype = "tornado"\ncenter = [0.5, 0.5, 0.5]\nradius = 0.1\naxis = [0.0, 0.0, 0.0]'
                  "\n[angular]", "forces.0.axis"),
    ("look_at = [0.5, 0.3, 0.5]", "look_at = [0.5, 0.6, 2.5]", "cameras.0.look_at"),
    ("look_at = [0.5, 0.3, 0.5]", "look_at = [0.5, 3.0, 2.5]", "cameras.0.up"),
])
def test_geometry_messages_name_the_dotted_key(tmp_path, capsys, old, new, key):
    line = assert_refused(capsys, write(tmp_path, edit(old, new)), key)
    assert "box." not in line and "sphere." not in line and "cylinder." not in line


def test_solver_geometry_objects_name_the_key_they_are_given():
    from foamfx.core.errors import SceneError
    from foamfx.world.colliders import Box, Cylinder, Motion

    with pytest.raises(SceneError, match=r"^fluids\.0\.volume\.size: must be positive"):
        Box([0, 0, 0], [1, 0, 1], key="fluids.0.volume")
    with pytest.raises(SceneError, match=r"^emitters\.1\.volume\.axis: must not be zero"):
        Cylinder([0, 0, 0], 1.0, 1.0, [0, 0, 0], key="emitters.1.volume")
    with pytest.raises(SceneError, match=r"^colliders\.2\.motion\.end_time"):
        Motion(start_time=2.0, end_time=1.0, key="colliders.2.motion")


# -- impossible scenes are errors, dubious ones warnings ------------------------------------------

def test_no_water_and_no_emitter(tmp_path, capsys):
    text = BASE.split("[[fluids]]")[0] + BASE.split("velocity = [0.0, 0.0, 0.0]\n")[1]
    assert "no water to simulate" in assert_refused(capsys, write(tmp_path, text), "fluids")
    late = text + ('[[emitters]]\nvolume = { shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.2 }\n'
                   "frames = [10, 20]\n")  # active only after the scene's last frame
    assert "no emitter is active" in assert_refused(capsys, write(tmp_path, late), "fluids")
    assert not (tmp_path / "out" / "water" / cache.MANIFEST).exists()


@pytest.mark.parametrize("volume, key, needle", [
    ('{ shape = "box", center = [5.0, 5.0, 5.0], size = [0.5, 0.5, 0.5] }', "fluids.0.volume", "outside"),
    ('{ shape = "sphere", center = [0.5, 0.5, 0.5], radius = 1e-4 }', "fluids.0.volume", "thinner"),
    ('{ shape = "sphere", center = [0.5, 0.3, 0.5], radius = 0.15 }', "fluids.0.volume", "inside the colliders"),
])
def test_water_that_cannot_be_seeded(tmp_path, capsys, volume, key, needle):
    text = edit('{ shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0] }', volume)
    text = edit("[angular]", '[[colliders]]\nsolid = { shape = "box", center = [0.5, 0.3, 0.5], '
                             "size = [0.6, 0.6, 0.6] }\n[angular]", text)
    assert needle in assert_refused(capsys, write(tmp_path, text), key)


def test_emitter_outside_the_domain(tmp_path, capsys):
    text = edit("[angular]", '[[emitters]]\nvolume = { shape = "sphere", center = [3.0, 0.5, 0.5], '
                             "radius = 0.2 }\n[angular]")
    assert "covers no cell centre" in assert_refused(capsys, write(tmp_path, text), "emitters.0.volume")


def test_failed_seeding_leaves_nothing_that_blocks_the_corrected_rerun(tmp_path, capsys):
    bad = edit("center = [0.5, 0.25, 0.5]", "center = [5.0, 5.0, 5.0]")
    scene = write(tmp_path, bad)
    assert_refused(capsys, scene, "fluids.0.volume")
    assert not (tmp_path / "out" / "water" / cache.MANIFEST).exists()
    scene.write_text(BASE)
    code, lines = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert code == 0, lines
    water = cache.open(tmp_path / "out" / "water")
    assert list(water.frames) == [1, 2] and len(water[1]["id"]) > 0


def test_a_manifest_without_frames_does_not_block_another_scene(tmp_path, capsys):
    """A run killed before its first frame (an older foamfx wrote the manifest first)."""
    scene = write(tmp_path, BASE)
    code, _ = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert code == 0
    for f in (tmp_path / "out" / "water").glob("frame_*.npz"):
        f.unlink()
    scene.write_text(edit("seed = 0", "seed = 3"))
    code, lines = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert code == 0, lines
    assert cache.open(tmp_path / "out" / "water").manifest["seed"] == 3


def test_speeds_far_beyond_cfl_reach_warn(tmp_path, capsys):
    scene = write(tmp_path, edit("fps = 24.0", "fps = 1e-9"))
    code, lines = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet", "--frames", "1:1")
    assert code == 0, lines
    assert len(lines) == 1 and "warning" in lines[0] and "scene.fps" in lines[0] and str(scene) in lines[0]
    # an ordinary scene does not warn
    from foamfx.solver.preflight import speed_warnings
    from foamfx.scene.model import load

    assert speed_warnings(load(write(tmp_path, BASE, "ok.toml"))) == []
    for shipped in sorted((ROOT / "houdini_style_scenes").glob("*.toml")):
        s = load(shipped)
        for preset in (None, *s.presets):
            assert speed_warnings(load(shipped, preset)) == [], (shipped.name, preset)


def test_every_shipped_scene_passes_the_door():
    from foamfx.scene.model import load

    scenes = sorted((ROOT / "houdini_style_scenes").glob("*.toml")) + sorted((ROOT / "tests" / "scenes").glob("*.toml"))
    assert len(scenes) >= 8
    for path in scenes:
        assert np.isfinite(load(path).model.scene.fps)


def test_a_mesh_too_large_for_its_sdf_grid_names_the_scene_and_key(tmp_path, capsys):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    text = edit("[angular]", '[[colliders]]\nsolid = { shape = "mesh", file = "m.obj", scale = 1e4 }\n[angular]')
    line = assert_refused(capsys, write(tmp_path, text), "colliders.0.solid")
    assert "m.obj" in line and "SDF grid" in line
