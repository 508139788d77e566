"""``foamfx foam``: the foam cache, its manifest, determinism, resume after kill -9, refusals, bad input."""

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.cli.main import main
from foamfx.foam.foam_pass import frame_digest

from foam_helpers import births_per_frame, foam_pass, shot_water
from helpers import ROOT

RUN_OUT = {"domain.resolution": "24", "scene.frames": "[1, 9]"}


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """(scene, water cache folder) of the 24^3 dam break's run-out, 9 frames."""
    return shot_water(tmp_path_factory, "dam_break.toml", "run_out", run_out=RUN_OUT)


def tree_digest(folder):
    """{relative path: sha256} of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def frames_of(foam):
    return {f: {k: np.asarray(foam[f][k]) for k in foam.attributes} for f in foam.frames}


def assert_same_frames(a, b):
    assert a.keys() == b.keys()
    for f in a:
        for k in a[f]:
            np.testing.assert_array_equal(a[f][k], b[f][k], err_msg=f"frame {f} {k}")


def run_cli(capsys, *args):
    code = main(["foam", *map(str, args)])
    return code, capsys.readouterr().err


def test_foam_pass_writes_a_foam_cache_and_leaves_the_water_alone(shot, tmp_path, capsys):
    scene, water_dir = shot
    before = tree_digest(water_dir)
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "a", "--quiet")
    assert code == 0 and err == ""
    assert tree_digest(water_dir) == before  # byte-identical: the water cache is only read
    foam = cache_io.open(tmp_path / "a" / "foam")
    water = cache_io.open(water_dir)
    m = foam.manifest
    assert m["kind"] == "foam" and foam.frames == water.frames
    assert m["fps"] == water.fps and m["dx"] == water.dx and m["domain"] == water.manifest["domain"]
    assert [c["name"] for c in m["cameras"]] == ["main"]
    assert 0 < m["particle_radius"] < water.manifest["particle_radius"]
    assert m["water"]["path"] == str(water_dir.resolve())
    assert m["water"]["manifest_fingerprint"] == water.manifest["fingerprint"]
    assert m["water"]["frames"] == {str(f): frame_digest(water.path(f)) for f in water.frames}
    assert m["parameters"]["birth"]["gamma"] == 4.0 and m["auto"] is None
    assert set(foam.attributes) == set(cache_io.FOAM_ATTRIBUTES)
    last = foam[foam.frames[-1]]
    born = births_per_frame(foam.folder)
    assert len(last["id"]) == sum(born.values()) > 1000  # no motion / dissolution stages yet
    assert np.array_equal(last["id"], np.arange(len(last["id"])))  # persistent, never reused
    assert set(np.unique(last["birth_criterion"])) <= set(cache_io.BIRTH_CRITERIA.values())
    assert last.meta["counts"]["foam"] == len(last["id"])
    assert last.meta["stages"]["birth"]["born"] == born[foam.frames[-1]]
    # same water, same seed: the same births; another seed: other births
    run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "b", "--quiet")
    assert_same_frames(frames_of(foam), frames_of(cache_io.open(tmp_path / "b" / "foam")))
    run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "c", "--set", "foam.seed=5", "--quiet")
    other = cache_io.open(tmp_path / "c" / "foam")
    assert not np.array_equal(other[other.frames[-1]]["position"][:100], last["position"][:100])


def test_foam_angular_momentum_is_its_inertia_times_omega_from_birth_and_stored_as_a_residual(shot, tmp_path,
                                                                                              capsys):
    scene, water_dir = shot
    run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "a", "--quiet")
    foam = cache_io.open(tmp_path / "a" / "foam")
    inertia = foam.manifest["particle_inertia"]
    assert inertia == cache_io.open(water_dir).manifest["particle_inertia"] > 0  # I_f: the water's own I
    newborn = 0
    for f in foam.frames:
        frame = foam[f]
        omega, L = np.asarray(frame["omega"], dtype=np.float64), np.asarray(frame["angular_momentum"])
        # L = I_f omega, rounded once to float32 from the float64 state: within one float32 ulp
        np.testing.assert_allclose(L, inertia * omega, rtol=2.0 ** -23, atol=0, err_msg=f"frame {f}")
        assert frame.encoding["angular_momentum"]["stored"] == "residual"
        newborn += int((np.asarray(frame["birth_frame"]) == f).sum())
    assert newborn > 1000  # the frames' newest foam is in it


def test_a_killed_pass_resumes_to_the_same_frames(shot, tmp_path):
    scene, water_dir = shot
    reference = frames_of(foam_pass(scene, water_dir, tmp_path / "ref"))
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "foamfx", "foam", str(scene), "--water", str(water_dir), "--out", str(out),
            "--maps", "--quiet"]  # --maps: slower frames, a wider window to kill in
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    target = out / "foam" / cache_io.frame_filename(4)
    deadline = time.monotonic() + 120
    while not target.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = cache_io.open(out / "foam").frames
    assert 4 <= len(done) < len(reference)  # killed mid-pass
    code = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert code.returncode == 0, code.stderr
    assert_same_frames(frames_of(cache_io.open(out / "foam")), reference)
    assert len(list((out / "foam" / "checkpoints").glob("state_*.npz"))) == 2


def test_sparse_checkpoints_and_diagnostics_resume_to_the_same_frames(shot, tmp_path, capsys):
    """[foam] checkpoint_every / diagnostics_every are run settings: a pass checkpointing every third
    frame, cut short after a frame it did not checkpoint, resumes from the checkpoint before and
    writes the frames of an uninterrupted pass; the full diagnostics sit on every third frame and
    the last, the counts on all; the fingerprint is the default pass's, so either resumes the other."""
    scene, water_dir = shot
    reference = foam_pass(scene, water_dir, tmp_path / "ref")
    out = tmp_path / "sparse"
    sparse = ["--set", "foam.checkpoint_every=3", "--set", "foam.diagnostics_every=3", "--quiet"]
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--frames", "1:6", *sparse)[0] == 0
    foam_dir = out / "foam"
    assert sorted(p.name for p in (foam_dir / "checkpoints").iterdir()) == ["state_000004.npz", "state_000006.npz"]
    (foam_dir / "checkpoints" / "state_000006.npz").unlink()  # as if killed before frame 6's checkpoint
    written = cache_io.open(foam_dir)
    assert {f for f in written.frames if "clumping_3d" in written[f].meta["diagnostics"]} == {1, 4, 6}
    table = written.manifest["diagnostics"]
    assert all(table[str(f)]["count"] == written[f].count for f in written.frames)
    assert reference.manifest["fingerprint"] == cache_io.open(foam_dir).manifest["fingerprint"]
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--quiet")[0] == 0  # defaults: resumes
    assert_same_frames(frames_of(cache_io.open(foam_dir)), frames_of(reference))


def test_other_settings_are_refused_unless_forced_and_passes_share_a_water_cache(shot, tmp_path, capsys):
    scene, water_dir = shot
    out = tmp_path / "pass"
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--quiet")[0] == 0
    first = frames_of(cache_io.open(out / "foam"))
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", out, "--gamma", "8", "--quiet")
    assert code == 2 and err.count("\n") == 1 and "other settings" in err and "--force" in err
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--quiet")[0] == 0  # same: resumes
    assert_same_frames(frames_of(cache_io.open(out / "foam")), first)
    n_first = sum(births_per_frame(out / "foam").values())
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--gamma", "8", "--force", "--quiet")[0] == 0
    forced = cache_io.open(out / "foam")
    assert forced.manifest["parameters"]["birth"]["gamma"] == 8.0
    assert 0 < sum(births_per_frame(forced.folder).values()) < n_first  # a higher gamma: a smaller C
    # a second pass of other settings on the same water, in its own folder; the first is intact
    assert run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "other", "--beta", "3", "--quiet")[0] == 0
    a = births_per_frame(out / "foam")
    b = births_per_frame(tmp_path / "other" / "foam")
    assert a.keys() == b.keys()
    # a foam pass in its own folder opens with the water it read
    kinds = [(c.kind, c.folder.resolve()) for c in cache_io.open_shot(tmp_path / "other")]
    assert kinds == [("water", water_dir.resolve()), ("foam", (tmp_path / "other" / "foam").resolve())]


def test_a_changed_water_cache_is_refused(shot, tmp_path, capsys):
    scene, water_dir = shot
    copy = tmp_path / "water"
    copy.mkdir()
    for p in water_dir.iterdir():
        if p.is_file():
            (copy / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "pass"
    assert run_cli(capsys, scene, "--water", copy, "--out", out, "--frames", "1:4", "--quiet")[0] == 0
    # re-simulated frame 3: same particle count, other values
    water = cache_io.open(copy)
    arrays = {k: np.array(water[3][k]) for k in water.attributes}
    arrays["velocity"] = arrays["velocity"] * 1.01
    cache_io.CacheWriter(copy, water.attributes).write_frame(3, arrays, water[3].meta)
    code, err = run_cli(capsys, scene, "--water", copy, "--out", out, "--quiet")
    assert code == 2 and err.count("\n") == 1 and "water.frames.3" in err and "changed" in err


def test_auto_mode_reports_and_records_its_thresholds(shot, tmp_path, capsys):
    scene, water_dir = shot
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "auto", "--auto")
    assert code == 0
    auto = cache_io.open(tmp_path / "auto" / "foam").manifest["auto"]
    assert f"gamma = {auto['gamma']:.4g} m/s^2" in err and f"beta = {auto['beta']:.4g} 1/m" in err
    assert auto["gamma"] >= 1.0 and auto["frames"] == list(range(2, 10))
    assert auto["C_nodes"] < auto["water_nodes"]
    frame = cache_io.open(tmp_path / "auto" / "foam")[9]
    assert frame.meta["stages"]["birth"]["gamma"] == auto["gamma"]
    # a threshold given with --auto is kept, the other one chosen with it
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "half", "--auto", "--gamma", "6")
    half = cache_io.open(tmp_path / "half" / "foam").manifest["auto"]
    assert code == 0 and half["gamma"] == 6.0 and half["gamma_given"] and not half["beta_given"]
    assert "gamma = 6 m/s^2 (given)" in err and half["beta"] != auto["beta"]


def test_maps_are_written_as_png_and_npy(shot, tmp_path, capsys):
    from PIL import Image

    scene, water_dir = shot
    out = tmp_path / "maps"
    assert run_cli(capsys, scene, "--water", water_dir, "--out", out, "--maps", "--frames", "5", "--quiet",
                   "--set", "foam.nodes=[120, 90]")[0] == 0
    folder = out / "foam" / "maps"
    for name in ("Z", "D", "F", "C", "C_star"):
        array = np.load(folder / name / "frame_000005.npy")
        assert array.shape == (90, 120)
        with Image.open(folder / name / "frame_000005.png") as img:
            assert img.size == (120, 90) and img.mode == "RGB"
    Z, D, C, C_star = (np.load(folder / n / "frame_000005.npy") for n in ("Z", "D", "C", "C_star"))
    water = np.isfinite(Z)
    assert 0.05 < water.mean() < 0.9 and np.all(np.isnan(D[~water]))
    assert np.array_equal(C, water & (np.nan_to_num(D) > 4.0)) and np.all(C[C_star])
    assert np.all((Z[water] > 1.0) & (Z[water] < 4.0))  # metres from the camera


def test_a_black_mask_births_nothing(shot, tmp_path, capsys):
    from PIL import Image

    scene, water_dir = shot
    Image.new("L", (64, 48), 0).save(tmp_path / "black.png")
    assert run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "m", "--mask", tmp_path / "black.png",
                   "--quiet")[0] == 0
    assert sum(births_per_frame(tmp_path / "m" / "foam").values()) == 0
    m = cache_io.open(tmp_path / "m" / "foam").manifest["mask"]
    assert m["path"] == str((tmp_path / "black.png").resolve()) and len(m["sha256"]) == 16


@pytest.mark.parametrize("extra, message", [
    (["--camera", "nope"], r"cameras: no camera named 'nope' \(has: main, side\)"),
    (["--set", "foam.birth.gama=2"], r"--set foam\.birth\.gama=2: foam\.birth\.gama: unknown key"),
    (["--set", "foam.birth.gamma=fast"], r"--set foam\.birth\.gamma=fast: foam\.birth\.gamma: "),
    (["--set", "domain.resolution=8"], r"--set domain\.resolution=8: domain\.resolution: only foam\.\* keys"),
    (["--set", "foam.birth.weber_max=1"], r"foam\.birth\.weber_max: must be greater than weber_min"),
    (["--gamma", "-1"], r"--gamma -1\.0: foam\.birth\.gamma: "),
    (["--mask", "MISSING"], r"--mask: .*missing\.png: mask file not found"),
    (["--mask", "NOTPNG"], r"--mask: .*run_out\.toml: not a readable image"),
    (["--frames", "50:60"], r"--frames: no water frames there"),
])
def test_bad_input_is_one_line_naming_the_field(shot, tmp_path, capsys, extra, message):
    scene, water_dir = shot
    extra = [str(scene) if e == "NOTPNG" else str(tmp_path / "missing.png") if e == "MISSING" else e for e in extra]
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", tmp_path / "x", "--quiet", *extra)
    assert code == 2 and err.count("\n") == 1 and err.startswith("foamfx: error: ")
    assert re.search(message, err), err


def test_missing_or_wrong_water_cache_is_one_line(shot, tmp_path, capsys):
    scene, water_dir = shot
    code, err = run_cli(capsys, scene, "--water", tmp_path / "nowhere", "--out", tmp_path / "x")
    assert code == 2 and err.count("\n") == 1 and "nowhere: no such file or directory" in err
    foam_only = tmp_path / "f"
    assert run_cli(capsys, scene, "--water", water_dir, "--out", foam_only, "--frames", "1:2", "--quiet")[0] == 0
    code, err = run_cli(capsys, scene, "--water", foam_only / "foam", "--out", tmp_path / "y")
    assert code == 2 and "kind: 'foam', expected a water cache" in err
    manifest = json.loads((foam_only / "foam" / "manifest.json").read_text())
    assert manifest["kind"] == "foam"
    before = tree_digest(water_dir)
    code, err = run_cli(capsys, scene, "--water", water_dir, "--out", water_dir)
    assert code == 2 and err.count("\n") == 1 and "would write the foam into the water cache" in err
    assert tree_digest(water_dir) == before and not (water_dir / "foam").exists()
