"""Pinhole cameras and their OpenGL-style 4x4 matrices (paper §4).

A camera comes from the cache manifest's ``"cameras"`` list::

    {"name": "main", "position": [x, y, z], "look_at": [x, y, z],
     "up": [0, 1, 0], "fov_deg": 45.0}            # vertical field of view

or, when the manifest has none, from :func:`auto_camera`, which frames the
simulation domain. The matrices follow ``gluLookAt`` / ``gluPerspective``:
eye space looks down ``-z`` with ``+y`` up, clip = ``P @ V @ (x, y, z, 1)``,
and the clip ``w`` of a point is its distance in front of the camera along the
view axis (metres), the depth the renderer sorts by.
"""

import math
from dataclasses import dataclass

import numpy as np

from foamfx.errors import FoamfxError

#: Default clipping planes in metres (a manifest camera may give "near"/"far").
DEFAULT_NEAR = 0.01
DEFAULT_FAR = 1.0e4


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. Lengths in metres, ``fov_deg`` vertical in degrees."""

    name: str
    position: tuple
    look_at: tuple
    up: tuple
    fov_deg: float
    near: float = DEFAULT_NEAR
    far: float = DEFAULT_FAR

    def view_matrix(self):
        """World -> eye (4, 4) float64, as ``gluLookAt``."""
        return look_at_matrix(self.position, self.look_at, self.up)

    def projection_matrix(self, aspect):
        """Eye -> clip (4, 4) float64, as ``gluPerspective``; ``aspect`` = width / height."""
        return perspective_matrix(self.fov_deg, aspect, self.near, self.far)

    def view_projection(self, width, height):
        """World -> clip (4, 4) float64 for an image of ``width`` x ``height`` pixels."""
        return self.projection_matrix(width / height) @ self.view_matrix()

    def focal_pixels(self, height):
        """Pixels per unit of (eye-space x or y) / depth: ``height / (2 tan(fov / 2))``."""
        return 0.5 * height / math.tan(math.radians(self.fov_deg) / 2.0)


def look_at_matrix(eye, target, up):
    """(4, 4) float64 view matrix: camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    norm = np.linalg.norm(forward)
    if norm == 0.0:
        raise ValueError("camera position equals look_at")
    forward /= norm
    side = np.cross(forward, up)
    if np.linalg.norm(side) < 1e-12:
        raise ValueError("camera up is parallel to the view direction")
    side /= np.linalg.norm(side)
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective_matrix(fov_deg, aspect, near, far):
    """(4, 4) float64 projection matrix; ``fov_deg`` vertical, depth maps to NDC z in [-1, 1]."""
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    proj = np.zeros((4, 4))
    proj[0, 0] = f / aspect
    proj[1, 1] = f
    proj[2, 2] = (far + near) / (near - far)
    proj[2, 3] = 2.0 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj


def _vector(value, where):
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise FoamfxError(f"{where}: expected three numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise FoamfxError(f"{where}: expected three finite numbers, got {value!r}")
    return v


def camera_from_dict(spec, where):
    """A :class:`Camera` from one manifest entry; errors name ``where`` (e.g. ``manifest.json: cameras[0]``)."""
    if not isinstance(spec, dict):
        raise FoamfxError(f"{where}: expected an object with name, position, look_at, up, fov_deg")
    for key in ("position", "look_at"):
        if key not in spec:
            raise FoamfxError(f"{where}.{key}: missing")
    fov = spec.get("fov_deg", 45.0)
    if not isinstance(fov, (int, float)) or not 0.0 < fov < 180.0:
        raise FoamfxError(f"{where}.fov_deg: {fov!r} is not an angle in (0, 180) degrees")
    near = float(spec.get("near", DEFAULT_NEAR))
    far = float(spec.get("far", DEFAULT_FAR))
    if not 0.0 < near < far:
        raise FoamfxError(f"{where}.near/far: need 0 < near < far, got {near}, {far}")
    camera = Camera(str(spec.get("name", "camera")), _vector(spec["position"], f"{where}.position"),
                    _vector(spec["look_at"], f"{where}.look_at"),
                    _vector(spec.get("up", (0.0, 1.0, 0.0)), f"{where}.up"), float(fov), near, far)
    try:
        camera.view_matrix()
    except ValueError as e:
        raise FoamfxError(f"{where}: {e}") from None
    return camera


def auto_camera(lower, upper, aspect, up_axis="Y", fov_deg=40.0):
    """A camera framing the box ``lower``..``upper`` (metres) from a raised three-quarter view.

    The camera looks at the box centre from outside the bounding sphere, far
    enough that the sphere fits both the vertical and horizontal field of view.
    """
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    centre = 0.5 * (lower + upper)
    radius = max(0.5 * float(np.linalg.norm(upper - lower)), 1e-3)
    if str(up_axis).upper() == "Z":
        up, direction = np.array([0.0, 0.0, 1.0]), np.array([0.5, -1.0, 0.55])
    else:
        up, direction = np.array([0.0, 1.0, 0.0]), np.array([0.5, 0.55, 1.0])
    half_v = math.radians(fov_deg) / 2.0
    half_h = math.atan(math.tan(half_v) * aspect)
    distance = radius / math.sin(min(half_v, half_h))
    position = centre + distance * direction / np.linalg.norm(direction)
    near = max(DEFAULT_NEAR, 1e-3 * distance)
    return Camera("auto", tuple(position), tuple(centre), tuple(up), fov_deg, near,
                  max(DEFAULT_FAR, 10.0 * distance))


def select_camera(manifest, name=None, aspect=16 / 9, manifest_path="manifest.json", bounds=None):
    """The camera ``name`` from ``manifest["cameras"]`` (default: the first).

    With no cameras in the manifest, an automatic camera frames
    ``manifest["domain"]`` (``origin`` + ``size``), or ``bounds`` = (lower,
    upper) when the manifest has no domain either.
    """
    cameras = manifest.get("cameras") or []
    if not isinstance(cameras, list):
        raise FoamfxError(f"{manifest_path}: cameras: expected a list")
    if cameras:
        names = [str(c.get("name", f"camera{i}")) if isinstance(c, dict) else f"camera{i}"
                 for i, c in enumerate(cameras)]
        if name is None:
            index = 0
        elif name in names:
            index = names.index(name)
        else:
            raise FoamfxError(f"{manifest_path}: cameras: no camera named {name!r} (has: {', '.join(names)})")
        return camera_from_dict(cameras[index], f"{manifest_path}: cameras[{index}]")
    if name not in (None, "auto"):
        raise FoamfxError(f"{manifest_path}: cameras: no camera named {name!r} (the manifest has none; "
                          "use the automatic camera)")
    domain = manifest.get("domain")
    if isinstance(domain, dict) and "origin" in domain and "size" in domain:
        lower = np.asarray(_vector(domain["origin"], f"{manifest_path}: domain.origin"))
        upper = lower + np.asarray(_vector(domain["size"], f"{manifest_path}: domain.size"))
    elif bounds is not None:
        lower, upper = bounds
    else:
        raise FoamfxError(f"{manifest_path}: domain: missing, and there are no cameras to use instead")
    return auto_camera(lower, upper, aspect, manifest.get("up_axis", "Y"))
