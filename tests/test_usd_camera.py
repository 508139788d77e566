"""Cameras in the USD export: pxr's own camera (Gf.Camera from UsdGeom.Camera) sees the pixels foamfx sees."""

import json

import numpy as np
import pytest
from conftest import write_synthetic_cache

from foamfx.world.camera import camera_from_dict
from exporters.pipeline import export

from pxr import Gf, Usd, UsdGeom  # noqa: E402 - a hard dependency

FRAMES = (1, 2, 3)
#: A keyed look-at camera (position, target and field of view all move) and a still one turned by
#: Euler angles, given by focal length and film size, with an image of its own.
CAMERAS = [
    {"name": "main", "position": [0.5, 0.6, 2.5], "look_at": [0.5, 0.3, 0.5], "up": [0.0, 1.0, 0.0],
     "fov_deg": 45.0, "near": 0.05, "far": 40.0,
     "keyframes": [{"frame": 1, "position": [0.5, 0.6, 2.5], "look_at": [0.5, 0.3, 0.5], "fov_deg": 45.0},
                   {"frame": 3, "position": [2.0, 1.4, 1.5], "look_at": [0.4, 0.2, 0.6], "fov_deg": 30.0,
                    "up": [0.1, 1.0, 0.0]}]},
    {"name": "side cam", "position": [3.0, 0.8, 0.4], "rotation": [-8.0, 80.0, 3.0], "up": [0.0, 1.0, 0.0],
     "focal_length": 50.0, "aperture": 18.0, "resolution": [640, 480], "near": 0.1, "far": 100.0},
]
RENDER_SIZE = (1280, 720)  # the [render] default: the first camera has no resolution


def foamfx_pixels(camera, world, width, height):
    """(n, 2) pixel coordinates (x right, y down) and clip w of world points through foamfx's camera."""
    clip = np.c_[world, np.ones(len(world))] @ camera.view_projection(width, height).T
    ndc = clip[:, :2] / clip[:, 3:]
    return np.c_[(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height], clip[:, 3]


def usd_pixels(usd_camera, time, world, width, height):
    """The same through pxr: Gf.Camera's frustum view and projection matrices (row vectors)."""
    frustum = usd_camera.GetCamera(Usd.TimeCode(time)).frustum
    m = np.array(frustum.ComputeViewMatrix() * frustum.ComputeProjectionMatrix(), dtype=np.float64)
    clip = np.c_[world, np.ones(len(world))] @ m
    ndc = clip[:, :2] / clip[:, 3:]
    return np.c_[(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height]


def frustum_points(camera, width, height):
    """World points spread over the whole frustum: image corners to centre, near to far."""
    u, v, depth = np.meshgrid(np.linspace(-1.0, 1.0, 9), np.linspace(-1.0, 1.0, 7),
                              np.geomspace(camera.near * 1.01, min(camera.far, 50.0) * 0.99, 6), indexing="ij")
    f = camera.focal_pixels(height)
    eye = np.c_[(u * 0.5 * width / f * depth).ravel(), (v * 0.5 * height / f * depth).ravel(), -depth.ravel(),
                np.ones(u.size)]
    return (eye @ np.linalg.inv(camera.view_matrix()).T)[:, :3]


@pytest.fixture
def shot_with_cameras(tmp_path):
    out = tmp_path / "out"
    write_synthetic_cache(out / "water", "water", frames=FRAMES, count=50)
    manifest_path = out / "water" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["cameras"] = CAMERAS
    manifest_path.write_text(json.dumps(manifest))
    export(out, vdb=False)
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    return stage


@pytest.mark.parametrize("index", range(len(CAMERAS)))
def test_usd_camera_projects_every_point_to_the_foamfx_pixel(shot_with_cameras, index):
    spec = CAMERAS[index]
    camera = camera_from_dict(spec, "test")
    width, height = spec.get("resolution", RENDER_SIZE)
    path = "/foamfx/cameras/" + ("main" if index == 0 else "side_cam")
    prim = shot_with_cameras.GetPrimAtPath(path)
    assert prim and prim.IsA(UsdGeom.Camera), path
    usd_camera = UsdGeom.Camera(prim)
    assert usd_camera.GetProjectionAttr().Get() == UsdGeom.Tokens.perspective
    keyed = bool(spec.get("keyframes"))
    assert bool(usd_camera.GetFocalLengthAttr().GetTimeSamples()) == keyed
    for frame in FRAMES if keyed else (1, 3):  # samples are per frame: USD blends matrices between them
        at = camera.at_frame(frame)
        world = frustum_points(at, width, height)
        ours, w = foamfx_pixels(at, world, width, height)
        assert (w > 0).all() and ours.min() > -1e-6 and ours.max() < width + 1e-6  # inside the frustum
        theirs = usd_pixels(usd_camera, frame, world, width, height)
        np.testing.assert_allclose(theirs, ours, rtol=0, atol=1e-3, err_msg=f"{path} at frame {frame}")
        gf = usd_camera.GetCamera(Usd.TimeCode(frame))
        near, far = gf.clippingRange.min, gf.clippingRange.max
        assert near == pytest.approx(at.near, rel=1e-6) and far == pytest.approx(at.far, rel=1e-6)
    if "focal_length" in spec:  # tenths of a scene unit on a stage in metres: 50 mm -> 0.5
        assert usd_camera.GetFocalLengthAttr().Get() == pytest.approx(spec["focal_length"] / 100.0, rel=1e-6)
        assert usd_camera.GetVerticalApertureAttr().Get() == pytest.approx(spec["aperture"] / 100.0, rel=1e-6)
    assert UsdGeom.GetStageMetersPerUnit(shot_with_cameras) == 1.0


def test_camera_is_under_an_xform_of_the_root(shot_with_cameras):
    """Blender parents a prim to its nearest Xformable ancestor: the scope must be one (or the
    camera would miss the root's up-axis rotation)."""
    scope = shot_with_cameras.GetPrimAtPath("/foamfx/cameras")
    assert scope.IsA(UsdGeom.Xform)
    assert [p.GetName() for p in scope.GetChildren()] == ["main", "side_cam"]
    xf = UsdGeom.Xformable(shot_with_cameras.GetPrimAtPath("/foamfx/cameras/main"))
    assert xf.GetTimeSamples() == [float(f) for f in FRAMES]
    m = np.array(xf.ComputeLocalToWorldTransform(Usd.TimeCode(3)))
    cam = camera_from_dict(CAMERAS[0], "test").at_frame(3)
    np.testing.assert_allclose(m[3, :3], cam.position, atol=1e-12)
    assert Gf.IsClose(Gf.Vec3d(*m[2, :3]), Gf.Vec3d(*-np.subtract(cam.look_at, cam.position)
                                                  / np.linalg.norm(np.subtract(cam.look_at, cam.position))), 1e-9)
