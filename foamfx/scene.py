"""Scene files: declarative TOML, validated into typed, frozen models.

A scene is data, not code: sections ``[scene]``, ``[domain]``, ``[solver]``,
``[solver.pressure]``, ``[angular]``, ``[[fluids]]``, ``[[emitters]]``,
``[[colliders]]``, ``[[forces]]``, ``[[cameras]]``, ``[foam]``, ``[prescribed]``
and ``[presets.NAME]`` (partial overrides of any of the above, deep-merged;
arrays of tables are replaced whole). docs/scene_format.md lists every key with its default and unit.

Validation is pydantic's (strict types, unknown keys rejected); any problem
becomes a :class:`foamfx.errors.SceneError` with one line naming the file and
the dotted key, e.g. ``dam_break.toml: domain.resolution: must be > 0``.
"""

import copy
import tomllib
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from foamfx.errors import SceneError
from foamfx.foam.params import FoamSection

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
FrameRange = Annotated[list[int], Field(min_length=2, max_length=2)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


# -- shapes ---------------------------------------------------------------------------------------

class BoxShape(_Model):
    shape: Literal["box"]
    center: Vec3
    size: Vec3
    rotation: Vec3 = [0.0, 0.0, 0.0]  # Euler XYZ, degrees

    @model_validator(mode="after")
    def _positive(self):
        if min(self.size) <= 0:
            raise ValueError("size: every component must be > 0")
        return self


class SphereShape(_Model):
    shape: Literal["sphere"]
    center: Vec3
    radius: float = Field(gt=0)


class CylinderShape(_Model):
    shape: Literal["cylinder"]
    center: Vec3
    radius: float = Field(gt=0)
    height: float = Field(gt=0)
    axis: Vec3 = [0.0, 1.0, 0.0]


class MeshShape(_Model):
    shape: Literal["mesh"]
    file: str  # OBJ / STL / PLY, relative to the scene file
    translate: Vec3 = [0.0, 0.0, 0.0]
    rotate: Vec3 = [0.0, 0.0, 0.0]  # Euler XYZ, degrees
    scale: float = Field(1.0, gt=0)


Shape = Annotated[Union[BoxShape, SphereShape, CylinderShape, MeshShape], Field(discriminator="shape")]
VolumeShape = Annotated[Union[BoxShape, SphereShape, CylinderShape], Field(discriminator="shape")]


class Motion(_Model):
    """Rigid motion: translation plus rotation about a pivot (defaults to the shape centre)."""

    linear_velocity: Vec3 = [0.0, 0.0, 0.0]  # m/s
    angular_velocity: Vec3 = [0.0, 0.0, 0.0]  # rad/s, axis * rate
    pivot: Optional[Vec3] = None  # m
    ramp_time: float = Field(0.0, ge=0)  # s, speeds ramp from 0
    start_time: float = 0.0  # s
    end_time: Optional[float] = None  # s; None = never stops


# -- sections -------------------------------------------------------------------------------------

class SceneSection(_Model):
    name: str
    description: str = ""
    fps: float = Field(24.0, gt=0)
    frames: FrameRange = [1, 48]  # inclusive; the first frame is the initial state
    seed: int = 0

    @model_validator(mode="after")
    def _order(self):
        if self.frames[1] < self.frames[0]:
            raise ValueError("frames: end before start")
        return self


class DomainSection(_Model):
    origin: Vec3 = [0.0, 0.0, 0.0]  # m
    size: Vec3 = [1.0, 1.0, 1.0]  # m
    resolution: int = Field(64, gt=0, le=2048)  # cells along the longest side
    dim: Literal[2, 3] = 3

    @model_validator(mode="after")
    def _positive(self):
        if min(self.size[:2] if self.dim == 2 else self.size) <= 0:
            raise ValueError("size: every component must be > 0")
        return self


class PressureSection(_Model):
    tolerance: float = Field(1e-6, gt=0, lt=1)  # max|residual| / max|rhs|
    max_iterations: int = Field(500, gt=0)
    preconditioner: Literal["mic0", "jacobi"] = "mic0"


class SolverSection(_Model):
    transfer: Literal["apic", "flip"] = "apic"
    flip_ratio: float = Field(0.0, ge=0, le=1)  # share of FLIP's incremental update in the velocity
    cfl: float = Field(5.0, gt=0)
    min_substeps: int = Field(1, ge=1)
    max_substeps: int = Field(12, ge=1)  # docs/solver.md, "max_substeps": the measurements behind 12
    particles_per_cell: Literal[8] = 8
    seed_jitter: float = Field(0.3, ge=0, le=1)  # random offset, as a fraction of a cell octant
    gravity: Vec3 = [0.0, -9.81, 0.0]  # m/s^2
    density: float = Field(1000.0, gt=0)  # kg/m^3
    advection: Literal["rk2", "euler"] = "rk2"
    separation: bool = True  # spread particles packed into overfull cells (keeps volume)
    # restore the particle density each substep: "density" moves particles by a second
    # Poisson solve, "divergence" asks the pressure solve for outflow, "none" leaves it
    volume_correction: Literal["density", "divergence", "none"] = "density"
    pressure: PressureSection = PressureSection()
    # how often `foamfx sim` checkpoints (run settings: not part of the cache fingerprint)
    checkpoint_every: int = Field(10, ge=1)  # frames
    checkpoint_seconds: float = Field(300.0, ge=0)  # wall-clock seconds since the last one; 0 = off

    @model_validator(mode="after")
    def _substeps(self):
        if self.max_substeps < self.min_substeps:
            raise ValueError("max_substeps: smaller than min_substeps")
        return self


#: The smallest ``angular.inertia_factor`` accepted, per inertia model (k is
#: dimensionless for "scaled", m^2 for "paper"). Below it omega = L / I of an
#: ordinary flow is over 10^5 times the flow's rotation rate, of no use to the
#: foam pass, and the feedback already hands each neighbour pair its whole spin
#: per substep, so the water stops depending on k. Every accepted value is
#: stable: the feedback exchange cannot add energy (foamfx/kernels/spin_feedback.py).
MIN_INERTIA_FACTOR = {"scaled": 1e-6, "paper": 1e-10}


class AngularSection(_Model):
    enabled: bool = True
    source: Literal["torque", "apic"] = "torque"
    method: Literal["grid", "exact"] = "grid"
    support: float = Field(2.0, gt=0)  # kernel support in cells (h = support * dx)
    # moment of inertia of a particle: "scaled" I = k m h^2 (omega independent of dx),
    # "paper" I = k m (the paper's Eq. 13, omega falls as dx^2)
    inertia: Literal["scaled", "paper"] = "scaled"
    # k; None: calibrated (scaled: 1/6 for grid, 2/11 for exact, 1/5 for exact in 2D; paper: 1/30 m^2)
    inertia_factor: Optional[float] = Field(None, gt=0)
    damping: float = Field(0.0, ge=0)  # 1/s
    feedback: bool = False  # spin and flow exchange angular momentum (paper Fig. 5a)
    feedback_rate: float = Field(10.0, ge=0)  # 1/s, how fast neighbours are turned toward their spin

    @model_validator(mode="after")
    def _inertia_and_feedback(self):
        floor = MIN_INERTIA_FACTOR[self.inertia]
        if self.inertia_factor is not None and self.inertia_factor < floor:
            raise ValueError(f"inertia_factor: must be >= {floor:g} with inertia = "
                             f"{self.inertia!r} (below it omega is meaningless and the water "
                             f"no longer depends on it), got {self.inertia_factor:g}")
        if self.feedback and self.enabled and self.source != "torque":
            raise ValueError('feedback: needs source = "torque" (with "apic" omega is the '
                             "flow's own rotation: there is no spin to exchange)")
        return self


class FluidBlock(_Model):
    """Water present at the first frame."""

    volume: VolumeShape
    velocity: Vec3 = [0.0, 0.0, 0.0]  # m/s
    angular_velocity: Vec3 = [0.0, 0.0, 0.0]  # rad/s, rigid spin about the volume's centre
    omega: Optional[Vec3] = None  # initial particle angular velocity (rad/s); default: none


class Emitter(_Model):
    """Adds water inside ``volume`` on a frame range, moving at ``velocity``."""

    name: str = ""
    volume: VolumeShape
    velocity: Vec3 = [0.0, 0.0, 0.0]  # m/s in the emitter's frame (rotates with it)
    frames: FrameRange = [1, 1_000_000]  # inclusive
    motion: Optional[Motion] = None


class Collider(_Model):
    name: str = ""
    solid: Shape
    motion: Optional[Motion] = None
    invert: bool = False  # solid outside the shape (a container)
    friction: float = Field(0.0, ge=0, le=1)


class GravityForce(_Model):
    type: Literal["uniform"]
    acceleration: Vec3  # m/s^2, added to the solver's gravity


class TornadoForce(_Model):
    """A swirl about ``axis`` through ``center``: tangential, inward and updraft acceleration.

    Each component (m/s^2) falls off as ``r/radius`` inside and ``radius/r``
    outside the core radius, and the strength ramps from 0 at ``start_time`` to
    full at ``start_time + ramp_time``.
    """

    type: Literal["tornado"]
    center: Vec3
    axis: Vec3 = [0.0, 1.0, 0.0]
    radius: float = Field(gt=0)  # m, core radius
    tangential: float = 0.0  # m/s^2, positive = counter-clockwise seen from +axis
    inward: float = 0.0  # m/s^2 toward the axis
    updraft: float = 0.0  # m/s^2 along the axis
    start_time: float = 0.0  # s
    ramp_time: float = Field(0.0, ge=0)  # s

    @model_validator(mode="after")
    def _axis(self):
        if sum(a * a for a in self.axis) == 0.0:
            raise ValueError("axis: must not be the zero vector")
        return self


Force = Annotated[Union[GravityForce, TornadoForce], Field(discriminator="type")]


class CameraKey(_Model):
    """One camera keyframe: any pose value given here replaces the camera's at ``frame``."""

    frame: float
    position: Optional[Vec3] = None  # m
    look_at: Optional[Vec3] = None  # m
    rotation: Optional[Vec3] = None  # Euler XYZ degrees
    up: Optional[Vec3] = None
    fov_deg: Optional[float] = Field(None, gt=0, lt=180)
    focal_length: Optional[float] = Field(None, gt=0)  # mm
    aperture: Optional[float] = Field(None, gt=0)  # mm, vertical


class Camera(_Model):
    """A pinhole camera (foamfx.camera): look_at or rotation, fov_deg or focal_length + aperture."""

    name: str
    position: Vec3
    look_at: Optional[Vec3] = None  # m; required unless rotation is given
    rotation: Optional[Vec3] = None  # Euler XYZ degrees of a camera looking down its -z
    up: Vec3 = [0.0, 1.0, 0.0]
    fov_deg: float = Field(45.0, gt=0, lt=180)  # vertical
    focal_length: Optional[float] = Field(None, gt=0)  # mm; with aperture, replaces fov_deg
    aperture: Optional[float] = Field(None, gt=0)  # mm, vertical film aperture (default 24)
    near: float = Field(0.01, gt=0)  # m
    far: float = Field(1.0e4, gt=0)  # m
    resolution: Optional[Annotated[list[int], Field(min_length=2, max_length=2)]] = None  # px
    keyframes: list[CameraKey] = []

    @model_validator(mode="after")
    def _orientation(self):
        if self.look_at is None and self.rotation is None:
            raise ValueError("look_at: required (or give rotation)")
        if self.far <= self.near:
            raise ValueError("far: must be greater than near")
        if self.resolution is not None and min(self.resolution) < 1:
            raise ValueError("resolution: must be [width, height] > 0")
        return self


class PrescribedSection(_Model):
    """``[prescribed]``: water moved by a formula instead of the solver (foamfx/prescribed.py).

    ``kind = "wave"`` is the paper's Eq. (17): ``particles`` water particles on
    a line, ``x_i0 = origin[0] + i * spacing``, moving as
    ``x_i = x_i0 + speed t``, ``y_i = origin[1] + amplitude sin(2 pi x_i / wavelength)
    cos(2 pi frequency t)``, each with an angular velocity about z drawn
    uniformly in ``[-omega_max, omega_max]`` (seeded by ``scene.seed``) and held.
    """

    kind: Literal["wave"]
    particles: int = Field(100, ge=1, le=10_000_000)
    origin: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.0, 0.0]  # m: x of particle 0, rest y
    spacing: float = Field(0.1, gt=0)  # m, between neighbours at t = 0
    speed: float = 0.5  # m/s, v0x: the line travels along +x
    amplitude: float = Field(0.3, ge=0)  # m, y0
    wavelength: float = Field(2.0, gt=0)  # m, lambda0
    frequency: float = Field(0.5, ge=0)  # Hz, f0
    omega_max: float = Field(6.283185307179586, ge=0)  # rad/s, bound of the random, held omega_z


class Scene(_Model):
    scene: SceneSection
    domain: DomainSection = DomainSection()
    solver: SolverSection = SolverSection()
    angular: AngularSection = AngularSection()
    fluids: list[FluidBlock] = []
    emitters: list[Emitter] = []
    colliders: list[Collider] = []
    forces: list[Force] = []
    cameras: list[Camera] = []
    foam: FoamSection = FoamSection()
    prescribed: Optional[PrescribedSection] = None  # None: the FLIP solver moves the water

    @field_validator("prescribed")
    @classmethod
    def _prescribed_alone(cls, value, info):
        if value is not None:
            for key in ("fluids", "emitters"):
                if info.data.get(key):
                    raise ValueError(f"cannot be combined with [[{key}]]: prescribed water is the only water")
        return value


# -- loading --------------------------------------------------------------------------------------

def deep_merge(base, override):
    """``base`` with ``override``'s tables merged in recursively; other values replace."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _describe(error):
    loc = ".".join(str(p) for p in error["loc"] if not str(p).startswith(("BoxShape", "function-")))
    kind = error["type"]
    if kind == "extra_forbidden":
        return loc, "unknown key"
    if kind == "missing":
        return loc, "required key is missing"
    msg = error["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if kind in ("union_tag_invalid",):
        msg = f"unknown kind {error['input'].get('shape') or error['input'].get('type')!r}" if isinstance(
            error.get("input"), dict) else msg
    return loc, msg


class LoadedScene:
    """A validated scene plus where it came from."""

    def __init__(self, model, path, preset, raw, presets=()):
        self.model = model
        self.path = Path(path)
        self.preset = preset
        self.raw = raw  # the merged dict that was validated
        self.presets = tuple(presets)  # names of the file's [presets.NAME] tables

    def resolve(self, relative):
        """A path from the scene file, relative to its folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)

    def __getattr__(self, name):
        return getattr(self.model, name)


def load(path, preset=None):
    """Read, merge ``preset`` and validate a scene file; :class:`SceneError` on any problem."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except IsADirectoryError:
        raise SceneError(f"{path}: is a directory, not a scene file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: not valid TOML ({e})") from None
    presets = raw.pop("presets", {})
    if not isinstance(presets, dict):
        raise SceneError(f"{path}: presets: must be a table of [presets.NAME] tables")
    merged = raw
    if preset is not None:
        if preset not in presets:
            names = ", ".join(sorted(presets)) or "none"
            raise SceneError(f"{path}: presets.{preset}: no such preset (available: {names})")
        merged = deep_merge(raw, presets[preset])
    where = f"{path}" + (f" [preset {preset}]" if preset else "")
    try:
        model = Scene.model_validate(merged)
    except ValidationError as e:
        loc, msg = _describe(e.errors()[0])
        raise SceneError(f"{where}: {loc}: {msg}") from None
    for name, section in presets.items():
        try:
            Scene.model_validate(deep_merge(raw, section))
        except ValidationError as e:
            loc, msg = _describe(e.errors()[0])
            raise SceneError(f"{path}: presets.{name}.{loc}: {msg}") from None
    scene = LoadedScene(model, path, preset, merged, sorted(presets))
    for i, collider in enumerate(model.colliders):
        if isinstance(collider.solid, MeshShape) and not scene.resolve(collider.solid.file).is_file():
            raise SceneError(f"{where}: colliders.{i}.solid.file: mesh file "
                             f"{scene.resolve(collider.solid.file)} not found")
    return scene
