"""Shot cameras from USD: a ``[[cameras]]`` entry with ``usd = {file, prim}`` (docs/scene_format.md).

The camera prim (a UsdGeom.Camera, its xform hierarchy included) is read at
every time sample of its transform, its ancestors' transforms and its lens,
and becomes a foamfx camera (foamfx.world.camera) in manifest form: one keyframe
per sample, so the foam pass and the renderer use it like any hand-keyed
camera. What is converted:

* lengths from the stage's ``metersPerUnit`` to metres and a Z-up stage to
  foamfx's Y-up, by the importer's own conversion
  (foamfx.io.usd_stage.to_foamfx_axes);
* time codes to frames: frame = time code × fps / the stage's
  timeCodesPerSecond (the same number when the two rates agree);
* the pose: position = the camera's origin, look_at = one metre along its
  -z, up = its +y;
* the lens: the vertical field of view 2 atan(verticalAperture / (2
  focalLength)) (units cancel); foamfx fits the image's height to it and the
  image aspect decides the width, as a USD camera whose horizontal aperture
  is vertical × aspect; ``aperture`` keeps the film height in mm;
* ``clippingRange`` (its first sample) to near/far in metres.

The entry in the manifest keeps where the camera came from and the
content hash of every layer the stage used (foamfx.io.usd_stage.file_digest,
the digest the USD colliders record too):
``"usd": {"file", "prim", "sha256"}``. Orthographic cameras and aperture
offsets (off-centre lenses) have no foamfx equivalent and are refused.
"""

import math
from pathlib import Path

import numpy as np

from foamfx.core.errors import SceneError


def _sample_times(prim):
    """Sorted time codes at which the camera's world transform or lens has samples."""
    from pxr import UsdGeom

    from foamfx.io.usd_stage import xform_time_samples

    times = set(xform_time_samples(prim))
    cam = UsdGeom.Camera(prim)
    for attr in (cam.GetFocalLengthAttr(), cam.GetVerticalApertureAttr()):
        times.update(attr.GetTimeSamples())
    return sorted(times)


def _pose(prim, time, meters_per_unit, z_up):
    """(position, look_at, up, fov_deg, aperture_mm) of the camera prim at ``time``, foamfx units and axes."""
    from pxr import Usd, UsdGeom

    from foamfx.io.usd_stage import to_foamfx_axes

    tc = Usd.TimeCode(time) if time is not None else Usd.TimeCode.EarliestTime()
    m = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(tc), dtype=np.float64)  # rows: x, y, z, t
    position = to_foamfx_axes(m[3:4, :3], meters_per_unit, z_up)[0]
    forward, up = (to_foamfx_axes(v[None], 1.0, z_up)[0] for v in (-m[2, :3], m[1, :3]))
    forward /= np.linalg.norm(forward)
    up /= np.linalg.norm(up)
    cam = UsdGeom.Camera(prim)
    focal, vertical = (float(a.Get(tc) or 0.0) for a in (cam.GetFocalLengthAttr(), cam.GetVerticalApertureAttr()))
    if not (math.isfinite(focal) and math.isfinite(vertical) and focal > 0.0 and vertical > 0.0):
        return position, position + forward, up, math.nan, math.nan  # refused by the caller, naming the lens
    fov = math.degrees(2.0 * math.atan(0.5 * vertical / focal))
    aperture_mm = vertical * 100.0 * meters_per_unit  # tenths of a scene unit -> mm
    return position, position + forward, up, fov, aperture_mm


def read_usd_camera(path, prim_path, fps, where, name=None):
    """The camera ``prim_path`` of the USD file ``path`` as a manifest camera dict (keyframes per sample).

    ``fps`` is the scene's frame rate; ``where`` prefixes every error
    (e.g. ``scene.toml: cameras[0].usd``).
    """
    from pxr import UsdGeom

    from foamfx.core.errors import FoamfxError
    from foamfx.io.usd_stage import check_units, file_digest, open_stage

    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{where}.file: {path}: no such file")
    try:
        stage = open_stage(path)
        mpu, tcps = check_units(stage, path)
    except FoamfxError as e:
        raise SceneError(f"{where}.file: {e}") from None
    prim = stage.GetPrimAtPath(prim_path) if str(prim_path).startswith("/") else None
    if not prim or not prim.IsA(UsdGeom.Camera):
        cams = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
        raise SceneError(f"{where}.prim: {prim_path!r}: no UsdGeom.Camera there in {path} "
                         f"(cameras: {', '.join(cams) or 'none'})")
    cam = UsdGeom.Camera(prim)
    if cam.GetProjectionAttr().Get() != UsdGeom.Tokens.perspective:
        raise SceneError(f"{where}.prim: {prim_path}: an orthographic camera; foamfx cameras are pinholes")
    for attr in (cam.GetHorizontalApertureOffsetAttr(), cam.GetVerticalApertureOffsetAttr()):
        values = [attr.Get(t) for t in attr.GetTimeSamples()] or [attr.Get()]
        if any(abs(v or 0.0) > 0.0 for v in values):
            raise SceneError(f"{where}.prim: {prim_path}: {attr.GetName()} is not 0; foamfx lenses are centred")
    z_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    times = _sample_times(prim)
    keys = []
    for time in times or [None]:
        position, look_at, up, fov, aperture = _pose(prim, time, mpu, z_up)
        if not all(np.isfinite(v).all() for v in (position, look_at, up)) or not 0.0 < fov < 180.0:
            lens = f"focalLength {cam.GetFocalLengthAttr().Get(time or 0.0)}, verticalAperture " \
                f"{cam.GetVerticalApertureAttr().Get(time or 0.0)}"
            raise SceneError(f"{where}.prim: {prim_path}: no usable camera at time code {time} "
                             f"(field of view {fov:g} degrees from {lens}; position {position.tolist()})")
        keys.append({"frame": None if time is None else float(time) * float(fps) / tcps,
                     "position": position.tolist(), "look_at": look_at.tolist(), "up": up.tolist(),
                     "fov_deg": fov, "aperture": aperture})
    clip = cam.GetClippingRangeAttr()
    near, far = (float(x) * mpu for x in (clip.Get(times[0]) if times else clip.Get()))
    first = keys[0]
    out = {"name": name or prim.GetName(), "position": first["position"], "look_at": first["look_at"],
           "up": first["up"], "fov_deg": first["fov_deg"], "aperture": first["aperture"], "near": near,
           "far": far, "usd": {"file": str(path.resolve()), "prim": str(prim.GetPath()),
                               "sha256": file_digest(path)}}
    if len(keys) > 1:
        out["keyframes"] = [{k: v for k, v in key.items() if k != "aperture"} for key in keys]
    return out


def scene_camera_dicts(cameras, scene_path, fps):
    """Manifest dicts of a scene's ``[[cameras]]`` models: USD references read, the rest as given.

    ``cameras`` are foamfx.scene.cameras.Camera models; a ``usd.file`` is
    relative to the scene file's folder.
    """
    out = []
    for i, model in enumerate(cameras):
        spec = model.model_dump(mode="json")
        if model.usd is None:
            spec.pop("usd", None)
            out.append(spec)
            continue
        file = Path(model.usd.file)
        if not file.is_absolute():
            file = Path(scene_path).parent / file
        cam = read_usd_camera(file, model.usd.prim, fps, f"{scene_path}: cameras[{i}].usd", model.name)
        for key in ("resolution",):
            if spec.get(key) is not None:
                cam[key] = spec[key]
        out.append(cam)
    return out
