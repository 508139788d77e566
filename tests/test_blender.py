"""The real-client tier: real Blender (bpy 5.0, its own environment) opens a small default export.

``make test`` builds ``.venv-blender`` (``make blender-venv``); Blender runs tests/blender_report.py
in a subprocess and reports what it sees; the assertions are here. Where bpy cannot be installed
for this Python, the Makefile records why and this tier skips with that reason, printed loudly.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import make_manifest, write_synthetic_cache

from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES, CacheWriter
from foamfx.world.camera import camera_from_dict
from exporters.pipeline import export
from foamfx.scene.outputs import ExportSection

REPO = Path(__file__).resolve().parent.parent
BLENDER_VENV = REPO / ".venv-blender"
BLENDER_PYTHON = Path(os.environ.get("FOAMFX_BLENDER_PYTHON", BLENDER_VENV / "bin" / "python"))
FRAMES = (1, 2, 3)
CHECKED = (1, 3)
SIZE = (96, 54)
#: A camera that dollies, turns and zooms between frames 1 and 3.
CAMERA = {"name": "main", "position": [0.5, 0.6, 2.5], "look_at": [0.5, 0.45, 0.5], "up": [0.0, 1.0, 0.0],
          "fov_deg": 40.0, "near": 0.05, "far": 50.0, "resolution": list(SIZE),
          "keyframes": [{"frame": 1, "position": [0.5, 0.6, 2.5]},
                        {"frame": 3, "position": [1.9, 1.1, 1.9], "look_at": [0.45, 0.4, 0.5],
                         "fov_deg": 32.0}]}
#: Blender is Z up: it turns a Y-up stage's root by +90 degrees about x.
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def blender_python(venv=BLENDER_VENV):
    """The bpy interpreter, or a skip whose reason says loudly why there is none."""
    if "FOAMFX_BLENDER_PYTHON" in os.environ or (venv / ".installed").exists():
        return BLENDER_PYTHON if venv == BLENDER_VENV else venv / "bin" / "python"
    marker = venv / "UNAVAILABLE"
    reason = (marker.read_text().strip() if marker.exists()
              else f"no Blender environment at {venv} (run `make blender-venv`)")
    print(f"\nWARNING: the real-Blender test tier did not run: {reason}", file=sys.stderr)
    pytest.skip(f"REAL-BLENDER TIER NOT RUN: {reason}")


def _small_ids(folder, kind, count, seed):
    """A synthetic cache as conftest writes it, with ids that fit int32 (as the solver's do)."""
    attributes = WATER_ATTRIBUTES if kind == "water" else FOAM_ATTRIBUTES
    written = write_synthetic_cache(folder.parent / f"raw_{kind}", kind, frames=FRAMES, count=count, seed=seed)
    writer = CacheWriter(folder, attributes)
    manifest = make_manifest(kind, list(FRAMES))
    manifest["cameras"] = [CAMERA]
    writer.write_manifest(manifest)
    for f, arrays in written.items():
        arrays = dict(arrays, id=(arrays["id"] - 2**33) // 3)
        writer.write_frame(f, arrays, {"time": (f - 1) / 24.0})
        written[f] = arrays
    return written


@pytest.fixture(scope="module")
def blender_report(tmp_path_factory):
    python = blender_python()
    out = tmp_path_factory.mktemp("blender") / "out"
    water = _small_ids(out / "water", "water", 60, 0)
    foam = _small_ids(out / "foam", "foam", 40, 1)
    section = ExportSection()  # what `foamfx export` writes by default
    export(out, usd="usd" in section.formats, vdb="vdb" in section.formats, points=section.points,
           attributes=section.attributes, half=not section.full_float)
    report_path = out / "blender.json"
    run = subprocess.run([str(python), str(REPO / "tests" / "blender_report.py"),
                          str(out / "usd" / "foamfx.usda"), str(report_path), "main", *map(str, SIZE),
                          *map(str, CHECKED)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    return json.loads(report_path.read_text()), {"water": water, "foam": foam}


def test_instances_and_points_arrive_with_every_default_attribute(blender_report):
    report, caches = blender_report
    assert report["blender"].startswith("5.")
    for f in CHECKED:
        seen = report["frames"][str(f)]
        for kind in ("water", "foam"):
            cache = caches[kind][f]
            n = len(cache["id"])
            assert seen["instances"].get(kind) == n, (f, kind, seen["instances"])
            points = seen["objects"][f"{kind}Points"]
            assert points["points"] == n
            attrs = points["attributes"]
            assert attrs["id"]["type"] == "INT"  # the int32 primvar: Blender reads no int64 ids
            np.testing.assert_array_equal(attrs["id"]["values"], cache["id"])
            np.testing.assert_allclose(attrs["position"]["values"], cache["position"], rtol=0, atol=1e-6)
            np.testing.assert_allclose(attrs["velocity"]["values"], cache["velocity"], rtol=0, atol=1e-6)
            np.testing.assert_allclose(attrs["omega"]["values"], cache["omega"], rtol=0, atol=1e-6)
            np.testing.assert_allclose(attrs["radius"]["values"], np.full(n, 0.025 if kind == "water" else 0.01),
                                       rtol=1e-6)
            if kind == "foam":
                assert attrs["foamType"]["type"] == "INT"
                np.testing.assert_array_equal(attrs["foamType"]["values"], cache["foam_type"])
                for name, primvar in (("lifespan", "lifespan"), ("age", "age"), ("opacity", "displayOpacity")):
                    np.testing.assert_allclose(attrs[primvar]["values"], cache[name], rtol=0, atol=1e-7)
            # the instancer's point cloud holds the positions but no primvar (Blender 5.0's importer)
            inst = seen["objects"][kind]
            assert "NODES" in inst["modifiers"]
            assert "lifespan" not in inst["attributes"] and "id" not in inst["attributes"]


def test_camera_lens_and_transform_at_two_frames(blender_report):
    report, _ = blender_report
    camera = camera_from_dict(CAMERA, "test")
    for f in CHECKED:
        lens_mm = 0.5 * 24.0 / math.tan(math.radians(camera.at_frame(f).fov_deg) / 2.0)
        seen = report["frames"][str(f)]["objects"]["main"]
        assert seen["type"] == "CAMERA" and seen["camera_type"] == "PERSP"
        assert seen["lens"] == pytest.approx(lens_mm, rel=1e-5)
        assert seen["sensor_height"] == pytest.approx(24.0, rel=1e-5)
        assert seen["sensor_width"] == pytest.approx(24.0 * SIZE[0] / SIZE[1], rel=1e-5)
        assert seen["clip"] == pytest.approx([0.05, 50.0], rel=1e-5)
        expected = Y_UP_TO_Z_UP @ np.linalg.inv(camera.at_frame(f).view_matrix())
        np.testing.assert_allclose(np.array(seen["matrix_world"]), expected, atol=1e-5, err_msg=f"frame {f}")


def test_volume_has_every_grid(blender_report):
    report, _ = blender_report
    volumes = [o for o in report["frames"]["1"]["objects"].values() if o["type"] == "VOLUME"]
    assert len(volumes) == 1
    assert volumes[0]["grids"] == sorted(["density", "surface", "vel", "omega", "foam_density"])


def test_cycles_render_through_the_exported_camera_shows_the_particles_where_foamfx_projects_them(
        blender_report):
    report, caches = blender_report
    render = report["render"]
    assert render["size"] == list(SIZE)
    alpha = np.array(render["alpha_top_down"])
    camera = camera_from_dict(CAMERA, "test").at_frame(CHECKED[0])

    def pixels(kind):
        world = caches[kind][CHECKED[0]]["position"]
        clip = np.c_[world, np.ones(len(world))] @ camera.view_projection(*SIZE).T
        px = np.c_[(clip[:, 0] / clip[:, 3] + 1) * 0.5 * SIZE[0], (1 - clip[:, 1] / clip[:, 3]) * 0.5 * SIZE[1]]
        return px[(px[:, 0] >= 0) & (px[:, 0] < SIZE[0]) & (px[:, 1] >= 0) & (px[:, 1] < SIZE[1])]

    water, foam = pixels("water"), pixels("foam")  # water spheres are ~3 px wide, foam ones sub-pixel
    assert len(water) > 40
    ix = water.astype(int)
    hit = alpha[ix[:, 1], ix[:, 0]] > 0.5
    assert hit.mean() > 0.95, f"{hit.mean():.2f} of the water centres are on covered pixels"
    # and what is covered lies at the particles: every covered pixel is near a projected centre
    ys, xs = np.nonzero(alpha > 0.5)
    both = np.concatenate([water, foam])
    d = np.hypot(xs[:, None] + 0.5 - both[None, :, 0], ys[:, None] + 0.5 - both[None, :, 1]).min(axis=1)
    assert (d < 3.0).mean() > 0.98, np.percentile(d, [50, 90, 99])
    assert 0.02 < (alpha > 0.5).mean() < 0.9  # neither empty nor everything


def test_without_bpy_the_tier_says_why_in_its_skip_reason(tmp_path, capsys):
    """Where bpy cannot be installed the Makefile's reason becomes the skip reason, and a warning line."""
    (tmp_path / "UNAVAILABLE").write_text("bpy 5.0.1 could not be installed for Python 3.99: no wheel\n")
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "python").write_text("")  # a venv without bpy is not a Blender
    with pytest.raises(pytest.skip.Exception) as e:
        blender_python(tmp_path)
    assert "REAL-BLENDER TIER NOT RUN: bpy 5.0.1 could not be installed for Python 3.99" in str(e.value)
    assert "WARNING: the real-Blender test tier did not run" in capsys.readouterr().err
