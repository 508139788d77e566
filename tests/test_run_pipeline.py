"""``foamfx run``: the whole pipeline from one scene file, stage subsets, resume after kill -9,
the scene's ``[export]`` / ``[render]`` sections and the options that override them."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.cli.main import main
from exporters.checks import validate_export
from foamfx.solver.manifest import fingerprint
from foamfx.solver.simulate import load_scene

import pyopenvdb as vdb  # noqa: E402 - installed by bootstrap.sh: missing is a failure
from pxr import Sdf, Usd  # noqa: E402

from helpers import ROOT, TEST_SCENES

SCENE = TEST_SCENES / "run_pipeline.toml"
SHORT = 9  # frames of the scene's `short` preset
#: The test scene's [render] background (0.1, 0.2, 0.3) as 8-bit pixels (x 255, rounded half up).
BACKGROUND_PIXEL = [26, 51, 77]


def run(*args):
    return main(["run", *map(str, args)])


def scene_variant(folder, name, export=None, render=None):
    """A copy of the test scene with its trailing [export] / [render] tables replaced by these TOML texts."""
    base = SCENE.read_text().split("# [export] and [render] stay last")[0]
    path = Path(folder) / name
    path.write_text(base + (f"[export]\n{export}\n" if export is not None else "")
                    + (f"[render]\n{render}\n" if render is not None else ""))
    return path


def png(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def mtimes(folder, pattern="**/*"):
    return {p.relative_to(folder): p.stat().st_mtime_ns for p in sorted(Path(folder).glob(pattern)) if p.is_file()}


def frame_files(folder):
    """Every frame file the job writes (not manifests or run.json)."""
    out = {}
    for pattern in ("water/frame_*.npz", "foam/frame_*.npz", "usd/frames/*.usdc", "vdb/*.vdb", "ply/*.ply",
                    "render/frame_*.png"):
        out.update(mtimes(folder, pattern))
    return out


def cache_arrays(folder):
    c = cache_io.open(folder)
    return {(f, name): np.asarray(c[f][name]) for f in c.frames for name in c.attributes}


def usd_values(out):
    """{(layer, prim, attribute, time): value} of every frame layer and of the root stage at every frame."""
    values = {}
    layers = sorted((out / "usd" / "frames").glob("*.usdc")) + [out / "usd" / "foamfx.usda"]
    for layer in layers:
        stage = Usd.Stage.Open(str(layer))
        times = range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1)
        for prim in stage.Traverse():
            for attr in prim.GetAttributes():
                for t in times:
                    value = attr.Get(t)
                    if isinstance(value, Sdf.AssetPath):
                        value = value.path  # the authored, relative path: the resolved one names the folder
                    elif value is not None and not isinstance(value, (str, int, float, bool)):
                        value = np.asarray(value)
                    values[(layer.name, str(prim.GetPath()), attr.GetName(), t)] = value
    return values


def vdb_grids(out):
    """{(file, grid): (metadata, active voxel count, dense values)} of every VDB file."""
    grids = {}
    for path in sorted((out / "vdb").glob("*.vdb")):
        found, meta = vdb.readAll(str(path))
        grids[(path.name, "")] = meta
        for g in found:
            lo, hi = g.evalActiveVoxelBoundingBox()
            shape = tuple(max(0, int(b - a + 1)) for a, b in zip(lo, hi))  # (lo > hi: an empty grid)
            dense = np.zeros(shape + ((3,) if g.valueTypeName == "vec3s" else ()), np.float32)
            if g.activeVoxelCount():
                g.copyToArray(dense, ijk=lo)
            grids[(path.name, g.name)] = (g.metadata, g.activeVoxelCount(), g.transform.voxelSize(), dense)
    return grids


def assert_equal_trees(a, b):
    for key in a.keys() | b.keys():
        assert key in a and key in b, key
        va, vb = a[key], b[key]
        if isinstance(va, tuple):
            assert va[:3] == vb[:3], key
            np.testing.assert_array_equal(va[3], vb[3], err_msg=str(key))
        elif isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=str(key))
        else:
            assert va == vb, key


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """The short preset run once through every stage."""
    out = tmp_path_factory.mktemp("run") / "shot"
    assert run(SCENE, "--preset", "short", "--out", out, "--quiet") == 0
    return out


def test_one_command_writes_caches_usd_vdb_and_previews_with_the_scene_settings(shot):
    water, foam = cache_io.open(shot / "water"), cache_io.open(shot / "foam")
    assert water.frames == foam.frames == list(range(1, SHORT + 1))
    assert len(foam[SHORT]["id"]) > 100  # the dam break makes foam
    assert foam.manifest["water"]["manifest_fingerprint"] == water.manifest["fingerprint"]
    # [export]: usd, vdb and ply at a 4 cm voxel size, no vtu
    assert validate_export(shot) == []
    assert len(list((shot / "usd" / "frames").glob("*.usdc"))) == SHORT
    for path in sorted((shot / "vdb").glob("*.vdb")):
        grids, _ = vdb.readAll(str(path))
        assert {g.name for g in grids} >= {"density", "foam_density"}
        assert all(np.allclose(g.transform.voxelSize(), 0.04) for g in grids)
    assert sorted(p.name for p in (shot / "ply").glob("*.ply"))[:2] == ["foam.0001.ply", "foam.0002.ply"]
    assert len(list((shot / "ply").glob("*.ply"))) == 2 * SHORT and not (shot / "vtu").exists()
    # [render]: 96 x 72 on the background (0.1, 0.2, 0.3), an MP4 at 10 fps
    images = [png(shot / "render" / f"frame_{f:06d}.png") for f in range(1, SHORT + 1)]
    assert all(img.shape == (72, 96, 3) for img in images)
    assert images[-1][0, 0].tolist() == BACKGROUND_PIXEL
    assert (images[-1] != BACKGROUND_PIXEL).any(axis=2).sum() > 100  # water and foam were drawn
    import imageio.v2 as imageio

    with imageio.get_reader(shot / "render" / "preview.mp4") as reader:
        assert reader.get_meta_data()["fps"] == 10.0
    assert png(shot / "render" / "contact_sheet.png").shape[2] == 3


def test_a_finished_job_run_again_rewrites_no_frame_and_lists_its_outputs(shot, capsys):
    before = frame_files(shot)
    assert run(SCENE, "--preset", "short", "--out", shot) == 0
    assert frame_files(shot) == before
    err = capsys.readouterr().err
    headers = [line for line in err.splitlines() if line.startswith("[")]
    assert headers == [f"[1/4] sim: frames 1-{SHORT}", f"[2/4] foam: frames 1-{SHORT}",
                       f"[3/4] export: frames 1-{SHORT}", f"[4/4] render: frames 1-{SHORT}"]
    summary = err[err.index("foamfx run:"):]
    for label, path in [("water cache", shot / "water"), ("foam cache", shot / "foam"),
                        ("USD root", shot / "usd" / "foamfx.usda"), ("VDB folder", shot / "vdb"),
                        ("PNG folder", shot / "render"), ("MP4", shot / "render" / "preview.mp4")]:
        assert f"{label:<12} {path}" in summary


def test_export_and_render_settings_change_no_water(shot, tmp_path):
    base = load_scene(SCENE, "short")
    changed = scene_variant(tmp_path, "changed.toml", export='formats = ["vdb"]\nvoxel_size = 0.08',
                            render="size = [64, 48]")
    assert fingerprint(load_scene(changed, "short")) == fingerprint(base)
    copy = tmp_path / "shot"
    shutil.copytree(shot, copy)
    caches = {**mtimes(copy, "water/frame_*"), **mtimes(copy, "foam/frame_*")}
    assert run(changed, "--preset", "short", "--out", copy, "--quiet") == 0
    assert {**mtimes(copy, "water/frame_*"), **mtimes(copy, "foam/frame_*")} == caches  # nothing re-simulated
    # the old exports and previews are replaced, none survives from the other settings
    assert png(copy / "render" / "frame_000001.png").shape == (48, 64, 3)
    assert not list(copy.glob("usd/frames/*")) and not (copy / "ply").exists()  # (the root: the VDBs)
    for path in (copy / "vdb").glob("*.vdb"):
        assert all(np.allclose(g.transform.voxelSize(), 0.08) for g in vdb.readAll(str(path))[0])


def test_command_line_options_of_export_and_render_override_the_scene(shot, tmp_path):
    # render: the shot's recorded [render] unless an option says otherwise
    assert main(["render", str(shot), "--out", str(tmp_path / "scene"), "--frames", "3", "--quiet"]) == 0
    img = png(tmp_path / "scene" / "frame_000003.png")
    assert img.shape == (72, 96, 3) and img[0, 0].tolist() == BACKGROUND_PIXEL
    assert (tmp_path / "scene" / "preview.mp4").exists()
    assert main(["render", str(shot), "--out", str(tmp_path / "cli"), "--frames", "3", "--size", "40x30",
                 "--background", "1,1,1", "--no-video", "--quiet"]) == 0
    img = png(tmp_path / "cli" / "frame_000003.png")
    assert img.shape == (30, 40, 3) and img[0, 0].tolist() == [255, 255, 255]
    assert not (tmp_path / "cli" / "preview.mp4").exists()
    # export: no format option -> the scene's usd, vdb, ply at 4 cm; options replace them
    for name in ("scene", "cli"):
        for kind in ("water", "foam"):
            shutil.copytree(shot / kind, tmp_path / f"x_{name}" / kind)
    assert main(["export", str(tmp_path / "x_scene"), "--frames", "2", "--quiet"]) == 0
    assert {p.name for p in (tmp_path / "x_scene").iterdir()} == {"water", "foam", "usd", "vdb", "ply"}
    assert main(["export", str(tmp_path / "x_cli"), "--frames", "2", "--vdb", "--vtu", "--voxel-size", "0.1",
                 "--quiet"]) == 0
    assert {p.name for p in (tmp_path / "x_cli").iterdir()} == {"water", "foam", "usd", "vdb", "vtu"}
    assert not list((tmp_path / "x_cli").glob("usd/frames/*")) and (tmp_path / "x_scene" / "usd" / "frames").is_dir()
    grids, _ = vdb.readAll(str(tmp_path / "x_cli" / "vdb" / "foamfx.0002.vdb"))
    assert all(np.allclose(g.transform.voxelSize(), 0.1) for g in grids)


def test_stage_subsets_run_only_those_and_force_redoes_only_those(tmp_path):
    out = tmp_path / "job"
    frames = ["--frames", "1:4", "--quiet"]
    assert run(SCENE, "--out", out, "--stages", "sim", *frames) == 0
    assert {p.name for p in out.iterdir()} == {"water"} and cache_io.open(out / "water").frames == [1, 2, 3, 4]
    assert run(SCENE, "--out", out, "--stages", "foam,export", *frames) == 0
    assert {p.name for p in out.iterdir()} == {"water", "foam", "usd", "vdb", "ply", "run.json"}
    assert run(SCENE, "--out", out, "--stages", "render", *frames) == 0
    assert len(list((out / "render").glob("frame_*.png"))) == 4
    water, foam = mtimes(out, "water/frame_*"), mtimes(out, "foam/frame_*")
    exported = mtimes(out, "usd/frames/*")
    foam_before = cache_arrays(out / "foam")
    assert run(SCENE, "--out", out, "--stages", "foam", "--force", *frames) == 0
    assert mtimes(out, "water/frame_*") == water
    new = mtimes(out, "foam/frame_*")
    assert new.keys() == foam.keys() and all(new[k] != foam[k] for k in new)  # redone ...
    assert_equal_trees(cache_arrays(out / "foam"), foam_before)  # ... to the same foam
    assert run(SCENE, "--out", out, "--stages", "export", *frames) == 0
    assert mtimes(out, "usd/frames/*") == exported  # same foam: the exports stand
    # a foam cache that stops short of the frames is no input for the export: it would lack the foam
    assert run(SCENE, "--out", out, "--stages", "sim", "--frames", "1:6", "--quiet") == 0
    assert run(SCENE, "--out", out, "--stages", "export,render", "--frames", "1:6", "--quiet") == 2
    assert run(SCENE, "--out", out, "--stages", "foam,export", "--frames", "1:6", "--quiet") == 0
    assert cache_io.open(out / "foam").frames == list(range(1, 7))


def test_export_and_render_on_two_local_workers_equal_the_serial_job(shot, tmp_path):
    """``foamfx run --workers 2``: the frames of export and render run as Dask tasks (foamfx.farm),
    the simulation and foam pass in this process; the files equal the serial job's."""
    out = tmp_path / "farm"
    shutil.copytree(shot / "water", out / "water")
    shutil.copytree(shot / "foam", out / "foam")
    assert run(SCENE, "--preset", "short", "--out", out, "--stages", "export,render", "--workers", "2",
               "--quiet") == 0
    assert_equal_trees(usd_values(out), usd_values(shot))
    assert_equal_trees(vdb_grids(out), vdb_grids(shot))
    pngs = sorted(p.name for p in (shot / "render").glob("frame_*.png"))
    assert pngs and pngs == sorted(p.name for p in (out / "render").glob("frame_*.png"))
    for name in pngs:  # same pixels (the PNGs' settings stamp names their own folder)
        np.testing.assert_array_equal(png(out / "render" / name), png(shot / "render" / name), err_msg=name)


@pytest.mark.parametrize("stages, expected", [
    ("sim,bogus", "'bogus': unknown stage"),
    ("foam,sim", "in the order sim,foam,export,render"),
    ("export,export", "each once"),
    ("", "name one or more"),
    ("sim,,foam", "name one or more"),
])
def test_bad_stages_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, stages, expected):
    assert run(SCENE, "--out", tmp_path / "job", "--stages", stages) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--stages" in err and expected in err
    assert not (tmp_path / "job").exists()


def test_foam_without_a_water_cache_exits_2(shot, tmp_path, capsys):
    assert run(SCENE, "--out", tmp_path / "job", "--stages", "foam,export") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{tmp_path / 'job' / 'water'}: no water cache" in err
    assert not (tmp_path / "job").exists()
    # a water cache that ends before the frames asked for is no water for them either
    assert run(SCENE, "--out", shot, "--stages", "foam", "--frames", f"1:{SHORT + 3}", "--quiet") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"lacks frame {SHORT + 1} of 1-{SHORT + 3}" in err


@pytest.mark.parametrize("export, render, key", [
    (None, "alpha = 0.0", "render.alpha"),
    (None, "size = [1280]", "render.size"),
    (None, 'size = "1280x720"', "render.size"),
    (None, 'footprint = "round"', "render.footprint"),
    (None, "background = [0.0, 0.0, 2.0]", "render.background.2"),
    (None, "range = [1.0, 0.5]", "render.range"),
    (None, "shadows = true", "render.shadows: unknown key"),
    ('formats = ["usd", "obj"]', None, "export.formats.1"),
    ("formats = []", None, "export.formats"),
    ('formats = ["vdb", "vdb"]', None, "export.formats"),
    ("voxel_size = -0.1", None, "export.voxel_size"),
    ("half = true", None, "export.half: unknown key"),
])
def test_bad_export_or_render_values_exit_2_naming_file_and_key(tmp_path, capsys, export, render, key):
    scene = scene_variant(tmp_path, "bad.toml", export, render)
    assert run(scene, "--out", tmp_path / "job") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"foamfx: error: {scene}: {key}")
    assert not (tmp_path / "job").exists()


def _kill_when(out, pattern, count, timeout=300):
    """Start ``foamfx run`` of the whole scene into ``out``; SIGKILL it once ``count`` files match."""
    env = {**os.environ, "NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1")}
    proc = subprocess.Popen([sys.executable, "-m", "foamfx", "run", str(SCENE), "--out", str(out), "--quiet"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + timeout
    while len(list(out.glob(pattern))) < count:
        if proc.poll() is not None:
            raise AssertionError(f"foamfx run ended (status {proc.returncode}) before it could be killed: "
                                 f"{proc.stderr.read().decode()}")
        assert time.monotonic() < deadline, "foamfx run made no progress"
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()


@pytest.mark.slow
def test_killed_in_the_sim_and_in_the_foam_pass_resumes_to_the_uninterrupted_result(tmp_path):
    frames = load_scene(SCENE).model.scene.frames[1]
    reference = tmp_path / "reference"
    assert run(SCENE, "--out", reference, "--quiet") == 0
    out = tmp_path / "killed"
    _kill_when(out, "water/frame_*.npz", 4)
    assert 4 <= len(cache_io.open(out / "water").frames) < frames and not (out / "foam").exists()
    _kill_when(out, "foam/frame_*.npz", 3)
    assert cache_io.open(out / "water").frames == list(range(1, frames + 1))  # the sim finished ...
    assert 3 <= len(cache_io.open(out / "foam").frames) < frames  # ... the foam pass did not
    assert not (out / "usd").exists()
    assert run(SCENE, "--out", out, "--quiet") == 0
    for kind in ("water", "foam"):
        assert_equal_trees(cache_arrays(out / kind), cache_arrays(reference / kind))
    usd, grids = usd_values(reference), vdb_grids(reference)
    assert sum(isinstance(v, np.ndarray) and v.size > 1000 for v in usd.values()) > 4 * frames  # real arrays
    assert sum(isinstance(v, tuple) and v[1] > 100 for v in grids.values()) > 4 * frames  # real grids
    assert_equal_trees(usd_values(out), usd)
    assert_equal_trees(vdb_grids(out), grids)
    for f in range(1, frames + 1):
        np.testing.assert_array_equal(png(out / "render" / f"frame_{f:06d}.png"),
                                      png(reference / "render" / f"frame_{f:06d}.png"))
