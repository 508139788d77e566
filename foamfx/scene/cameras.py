"""Scene cameras: ``[[cameras]]`` and their keyframes (foamfx.world.camera builds the pinhole from them).

Part of the scene schema (foamfx/scene/model.py re-exports every name).
"""

from typing import Annotated, Optional

from pydantic import Field, model_validator

from foamfx.scene.shapes import require_nonzero
from foamfx.core.models import Angles3, Finite, Length, Point3, StrictModel as _Model, Vec3


class CameraKey(_Model):
    """One camera keyframe: any pose value given here replaces the camera's at ``frame``."""

    frame: Finite
    position: Optional[Point3] = None  # m
    look_at: Optional[Point3] = None  # m
    rotation: Optional[Angles3] = None  # Euler XYZ degrees
    up: Optional[Vec3] = None
    fov_deg: Optional[Finite] = Field(None, gt=0, lt=180)
    focal_length: Optional[Length] = None  # mm
    aperture: Optional[Length] = None  # mm, vertical

    @model_validator(mode="after")
    def _up(self):
        if self.up is not None:
            require_nonzero(self.up, "up")
        return self


class UsdCameraRef(_Model):
    """``usd = {file, prim}``: the camera is the UsdGeom.Camera ``prim`` of ``file`` (foamfx.world.camera_usd)."""

    file: str = Field(min_length=1)  # relative to the scene file's folder
    prim: str = Field(pattern=r"^/")  # absolute prim path, e.g. "/shot/cam"


#: Keys a camera read from USD takes from there, not from the scene file.
USD_CAMERA_KEYS = ("position", "look_at", "rotation", "fov_deg", "focal_length", "aperture", "near", "far",
                   "keyframes")


class Camera(_Model):
    """A pinhole camera (foamfx.world.camera): look_at or rotation, fov_deg or focal_length + aperture;
    or ``usd`` = a camera prim of a USD file (then only name and resolution besides)."""

    name: str
    usd: Optional[UsdCameraRef] = None
    position: Optional[Point3] = None  # m; required unless usd is given
    look_at: Optional[Point3] = None  # m; required unless rotation is given
    rotation: Optional[Angles3] = None  # Euler XYZ degrees of a camera looking down its -z
    up: Vec3 = [0.0, 1.0, 0.0]
    fov_deg: Finite = Field(45.0, gt=0, lt=180)  # vertical
    focal_length: Optional[Length] = None  # mm; with aperture, replaces fov_deg
    aperture: Optional[Length] = None  # mm, vertical film aperture (default 24)
    near: Length = 0.01  # m
    far: Finite = Field(1.0e4, gt=0, le=1e9)  # m
    resolution: Optional[Annotated[list[Annotated[int, Field(le=16384)]],
                                   Field(min_length=2, max_length=2)]] = None  # px
    keyframes: list[CameraKey] = []

    @model_validator(mode="after")
    def _orientation(self):
        if self.usd is not None:
            given = [k for k in USD_CAMERA_KEYS if getattr(self, k) != type(self).model_fields[k].default]
            if given:
                raise ValueError(f"{given[0]}: comes from the USD camera (usd.prim); give only name, usd "
                                 "and resolution")
            return self
        if self.position is None:
            raise ValueError("position: required (or give usd = {file, prim})")
        if self.look_at is None and self.rotation is None:
            raise ValueError("look_at: required (or give rotation)")
        require_nonzero(self.up, "up")
        if self.look_at is not None and self.rotation is None:
            f = [a - b for a, b in zip(self.look_at, self.position)]
            if not any(f):
                raise ValueError("look_at: is the camera position: the camera looks nowhere")
            u = self.up
            side = (f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0])
            if sum(c * c for c in side) <= 1e-24 * sum(c * c for c in f) * sum(c * c for c in u):
                raise ValueError("up: is parallel to the view direction (look_at - position)")
        if self.far <= self.near:
            raise ValueError("far: must be greater than near")
        if self.resolution is not None and min(self.resolution) < 1:
            raise ValueError("resolution: must be [width, height] > 0")
        return self
