"""The shared camera (foamfx/world/camera.py): rotation vs look_at, focal length, P and Q, keyframes, errors."""

import math

import numpy as np
import pytest

from foamfx.world.camera import Camera, camera_from_dict, select_camera
from foamfx.core.errors import FoamfxError
from foamfx.scene.model import Scene


def test_rotation_gives_the_same_view_as_the_equivalent_look_at():
    # a camera at (2, 1, 3) turned 30 deg about y looks along R @ (0, 0, -1)
    rotation = (0.0, 30.0, 0.0)
    yaw = math.radians(30.0)
    forward = np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])
    eye = np.array([2.0, 1.0, 3.0])
    by_rotation = camera_from_dict({"name": "r", "position": list(eye), "rotation": list(rotation)}, "cam")
    by_look_at = Camera("l", tuple(eye), tuple(eye + 4.0 * forward), (0.0, 1.0, 0.0), 45.0)
    np.testing.assert_allclose(by_rotation.view_matrix(), by_look_at.view_matrix(), atol=1e-12)
    # a point straight ahead lands on the optical axis, in front of the camera
    clip = by_rotation.projection(400, 300) @ np.append(eye + 2.5 * forward, 1.0)
    assert clip[3] == pytest.approx(2.5)
    assert abs(clip[0]) < 1e-12 and abs(clip[1]) < 1e-12


def test_focal_length_and_aperture_give_the_vertical_field_of_view():
    cam = camera_from_dict({"name": "f", "position": [0, 0, 5], "look_at": [0, 0, 0], "focal_length": 35.0,
                            "aperture": 24.0}, "cam")
    assert cam.fov_deg == pytest.approx(math.degrees(2.0 * math.atan(12.0 / 35.0)))
    # a point at the top edge of the film projects onto NDC y = 1
    top = cam.projection(1920, 1080) @ [0.0, 5.0 * 12.0 / 35.0, 0.0, 1.0]
    assert top[1] / top[3] == pytest.approx(1.0)


def test_q_inverts_p_across_the_frustum():
    cam = Camera("c", (1.0, 2.0, 5.0), (0.2, 0.1, 0.0), (0.0, 1.0, 0.0), 50.0, near=0.1, far=100.0)
    P, Q = cam.projection(800, 600), cam.inverse_projection(800, 600)
    np.testing.assert_allclose(Q @ P, np.eye(4), atol=1e-12)


def test_keyframes_interpolate_linearly_and_hold_the_ends():
    spec = {"name": "k", "position": [0, 0, 10], "look_at": [0, 0, 0], "fov_deg": 40.0,
            "keyframes": [{"frame": 10, "position": [0, 0, 10]},
                          {"frame": 30, "position": [4, 0, 10], "fov_deg": 60.0}]}
    cam = camera_from_dict(spec, "cam")
    mid = cam.at_frame(20)
    assert mid.position == pytest.approx((2.0, 0.0, 10.0)) and mid.fov_deg == pytest.approx(50.0)
    assert cam.at_frame(1).position == pytest.approx((0.0, 0.0, 10.0))
    assert cam.at_frame(99).fov_deg == pytest.approx(60.0)
    again = camera_from_dict(cam.to_dict(), "cam")  # the manifest form round-trips
    assert again.at_frame(20).position == pytest.approx(mid.position)


@pytest.mark.parametrize("spec, message", [
    ({"name": "a", "position": [0, 0, 1]}, r"cam\.look_at: missing \(give look_at or rotation\)"),
    ({"name": "a", "position": [0, 0, 1], "look_at": [0, 0, 1]}, "position equals look_at"),
    ({"name": "a", "position": [0, 0, 1], "look_at": [0, 0, 0], "fov_deg": 200}, r"cam\.fov_deg"),
    ({"name": "a", "position": [0, 0, 1], "look_at": [0, 0, 0], "near": 5, "far": 1}, r"cam\.near/far"),
    ({"name": "a", "position": [0, 0, 1], "look_at": [0, 0, 0], "keyframes": [{"position": [1, 1, 1]}]},
     r"cam\.keyframes\[0\]\.frame: missing"),
])
def test_bad_cameras_are_one_line_errors_naming_the_field(spec, message):
    with pytest.raises(FoamfxError, match=message):
        camera_from_dict(spec, "cam")


def test_scene_cameras_validate_and_reach_select_camera():
    scene = Scene.model_validate({"scene": {"name": "s"}, "cameras": [
        {"name": "main", "position": [0, 1, 3], "rotation": [-10, 0, 0], "focal_length": 50.0},
        {"name": "side", "position": [3, 1, 0], "look_at": [0, 0, 0], "keyframes": [{"frame": 1}]}]})
    manifest = {"cameras": [c.model_dump(mode="json") for c in scene.cameras]}
    main = select_camera(manifest, "main")
    assert main.look_at is None and main.rotation == (-10.0, 0.0, 0.0)
    assert main.fov_deg == pytest.approx(math.degrees(2.0 * math.atan(12.0 / 50.0)))
    assert select_camera(manifest, "side").look_at == (0.0, 0.0, 0.0)
    with pytest.raises(Exception, match="look_at: required"):
        Scene.model_validate({"scene": {"name": "s"}, "cameras": [{"name": "x", "position": [0, 0, 1]}]})
