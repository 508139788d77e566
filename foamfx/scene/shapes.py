"""Scene models shared by several sections: shapes (fluids, emitters, colliders) and rigid motion.

Part of the scene schema (foamfx/scene/model.py re-exports every name); strict
pydantic models with finite, bounded floats (foamfx/core/models.py).
"""

from typing import Annotated, Literal, Optional, Union

from pydantic import Field, model_validator

from foamfx.core.models import (Angles3, Finite, Length, Point3, Rate3, Size3, StrictModel as _Model, Time, Vec3,
                           Velocity3)


def require_nonzero(vector, key):
    if not any(vector):
        raise ValueError(f"{key}: must not be the zero vector")


def require_ordered_frames(frames, key="frames"):
    if frames[1] < frames[0]:
        raise ValueError(f"{key}: [{frames[0]}, {frames[1]}] ends before it starts")


# -- shapes ---------------------------------------------------------------------------------------

class BoxShape(_Model):
    shape: Literal["box"]
    center: Point3
    size: Size3  # m, every component > 0
    rotation: Angles3 = [0.0, 0.0, 0.0]  # Euler XYZ, degrees


class SphereShape(_Model):
    shape: Literal["sphere"]
    center: Point3
    radius: Length


class CylinderShape(_Model):
    shape: Literal["cylinder"]
    center: Point3
    radius: Length
    height: Length
    axis: Vec3 = [0.0, 1.0, 0.0]

    @model_validator(mode="after")
    def _axis(self):
        require_nonzero(self.axis, "axis")
        return self


class MeshShape(_Model):
    shape: Literal["mesh"]
    file: str  # OBJ / STL / PLY, relative to the scene file
    translate: Point3 = [0.0, 0.0, 0.0]
    rotate: Angles3 = [0.0, 0.0, 0.0]  # Euler XYZ, degrees
    scale: Finite = Field(1.0, gt=0, le=1e4)


class UsdShape(_Model):
    """A UsdGeom.Mesh prim of a USD file, placed by its xform hierarchy (foamfx/world/usd_solids.py).

    Static, moved by time-sampled transforms, or deforming (time-sampled
    points): what the file holds decides. Units and up axis are the stage's.
    """

    shape: Literal["usd"]
    file: str  # .usd / .usda / .usdc / .usdz, relative to the scene file
    prim: str  # absolute path of a Mesh prim, e.g. "/set/hull"

    @model_validator(mode="after")
    def _prim(self):
        if not self.prim.startswith("/"):
            raise ValueError(f"prim: {self.prim!r} is not an absolute prim path (starts with /)")
        return self


Shape = Annotated[Union[BoxShape, SphereShape, CylinderShape, MeshShape, UsdShape], Field(discriminator="shape")]
VolumeShape = Annotated[Union[BoxShape, SphereShape, CylinderShape], Field(discriminator="shape")]
#: An emitter's volume: a built-in shape or a USD mesh prim.
EmitterShape = Annotated[Union[BoxShape, SphereShape, CylinderShape, UsdShape], Field(discriminator="shape")]


class Motion(_Model):
    """Rigid motion: translation plus rotation about a pivot (defaults to the shape centre)."""

    linear_velocity: Velocity3 = [0.0, 0.0, 0.0]  # m/s
    angular_velocity: Rate3 = [0.0, 0.0, 0.0]  # rad/s, axis * rate
    pivot: Optional[Point3] = None  # m
    ramp_time: Time = Field(0.0, ge=0)  # s, speeds ramp from 0
    start_time: Time = 0.0  # s
    end_time: Optional[Time] = None  # s; None = never stops

    @model_validator(mode="after")
    def _times(self):
        if self.end_time is not None and self.end_time < self.start_time:
            raise ValueError(f"end_time: {self.end_time:g} s is before start_time {self.start_time:g} s")
        return self
