"""Outputs that cannot be written and checkpoints that cannot be resumed: one line, exit 2, file named."""

import json
import zipfile

import numpy as np
import pytest

from foamfx.io.checkpoints import path_for
from foamfx.cli.main import main
from helpers import SCENES, assert_one_line

DAM = SCENES / "dam_break.toml"


def run(capsys, *args):
    status = main([str(a) for a in args])
    return status, capsys.readouterr().err


def test_out_below_a_file_and_a_file_where_the_cache_folder_goes(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert_one_line(*run(capsys, "sim", DAM, "--preset", "tiny", "--out", blocker / "out", "--quiet"),
                    str(blocker / "out"), "a parent is a file")
    assert_one_line(*run(capsys, "sim", DAM, "--preset", "tiny", "--out", blocker, "--quiet"),
                    str(blocker), "not a directory")
    out = tmp_path / "out"
    out.mkdir()
    (out / "water").write_text("a file where the cache goes")
    assert_one_line(*run(capsys, "sim", DAM, "--preset", "tiny", "--out", out, "--quiet"), str(out / "water"))
    assert blocker.read_text() == "not a folder" and (out / "water").read_text() == "a file where the cache goes"


def test_export_and_render_into_a_file(water_cache, capsys, tmp_path):
    out, _ = water_cache
    (out / "vdb").write_text("in the way")
    assert_one_line(*run(capsys, "export", out, "--vdb", "--quiet"), str(out / "vdb"))
    (out / "usd").write_text("in the way")
    assert_one_line(*run(capsys, "export", out, "--usd", "--quiet"), str(out / "usd"))
    target = tmp_path / "render.png"
    target.write_text("in the way")
    assert_one_line(*run(capsys, "render", out, "--out", target, "--quiet"), str(target), "not a directory")


def test_manifest_that_is_a_folder_cannot_be_written(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "water" / "manifest.json").mkdir(parents=True)
    assert_one_line(*run(capsys, "sim", DAM, "--preset", "tiny", "--frames", "1:2", "--out", out, "--quiet"),
                    "manifest.json")


@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory):
    """A 3-frame water cache whose last frame is checkpointed (so 1:4 resumes from frame 3)."""
    out = tmp_path_factory.mktemp("ckpt") / "out"
    assert main(["sim", str(DAM), "--preset", "tiny", "--frames", "1:3", "--out", str(out), "--quiet"]) == 0
    return out


def rewrite(path, change):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    with zipfile.ZipFile(path, "w") as z:
        for k, v in arrays.items():
            with z.open(f"{k}.npy", "w") as f:
                np.lib.format.write_array(f, v)


def _bad_rng(arrays):
    meta = json.loads(str(arrays["meta"]))
    meta["rng"] = {"bit_generator": "PCG64", "state": "not a state"}
    arrays["meta"] = np.array(json.dumps(meta))


def _bad_shape(arrays):
    arrays["particles_x"] = arrays["particles_x"][:, :2].copy()


def _short_rows(arrays):
    arrays["particles_L"] = arrays["particles_L"][:-1].copy()


@pytest.mark.parametrize("change, needle", [(_bad_rng, "rng"), (_bad_shape, "x: shape"),
                                            (_short_rows, "L: ")])
def test_a_damaged_checkpoint_is_refused_in_one_line(checkpointed, tmp_path, capsys, change, needle):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(checkpointed, out)
    path = path_for(out / "water", 3)
    rewrite(path, change)
    status, err = run(capsys, "sim", DAM, "--preset", "tiny", "--frames", "1:4", "--out", out, "--quiet")
    assert_one_line(status, err, str(path), needle, "--force")
    assert not (out / "water" / "frame_000004.npz").exists()


def test_a_run_that_failed_before_its_first_frame_does_not_block_the_corrected_one(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sim", str(DAM), "--preset", "tiny", "--frames", "1:2", "--out", str(out), "--quiet"]) == 0
    for frame in (out / "water").glob("frame_*.npz"):  # as if seeding had failed after the manifest
        frame.unlink()
    for state in (out / "water" / "checkpoints").glob("*.npz"):
        state.unlink()
    other = SCENES / "water_box_rest.toml"
    assert main(["sim", str(other), "--preset", "tiny", "--frames", "1:2", "--out", str(out), "--quiet"]) == 0
    manifest = json.loads((out / "water" / "manifest.json").read_text())
    assert manifest["scene"]["path"] == str(other.resolve())
    assert sorted(p.name for p in (out / "water").glob("frame_*.npz")) == ["frame_000001.npz", "frame_000002.npz"]
    # a cache with frames of another scene is still refused
    status, err = run(capsys, "sim", DAM, "--preset", "tiny", "--frames", "1:2", "--out", out, "--quiet")
    assert_one_line(status, err, "--force")


def test_scene_paths_that_are_no_files_and_presets_that_are_no_tables(tmp_path, capsys):
    import os

    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)  # reading it would block forever
    assert_one_line(*run(capsys, "sim", fifo, "--out", tmp_path / "a", "--quiet"), str(fifo), "not a regular file")
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    assert_one_line(*run(capsys, "sim", loop, "--out", tmp_path / "b", "--quiet"), str(loop))
    nested = tmp_path / "nested.toml"
    nested.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert_one_line(*run(capsys, "sim", nested, "--out", tmp_path / "c", "--quiet"), str(nested), "TOML")
    preset = tmp_path / "preset.toml"
    assert "[presets.tiny]" in DAM.read_text()
    preset.write_text(DAM.read_text().replace("[presets.tiny]", "[presets]\nfive = 5\n\n[presets.tiny]", 1))
    assert_one_line(*run(capsys, "sim", preset, "--preset", "five", "--out", tmp_path / "d", "--quiet"),
                    str(preset), "presets.five")
    assert not any((tmp_path / name).exists() for name in "abcd")  # refused runs leave no output folder
