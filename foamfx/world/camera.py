"""Pinhole cameras and their OpenGL-convention 4x4 matrices (paper §3.1.1, §4).

One camera module for everything that looks at a shot: the renderer splats
through it and the foam pass builds its projective space (Eqs. 1-8) from it;
it imports neither. A camera comes from a scene's ``[[cameras]]`` table or a
cache manifest's ``"cameras"`` list::

    {"name": "main", "position": [x, y, z],
     "look_at": [x, y, z], "up": [0, 1, 0],     # or "rotation": [rx, ry, rz] (Euler XYZ, degrees)
     "fov_deg": 45.0,                            # vertical field of view, or
     "focal_length": 35.0, "aperture": 24.0,     # mm; aperture is the vertical film size
     "near": 0.01, "far": 1e4,                   # m
     "resolution": [1920, 1080],                 # optional image size, px
     "keyframes": [{"frame": 1, "position": [...]}, {"frame": 48, "position": [...]}]}

With neither look_at nor rotation the camera cannot be built; with no cameras
at all :func:`auto_camera` frames the simulation domain. The matrices follow
``gluLookAt`` / ``gluPerspective``: eye space looks down ``-z`` with ``+y`` up,
clip = ``P @ (x, y, z, 1)`` with ``P = projection @ view`` (the paper's P of
Eq. 1, whose inverse is the Q of Eq. 7), and the clip ``w`` of a point is its
distance in front of the camera along the view axis (metres).

A rotation is the camera-to-world rotation of a camera that looks down its
local ``-z`` with local ``+y`` up, Euler XYZ degrees as everywhere in foamfx
(``R = Rz @ Ry @ Rx``). Keyframes interpolate position, look_at / rotation,
up and field of view linearly in frame number and hold the end values outside
their range (:meth:`Camera.at_frame`).
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from foamfx.core.errors import FoamfxError

#: Default clipping planes in metres (a manifest camera may give "near"/"far").
DEFAULT_NEAR = 0.01
DEFAULT_FAR = 1.0e4
#: Vertical film aperture (mm) assumed when a focal length is given without one.
DEFAULT_APERTURE = 24.0


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. Lengths in metres, ``fov_deg`` vertical in degrees.

    ``look_at`` may be None when ``rotation`` (Euler XYZ degrees) orients the
    camera. ``resolution`` is an optional (width, height) image size in
    pixels. ``keyframes`` is a tuple of ``(frame, Camera)`` sorted by frame.
    """

    name: str
    position: tuple
    look_at: tuple
    up: tuple
    fov_deg: float
    near: float = DEFAULT_NEAR
    far: float = DEFAULT_FAR
    rotation: tuple = None
    resolution: tuple = None
    keyframes: tuple = ()
    aperture: float = None  # mm, vertical film size when the camera was given by focal length (USD export)
    #: where a camera read from USD came from: {"file", "prim", "sha256"} (foamfx.world.camera_usd)
    source: dict = field(default=None, compare=False, hash=False)

    def view_matrix(self):
        """World -> eye (4, 4) float64, as ``gluLookAt`` (or from ``rotation``)."""
        if self.look_at is None:
            return rotation_view_matrix(self.position, self.rotation)
        return look_at_matrix(self.position, self.look_at, self.up)

    def projection_matrix(self, aspect):
        """Eye -> clip (4, 4) float64, as ``gluPerspective``; ``aspect`` = width / height."""
        return perspective_matrix(self.fov_deg, aspect, self.near, self.far)

    def view_projection(self, width, height):
        """World -> clip (4, 4) float64 for an image of ``width`` x ``height`` pixels."""
        return self.projection_matrix(width / height) @ self.view_matrix()

    def projection(self, width, height):
        """The paper's P (Eq. 1): world -> clip, (4, 4) float64 (= :meth:`view_projection`)."""
        return self.view_projection(width, height)

    def inverse_projection(self, width, height):
        """The paper's Q = P^-1 (Eq. 7): clip -> world, (4, 4) float64."""
        return np.linalg.inv(self.view_projection(width, height))

    def focal_pixels(self, height):
        """Pixels per unit of (eye-space x or y) / depth: ``height / (2 tan(fov / 2))``."""
        return 0.5 * height / math.tan(math.radians(self.fov_deg) / 2.0)

    def at_frame(self, frame):
        """The camera at ``frame`` (float): keyframes interpolated linearly, ends held."""
        if not self.keyframes:
            return self
        frames = [k for k, _ in self.keyframes]
        if frame <= frames[0]:
            return self.keyframes[0][1]
        if frame >= frames[-1]:
            return self.keyframes[-1][1]
        i = int(np.searchsorted(frames, frame, side="right")) - 1
        (f0, a), (f1, b) = self.keyframes[i], self.keyframes[i + 1]
        t = (frame - f0) / (f1 - f0)

        def lerp(p, q):
            return None if p is None or q is None else tuple((1.0 - t) * x + t * y for x, y in zip(p, q))

        return replace(a, position=lerp(a.position, b.position), look_at=lerp(a.look_at, b.look_at),
                       rotation=lerp(a.rotation, b.rotation), up=lerp(a.up, b.up),
                       fov_deg=(1.0 - t) * a.fov_deg + t * b.fov_deg, keyframes=())

    def to_dict(self):
        """The manifest form of this camera (keyframes included), for :func:`camera_from_dict`."""
        out = {"name": self.name, "position": list(self.position), "up": list(self.up),
               "fov_deg": self.fov_deg, "near": self.near, "far": self.far}
        if self.look_at is not None:
            out["look_at"] = list(self.look_at)
        if self.rotation is not None:
            out["rotation"] = list(self.rotation)
        if self.resolution is not None:
            out["resolution"] = list(self.resolution)
        if self.aperture is not None:
            out["aperture"] = self.aperture
        if self.source is not None:
            out["usd"] = dict(self.source)
        if self.keyframes:
            out["keyframes"] = [dict(_key_dict(cam), frame=frame) for frame, cam in self.keyframes]
        return out


def _key_dict(cam):
    d = {"position": list(cam.position), "up": list(cam.up), "fov_deg": cam.fov_deg}
    if cam.look_at is not None:
        d["look_at"] = list(cam.look_at)
    if cam.rotation is not None:
        d["rotation"] = list(cam.rotation)
    return d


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


def rotation_view_matrix(eye, rotation_deg):
    """(4, 4) float64 view matrix of a camera at ``eye`` turned by Euler XYZ ``rotation_deg``."""
    from foamfx.world.colliders import euler_xyz_matrix

    to_world = euler_xyz_matrix(rotation_deg)
    view = np.eye(4)
    view[:3, :3] = to_world.T
    view[:3, 3] = -to_world.T @ np.asarray(eye, dtype=np.float64)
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


def _number(spec, key, where, default=None):
    value = spec.get(key)
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FoamfxError(f"{where}.{key}: expected a number, got {value!r}")
    return float(value)


def _fov(spec, where, default):
    """Vertical field of view in degrees from ``fov_deg`` or ``focal_length`` + ``aperture`` (mm)."""
    focal = _number(spec, "focal_length", where)
    if focal is not None:
        aperture = _number(spec, "aperture", where, DEFAULT_APERTURE)
        if not (focal > 0.0 and aperture > 0.0):
            raise FoamfxError(f"{where}.focal_length/aperture: must be > 0 mm, got {focal}, {aperture}")
        return math.degrees(2.0 * math.atan(0.5 * aperture / focal))
    fov = _number(spec, "fov_deg", where, default)
    if not 0.0 < fov < 180.0:
        raise FoamfxError(f"{where}.fov_deg: {fov!r} is not an angle in (0, 180) degrees")
    return fov


def _pose(spec, where, base=None):
    """(position, look_at, rotation, up, fov) of ``spec``; missing values come from ``base``.

    ``look_at`` wins over ``rotation`` when a table gives both; exactly one of
    the two returned is not None.
    """
    def get(key, fallback=None):
        value = spec.get(key)
        return _vector(value, f"{where}.{key}") if value is not None else fallback

    position = get("position", base.position if base else None)
    if position is None:
        raise FoamfxError(f"{where}.position: missing")
    look_at, rotation = get("look_at"), get("rotation")
    if look_at is not None:
        rotation = None
    elif rotation is None and base is not None:
        look_at, rotation = base.look_at, base.rotation
    elif rotation is None:
        raise FoamfxError(f"{where}.look_at: missing (give look_at or rotation)")
    up = get("up", base.up if base else (0.0, 1.0, 0.0))
    return position, look_at, rotation, up, _fov(spec, where, base.fov_deg if base else 45.0)


def camera_from_dict(spec, where):
    """A :class:`Camera` from one manifest or scene entry; errors name ``where`` (e.g. ``manifest.json: cameras[0]``)."""
    if not isinstance(spec, dict):
        raise FoamfxError(f"{where}: expected an object with name, position, look_at, up, fov_deg")
    position, look_at, rotation, up, fov = _pose(spec, where)
    near = _number(spec, "near", where, DEFAULT_NEAR)
    far = _number(spec, "far", where, DEFAULT_FAR)
    if not 0.0 < near < far:
        raise FoamfxError(f"{where}.near/far: need 0 < near < far, got {near}, {far}")
    resolution = spec.get("resolution")
    if resolution is not None:
        try:
            resolution = tuple(int(n) for n in resolution)
        except (TypeError, ValueError):
            resolution = ()
        if len(resolution) != 2 or min(resolution) < 1:
            raise FoamfxError(f"{where}.resolution: expected [width, height] in pixels, got {spec['resolution']!r}")
    aperture = _number(spec, "aperture", where)
    if aperture is not None and not aperture > 0.0:
        raise FoamfxError(f"{where}.aperture: must be > 0 mm, got {aperture}")
    if aperture is None and _number(spec, "focal_length", where) is not None:
        aperture = DEFAULT_APERTURE
    camera = Camera(str(spec.get("name", "camera")), position, look_at, up, fov, near, far, rotation,
                    resolution, aperture=aperture,
                    source=dict(spec["usd"]) if isinstance(spec.get("usd"), dict) else None)
    keys = spec.get("keyframes") or []
    if not isinstance(keys, list):
        raise FoamfxError(f"{where}.keyframes: expected a list of tables with a frame each")
    frames = []
    for i, key in enumerate(keys):
        kw = f"{where}.keyframes[{i}]"
        if not isinstance(key, dict) or _number(key, "frame", kw) is None:
            raise FoamfxError(f"{kw}.frame: missing")
        p, la, rot, u, f = _pose(key, kw, camera)
        frames.append((_number(key, "frame", kw), replace(camera, position=p, look_at=la, rotation=rot,
                                                          up=u, fov_deg=f)))
    frames.sort(key=lambda kf: kf[0])
    if len({f for f, _ in frames}) != len(frames):
        raise FoamfxError(f"{where}.keyframes: two keyframes share a frame")
    if frames:
        camera = replace(camera, keyframes=tuple(frames))
    for frame, cam in ((None, camera),) + tuple(frames):
        try:
            cam.view_matrix()
        except ValueError as e:
            raise FoamfxError(f"{where}" + ("" if frame is None else f".keyframes (frame {frame:g})")
                              + f": {e}") from None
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
