"""The shot's cameras as UsdGeom.Camera prims under ``/foamfx/cameras`` of the root stage.

A foamfx camera (foamfx.world.camera) is a pinhole with a vertical field of view;
the image it looks through has the aspect of the camera's ``resolution``, or
else of the ``[render] size``. The USD camera gets the same frustum:

* ``verticalAperture`` = the camera's vertical film size (``aperture``, 24 mm
  by default), ``horizontalAperture`` = vertical × image aspect, and
  ``focalLength`` = verticalAperture / (2 tan(fov / 2)); USD measures all
  three in tenths of a scene unit, so a value is mm / (100 · metersPerUnit)
  (35 mm reads 0.35 on a stage in metres; Blender shows 35 mm again);
* ``clippingRange`` = (near, far) in scene units;
* ``xformOp:transform`` = the camera-to-world matrix, the inverse of the view
  matrix (USD cameras, like foamfx's, look down their local -z with +y up).

A keyframed camera gets one time sample per exported frame (its transform
and focal length at that frame); a still one gets default values. Projecting
a point through ``UsdGeom.Camera.GetCamera(t).frustum`` then lands on the
pixel foamfx's own projection gives (tests/test_usd_camera.py).
"""

import math

import numpy as np

from foamfx.world.camera import DEFAULT_APERTURE, camera_from_dict

CAMERAS_SCOPE = "cameras"
#: Image size assumed when neither the camera nor ``[render]`` gives one (the [render] default).
DEFAULT_IMAGE = (1280, 720)


def image_size(camera, render_size=None):
    """(width, height) px of the image ``camera`` is seen through."""
    if camera.resolution is not None:
        return tuple(int(n) for n in camera.resolution)
    return tuple(int(n) for n in (render_size or DEFAULT_IMAGE))


def usd_lens(camera, aspect, meters_per_unit):
    """(focalLength, horizontalAperture, verticalAperture) in tenths of a scene unit."""
    to_tenths = 1.0 / (100.0 * float(meters_per_unit))  # mm -> tenths of a scene unit
    vertical = float(camera.aperture or DEFAULT_APERTURE)
    focal = 0.5 * vertical / math.tan(math.radians(camera.fov_deg) / 2.0)
    return focal * to_tenths, vertical * aspect * to_tenths, vertical * to_tenths


def camera_to_world(camera):
    """(4, 4) float64 column-vector camera-to-world matrix (the inverse of the view matrix)."""
    return np.linalg.inv(camera.view_matrix())


def _gf_matrix(to_world):
    from pxr import Gf

    return Gf.Matrix4d(*np.asarray(to_world, dtype=np.float64).T.ravel().tolist())  # USD rows = columns


def write_camera(stage, path, camera, frames, image, meters_per_unit):
    """Author ``camera`` (foamfx.world.camera.Camera) at ``path``; samples at ``frames`` when keyed."""
    from pxr import Gf, UsdGeom, Vt

    width, height = image
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    cam.CreateHorizontalApertureOffsetAttr(0.0)
    cam.CreateVerticalApertureOffsetAttr(0.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(camera.near, camera.far))
    xform = cam.AddTransformOp()
    focal_attr = cam.CreateFocalLengthAttr()
    h_attr, v_attr = cam.CreateHorizontalApertureAttr(), cam.CreateVerticalApertureAttr()
    keyed = bool(camera.keyframes)
    samples = [(float(f), camera.at_frame(float(f))) for f in frames] if keyed else [(None, camera)]
    for time, cam_at in samples:
        focal, h_ap, v_ap = usd_lens(cam_at, width / height, meters_per_unit)
        args = () if time is None else (time,)
        xform.Set(_gf_matrix(camera_to_world(cam_at)), *args)
        focal_attr.Set(focal, *args)
        h_attr.Set(h_ap, *args)
        v_attr.Set(v_ap, *args)
    prim = cam.GetPrim()
    prim.SetCustomDataByKey("foamfx:image", Vt.IntArray([int(width), int(height)]))
    return cam


def write_cameras(stage, root_path, camera_dicts, frames, meters_per_unit, render_size=None):
    """Every camera of ``camera_dicts`` (manifest form) under ``ROOT/cameras``; returns their paths."""
    from pxr import Tf, UsdGeom

    if not camera_dicts:
        return []
    UsdGeom.Xform.Define(stage, f"{root_path}/{CAMERAS_SCOPE}")  # an Xform: Blender parents through it
    paths, used = [], set()
    for i, spec in enumerate(camera_dicts):
        camera = camera_from_dict(spec, f"cameras[{i}]")
        name = Tf.MakeValidIdentifier(camera.name)
        while name in used:
            name += "_"
        used.add(name)
        path = f"{root_path}/{CAMERAS_SCOPE}/{name}"
        write_camera(stage, path, camera, frames, image_size(camera, render_size), meters_per_unit)
        paths.append(path)
    return paths


def shot_cameras(caches):
    """The manifest cameras of a shot: the water manifest's (every scene camera), then the foam
    pass's camera where its name is new or its definition differs (the foam's replaces the water's)."""
    out = {}
    for kind in ("water", "foam"):
        cache = caches.get(kind)
        for spec in (cache.manifest.get("cameras") or []) if cache is not None else []:
            if isinstance(spec, dict):
                out[str(spec.get("name", f"camera{len(out)}"))] = spec
    return list(out.values())
