"""Solver failures through the real CLI: warned once per frame, counted in the frame metadata
and the manifest, shown by `foamfx inspect`, and fatal (exit 3) under `foamfx sim --strict`."""

import json
import math

import numpy as np
import pytest

import foamfx
from helpers import foamfx_cli

#: A 16^3 water block on the floor, 3 frames at 30 fps; the tests add what makes it fail.
SCENE = """
[scene]
name = "{name}"
fps = 30.0
frames = [1, 3]
[domain]
resolution = 16
[solver]
{solver}
[[fluids]]
volume = {{ shape = "box", center = [0.3, 0.15, 0.5], size = [0.4, 0.3, 0.6] }}
velocity = {velocity}
"""

#: PCG capped at one iteration: no substep of a block thrown at a wall reaches the 1e-6 tolerance.
UNCONVERGED = dict(name="pcg_cap", solver="[solver.pressure]\nmax_iterations = 1", velocity="[2.0, 0.0, 0.0]")
#: 4 m/s at cfl 1 on a 1/16 m grid: ceil((4 + g / 30) / 30 * 16) = 3 substeps needed, 1 allowed.
CAPPED = dict(name="capped", solver="cfl = 1.0\nmax_substeps = 1", velocity="[4.0, 0.0, 0.0]")


def scene_file(tmp_path, case):
    path = tmp_path / f"{case['name']}.toml"
    path.write_text(SCENE.format(**case))
    return path


def warnings(stderr):
    return [line for line in stderr.splitlines() if "warning:" in line]


def read_arrays(out):
    cache = foamfx.io.cache.open(out)
    return {f: {k: np.array(v) for k, v in cache[f].items()} for f in cache.frames}


def test_unconverged_pressure_is_warned_recorded_and_strict(tmp_path):
    scene = scene_file(tmp_path, UNCONVERGED)
    result = foamfx_cli("sim", scene, "--out", tmp_path / "lax", "--quiet")
    assert result.returncode == 0, result.stderr
    lines = warnings(result.stderr)
    assert len(lines) == 2 and "Traceback" not in result.stderr  # one line per simulated frame
    for frame, line in zip((2, 3), lines):
        assert f"frame {frame}: pressure solve stopped at max_iterations = 1" in line
        assert "max_substeps" not in line
    cache = foamfx.io.cache.open(tmp_path / "lax")
    total = 0
    for frame in (2, 3):
        meta = cache[frame].meta
        assert meta["pressure_iterations"] == [1] * meta["substeps"]
        assert meta["pressure_residual"] > 1e-6  # what made it a failure
        assert meta["failures"] == {"pressure_unconverged": meta["substeps"], "substeps_capped": False}
        total += meta["substeps"]
    assert "failures" not in cache[1].meta  # the seeded state ran no solve
    assert cache.manifest["failures"] == {"pressure_unconverged_substeps": total,
                                          "pressure_unconverged_frames": [2, 3],
                                          "substeps_capped_frames": []}
    report = json.loads(foamfx_cli("inspect", tmp_path / "lax", "--json").stdout)["caches"]["water"]
    assert report["failures"]["pressure_unconverged_frames"] == [2, 3]
    assert report["failures"]["failed_frames"] == 2
    assert [p["failures"]["pressure_unconverged"] for p in report["per_frame"][1:]] == \
        [cache[2].meta["substeps"], cache[3].meta["substeps"]]
    text = foamfx_cli("inspect", tmp_path / "lax").stdout
    assert f"solver failures in 2 frames: pressure solve unconverged in {total} substeps of frames 2, 3" in text

    strict = foamfx_cli("sim", scene, "--out", tmp_path / "strict", "--quiet", "--strict")
    assert strict.returncode == 3, strict.stderr
    assert len(warnings(strict.stderr)) == 1
    error = strict.stderr.strip().splitlines()[-1]
    assert error.startswith("foamfx: error: ") and "frame_000002.npz: --strict: frame 2: pressure" in error
    assert foamfx.io.cache.open(tmp_path / "strict").frames == [1, 2]  # stopped after writing frame 2
    # the stop is a clean one: resuming without --strict gives the uninterrupted cache
    assert foamfx_cli("sim", scene, "--out", tmp_path / "strict", "--quiet").returncode == 0
    lax, resumed = read_arrays(tmp_path / "lax"), read_arrays(tmp_path / "strict")
    assert sorted(lax) == sorted(resumed) == [1, 2, 3]
    for f in lax:
        for k in lax[f]:
            np.testing.assert_array_equal(lax[f][k], resumed[f][k], err_msg=f"frame {f} {k}")
    assert foamfx.io.cache.open(tmp_path / "strict").manifest["failures"] == cache.manifest["failures"]


def test_capped_substeps_are_warned_recorded_and_strict(tmp_path):
    scene = scene_file(tmp_path, CAPPED)
    result = foamfx_cli("sim", scene, "--out", tmp_path / "lax", "--quiet")
    assert result.returncode == 0, result.stderr
    lines = warnings(result.stderr)
    assert len(lines) == 2
    assert all("but max_substeps = 1" in line and "pressure" not in line for line in lines)
    cache = foamfx.io.cache.open(tmp_path / "lax")
    dx, frame_dt = 1.0 / 16.0, 1.0 / 30.0
    for frame in (2, 3):
        meta = cache[frame].meta
        # the speed the count was sized on is the fastest particle of the frame before
        previous = np.linalg.norm(cache[frame - 1]["velocity"].astype(np.float64), axis=1).max()
        assert meta["max_speed"] == pytest.approx(previous, rel=1e-6)
        assert meta["max_speed"] >= 4.0 - 1e-9
        speed = meta["max_speed"] + 9.81 * frame_dt
        assert meta["substeps_needed"] == math.ceil(frame_dt * speed / (1.0 * dx)) >= 3
        assert meta["substeps"] == 1
        assert meta["cells_per_substep"] == pytest.approx(frame_dt * speed / dx) and meta["cells_per_substep"] > 1
        assert meta["failures"] == {"pressure_unconverged": 0, "substeps_capped": True}
        assert f"frame {frame}: needs {meta['substeps_needed']} substeps" in lines[frame - 2]
    assert cache.manifest["failures"] == {"pressure_unconverged_substeps": 0, "pressure_unconverged_frames": [],
                                          "substeps_capped_frames": [2, 3]}
    text = foamfx_cli("inspect", tmp_path / "lax").stdout
    assert "substeps capped at max_substeps in frames 2, 3" in text
    assert f"needed {cache[2].meta['substeps_needed']} substeps, ran 1" in text

    strict = foamfx_cli("sim", scene, "--out", tmp_path / "strict", "--strict")
    assert strict.returncode == 3, strict.stderr
    assert "--strict: frame 2: needs" in strict.stderr.strip().splitlines()[-1]
    assert foamfx.io.cache.open(tmp_path / "strict").frames == [1, 2]


def test_a_healthy_run_records_no_failures(tmp_path):
    """The same block, solved to tolerance within the substeps it needs: nothing is flagged."""
    scene = scene_file(tmp_path, dict(CAPPED, name="healthy", solver="cfl = 1.0\nmax_substeps = 8"))
    result = foamfx_cli("sim", scene, "--out", tmp_path, "--quiet", "--strict")
    assert result.returncode == 0, result.stderr
    assert not warnings(result.stderr)
    cache = foamfx.io.cache.open(tmp_path)
    for frame in (2, 3):
        meta = cache[frame].meta
        assert meta["substeps"] == meta["substeps_needed"] >= 3
        assert meta["cells_per_substep"] <= 1.0 and all(meta["pressure_converged"])
    assert cache.manifest["failures"]["substeps_capped_frames"] == []
    assert "solver failures: none" in foamfx_cli("inspect", tmp_path).stdout
