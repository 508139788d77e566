"""Cameras from USD: read with units, axes and time samples converted, used for foam birth, exported again."""

import json
import math

import numpy as np
import pytest
from conftest import write_synthetic_cache
from test_usd_camera import foamfx_pixels, frustum_points, usd_pixels

from foamfx.io import cache as cache_io
from foamfx.world.camera import camera_from_dict
from foamfx.world.camera_usd import read_usd_camera
from foamfx.core.errors import SceneError
from exporters.pipeline import export
from foamfx.foam.foam_pass import run_foam
from foamfx.scene.model import load

from pxr import Gf, Usd, UsdGeom  # noqa: E402

FRAMES = (1, 2, 3, 4)
WIDTH, HEIGHT = 1280, 720  # the [render] default the export sees the camera through


def write_shot_camera(path):
    """A layout department's camera: Z-up stage in centimetres, the camera (35 mm lens, 16:9 film)
    on an animated dolly parent with a still tilt of its own, keyed at every frame."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24.0)
    dolly = UsdGeom.Xform.Define(stage, "/shot/dolly")
    move, turn = dolly.AddTranslateOp(), dolly.AddRotateZOp()
    for f in FRAMES:
        move.Set(Gf.Vec3d(50.0 + 20.0 * f, -250.0 + 15.0 * f, 60.0 + 5.0 * f), float(f))
        turn.Set(4.0 * f, float(f))
    cam = UsdGeom.Camera.Define(stage, "/shot/dolly/cam")
    cam.AddRotateXOp().Set(80.0)  # from looking down -z (the floor) up to nearly level, toward +y
    cam.CreateFocalLengthAttr(35.0)  # tenths of a cm: 35 mm
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateHorizontalApertureAttr(24.0 * WIDTH / HEIGHT)
    cam.CreateClippingRangeAttr(Gf.Vec2f(1.0, 5000.0))  # cm
    stage.GetRootLayer().Save()
    return stage


def test_units_axes_and_samples_are_converted(tmp_path):
    stage = write_shot_camera(tmp_path / "shot.usda")
    spec = read_usd_camera(tmp_path / "shot.usda", "/shot/dolly/cam", 24.0, "test")
    camera = camera_from_dict(spec, "test")
    assert [f for f, _ in camera.keyframes] == list(FRAMES)
    assert camera.near == pytest.approx(0.01) and camera.far == pytest.approx(50.0)
    assert camera.fov_deg == pytest.approx(math.degrees(2 * math.atan(12.0 / 35.0)))
    z_up_to_y_up = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
    for f in FRAMES:
        usd = np.array(UsdGeom.Xformable(stage.GetPrimAtPath("/shot/dolly/cam"))
                       .ComputeLocalToWorldTransform(Usd.TimeCode(f))).T  # column vectors, cm, Z up
        usd[:3, 3] *= 0.01
        np.testing.assert_allclose(np.linalg.inv(camera.at_frame(f).view_matrix()), z_up_to_y_up @ usd,
                                   atol=1e-12, err_msg=f"frame {f}")
    assert spec["usd"]["prim"] == "/shot/dolly/cam" and len(spec["usd"]["sha256"]) == 16


def _scene(tmp_path, camera_toml):
    path = tmp_path / "scene.toml"
    path.write_text(f"""
[scene]
name = "usd_camera"
fps = 24.0
frames = [1, 4]

[domain]
size = [1.0, 1.0, 1.0]
resolution = 20

[foam.birth]
gamma = 1.0
beta = 0.5

{camera_toml}
""")
    return path


def test_usd_camera_births_the_foam_of_the_same_camera_keyed_by_hand_and_exports_back(tmp_path):
    write_shot_camera(tmp_path / "shot.usda")
    water = tmp_path / "water"
    write_synthetic_cache(water / "water", "water", frames=FRAMES, count=400)
    usd_scene = _scene(tmp_path, '[[cameras]]\nname = "shot"\nusd = { file = "shot.usda", prim = "/shot/dolly/cam" }')
    spec = read_usd_camera(tmp_path / "shot.usda", "/shot/dolly/cam", 24.0, "test")
    keys = "\n".join("[[cameras.keyframes]]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in key.items())
                     for key in spec["keyframes"])
    typed = "\n".join(f"{k} = {json.dumps(spec[k])}" for k in ("position", "look_at", "up", "fov_deg", "near",
                                                                "far"))
    hand_dir = tmp_path / "hand"
    hand_dir.mkdir()
    hand_scene = _scene(hand_dir, f'[[cameras]]\nname = "shot"\n{typed}\n{keys}')
    manifest_path = water / "water" / "manifest.json"  # the water's scene, as a simulation records it
    manifest = json.loads(manifest_path.read_text())
    manifest["parameters"] = load(_scene(water, "")).model.model_dump(mode="json")
    manifest_path.write_text(json.dumps(manifest))
    run_foam(usd_scene, water / "water", tmp_path / "a", quiet=True)
    run_foam(hand_scene, water / "water", tmp_path / "b", quiet=True)
    a, b = cache_io.open(tmp_path / "a" / "foam"), cache_io.open(tmp_path / "b" / "foam")
    counts = [len(a[f]["id"]) for f in a.frames]
    assert max(counts) > 0, "no foam born: the test would compare nothing"
    for f in a.frames:  # the USD camera is the same camera: the same foam, bit for bit
        for name in a.attributes:
            np.testing.assert_array_equal(np.asarray(a[f][name]), np.asarray(b[f][name]), err_msg=f"{f} {name}")
    recorded = a.manifest["cameras"][0]["usd"]
    assert recorded["file"] == str((tmp_path / "shot.usda").resolve())
    assert recorded["sha256"] == spec["usd"]["sha256"]

    # exported again: the camera in the export projects as the one that came in, at every frame
    (tmp_path / "a" / "water").symlink_to(water / "water")
    export(tmp_path / "a", vdb=False)
    out = Usd.Stage.Open(str(tmp_path / "a" / "usd" / "foamfx.usda"))
    src = Usd.Stage.Open(str(tmp_path / "shot.usda"))
    exported = UsdGeom.Camera(out.GetPrimAtPath("/foamfx/cameras/shot"))
    original = UsdGeom.Camera(src.GetPrimAtPath("/shot/dolly/cam"))
    to_cm_z_up = np.array([[100.0, 0, 0], [0, 0, -100.0], [0, 100.0, 0]])  # foamfx (m, Y up) -> source
    camera = camera_from_dict(a.manifest["cameras"][0], "manifest")
    for f in FRAMES:
        world = frustum_points(camera.at_frame(f), WIDTH, HEIGHT)
        ours = foamfx_pixels(camera.at_frame(f), world, WIDTH, HEIGHT)[0]
        np.testing.assert_allclose(usd_pixels(exported, f, world, WIDTH, HEIGHT), ours, atol=1e-3)
        np.testing.assert_allclose(usd_pixels(original, f, world @ to_cm_z_up.T, WIDTH, HEIGHT), ours, atol=1e-3)
    assert exported.GetFocalLengthAttr().Get(1.0) == pytest.approx(0.35, rel=1e-6)  # 35 mm on a stage in m


def test_bad_usd_camera_references_are_one_line_naming_the_key(tmp_path):
    write_shot_camera(tmp_path / "shot.usda")
    cases = [('usd = { file = "missing.usda", prim = "/cam" }', "cameras[0].usd.file"),
             ('usd = { file = "shot.usda", prim = "/shot/dolly" }', "cameras[0].usd.prim"),
             ('usd = { file = "shot.usda", prim = "/shot/dolly/cam" }\nposition = [0, 0, 0]', "position")]
    for entry, needle in cases:
        scene = _scene(tmp_path, f'[[cameras]]\nname = "c"\n{entry}')
        with pytest.raises(SceneError) as e:
            from foamfx.foam.settings import load_settings

            load_settings(scene)
        message = str(e.value)
        assert needle in message and "\n" not in message and "scene.toml" in message, message
    assert load(_scene(tmp_path, '[[cameras]]\nname = "c"\nusd = { file = "shot.usda", prim = "/shot/dolly/cam" }'))
