"""Scene files: declarative TOML, validated into typed, frozen models.

A scene is data, not code: sections ``[scene]``, ``[domain]``, ``[solver]``,
``[solver.pressure]``, ``[angular]``, ``[[fluids]]``, ``[[emitters]]``,
``[[colliders]]``, ``[[forces]]``, ``[[cameras]]``, ``[foam]``, ``[export]``,
``[render]``, ``[prescribed]`` and ``[presets.NAME]`` (partial overrides of any of the
above, deep-merged; arrays of tables are replaced whole). docs/scene_format.md lists every key with its default and unit.
The shape and motion models live in foamfx/scene/shapes.py, the cameras in
foamfx/scene/cameras.py; this module re-exports them.

Validation is pydantic's (strict types, unknown keys rejected, every float
finite and inside the bounds of foamfx/core/models.py); the base file and every
preset merged onto it are validated, so a bad base value hidden by a preset is
still an error. Any problem becomes a :class:`foamfx.core.errors.SceneError` with
one line naming the file and the dotted key, e.g. ``dam_break.toml:
domain.resolution: must be > 0``.
"""

import copy
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

from pydantic import Field, ValidationError, field_validator, model_validator

from foamfx.core.errors import SceneError
from foamfx.scene.foam import FoamSection
from foamfx.scene.storage import CacheSection
from foamfx.scene.outputs import ExportSection, RenderSection
from foamfx.scene.cameras import Camera, CameraKey  # noqa: F401 - part of this module's schema
from foamfx.scene.shapes import (BoxShape, CylinderShape, EmitterShape, MeshShape, Motion, Shape,  # noqa: F401
                                 SphereShape, UsdShape, VolumeShape, require_nonzero, require_ordered_frames)
from foamfx.core.models import (MAX_ACCEL, MAX_COORD, Accel3, Finite, Frame, Length, Point3, Rate3, Size3,
                           StrictModel as _Model, Time, Vec3, Velocity3, describe, read_toml)

FrameRange = Annotated[list[Frame], Field(min_length=2, max_length=2)]  # [first, last], 0..999999
#: An emitter's active frames: any non-negative numbers (the default runs "for ever").
EmitFrames = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2, max_length=2)]
Accel = Annotated[Finite, Field(ge=-MAX_ACCEL, le=MAX_ACCEL)]


# -- sections -------------------------------------------------------------------------------------

class SceneSection(_Model):
    name: str
    description: str = ""
    fps: Finite = Field(24.0, ge=1e-9, le=1e6)
    frames: FrameRange = [1, 48]  # inclusive; the first frame is the initial state
    seed: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _order(self):
        require_ordered_frames(self.frames)
        return self


class DomainSection(_Model):
    origin: Point3 = [0.0, 0.0, 0.0]  # m
    size: Size3 = [1.0, 1.0, 1.0]  # m
    resolution: int = Field(64, gt=0, le=2048)  # cells along the longest side (memory: foamfx/solver/preflight.py)
    dim: Literal[2, 3] = 3

    @model_validator(mode="after")
    def _inside(self):
        for axis, (o, s) in enumerate(zip(self.origin, self.size)):
            if abs(o + s) > MAX_COORD:
                raise ValueError(f"size: origin + size reaches {o + s:g} m on axis {axis} "
                                 f"(limit +-{MAX_COORD:g} m)")
        return self


class PressureSection(_Model):
    # max|residual| / max|rhs|; below 1e-12 float64 round-off is larger than the target
    tolerance: Finite = Field(1e-6, ge=1e-12, lt=1)
    max_iterations: int = Field(500, gt=0, le=1_000_000)
    # "mg": multigrid V-cycle, iterations nearly flat in the grid size (docs/pressure.md)
    preconditioner: Literal["mg", "mic0", "jacobi"] = "mic0"
    # "particles": each face has the density of the particles P2G put on it (rho * weight / 8),
    # so the pressure force neither makes momentum nor angular momentum where the particle
    # density varies (clouds, Fig. 5); Jacobi-preconditioned; docs/pressure.md, "Face density"
    face_density: Literal["uniform", "particles"] = "uniform"


class SolverSection(_Model):
    transfer: Literal["apic", "flip"] = "apic"
    flip_ratio: Finite = Field(0.0, ge=0, le=1)  # share of FLIP's incremental update in the velocity
    # cells a particle may cross per substep; velocities are extrapolated ceil(cfl) + 2 cells past
    # the water, so a larger cfl costs memory and time for nothing
    cfl: Finite = Field(5.0, gt=0, le=50)
    min_substeps: int = Field(1, ge=1, le=10_000)
    max_substeps: int = Field(12, ge=1, le=10_000)  # docs/solver.md, "max_substeps": the measurements behind 12
    particles_per_cell: Literal[8] = 8
    seed_jitter: Finite = Field(0.3, ge=0, le=1)  # random offset, as a fraction of a cell octant
    gravity: Accel3 = [0.0, -9.81, 0.0]  # m/s^2
    density: Finite = Field(1000.0, gt=0, le=1e5)  # kg/m^3
    # "particle": x += dt v_p (keeps sum m x x v; docs/angular_momentum.md, "Fig. 5")
    advection: Literal["rk2", "euler", "particle"] = "rk2"
    separation: bool = True  # spread particles packed into overfull cells (keeps volume)
    # restore the particle density each substep: "density" moves particles by a second
    # Poisson solve, "divergence" asks the pressure solve for outflow, "none" leaves it
    volume_correction: Literal["density", "divergence", "none"] = "density"
    pressure: PressureSection = PressureSection()
    # how often `foamfx sim` checkpoints (run settings: not part of the cache fingerprint)
    checkpoint_every: int = Field(10, ge=1)  # frames
    checkpoint_seconds: Finite = Field(300.0, ge=0)  # wall-clock seconds since the last one; 0 = off

    @model_validator(mode="after")
    def _substeps(self):
        if self.max_substeps < self.min_substeps:
            raise ValueError("max_substeps: smaller than min_substeps")
        if self.pressure.face_density == "particles" and self.volume_correction == "density":
            raise ValueError('pressure.face_density: "particles" needs volume_correction "none" or '
                             '"divergence" (the density projection reuses the uniform system)')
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
    support: Finite = Field(2.0, gt=0, le=8)  # kernel support in cells (h = support * dx)
    # moment of inertia of a particle: "scaled" I = k m h^2 (omega independent of dx),
    # "paper" I = k m (the paper's Eq. 13, omega falls as dx^2)
    inertia: Literal["scaled", "paper"] = "scaled"
    # k; None: calibrated (scaled: 1/6 for grid, 2/11 for exact, 1/5 for exact in 2D; paper: 1/30 m^2)
    inertia_factor: Optional[Finite] = Field(None, gt=0, le=1e6)
    damping: Finite = Field(0.0, ge=0, le=1e6)  # 1/s
    feedback: bool = False  # spin and flow exchange angular momentum (paper Fig. 5a)
    feedback_rate: Finite = Field(10.0, ge=0, le=1e6)  # 1/s, how fast neighbours are turned toward their spin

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
    velocity: Velocity3 = [0.0, 0.0, 0.0]  # m/s
    angular_velocity: Rate3 = [0.0, 0.0, 0.0]  # rad/s, rigid spin about the volume's centre
    omega: Optional[Rate3] = None  # initial particle angular velocity (rad/s); default: none


class Emitter(_Model):
    """Adds water inside ``volume`` on a frame range, moving at ``velocity``."""

    name: str = ""
    volume: EmitterShape
    velocity: Velocity3 = [0.0, 0.0, 0.0]  # m/s in the emitter's frame (rotates with it)
    frames: EmitFrames = [1, 1_000_000]  # inclusive
    motion: Optional[Motion] = None

    @model_validator(mode="after")
    def _order(self):
        require_ordered_frames(self.frames)
        return self


class Collider(_Model):
    name: str = ""
    solid: Shape
    motion: Optional[Motion] = None  # with a "usd" solid: moves its first frame's pose, when the file has no animation
    invert: bool = False  # solid outside the shape (a container)
    friction: Finite = Field(0.0, ge=0, le=1)


class GravityForce(_Model):
    type: Literal["uniform"]
    acceleration: Accel3  # m/s^2, added to the solver's gravity


class TornadoForce(_Model):
    """A swirl about ``axis`` through ``center``: tangential, inward and updraft acceleration.

    Each component (m/s^2) falls off as ``r/radius`` inside and ``radius/r``
    outside the core radius, and the strength ramps from 0 at ``start_time`` to
    full at ``start_time + ramp_time``.
    """

    type: Literal["tornado"]
    center: Point3
    axis: Vec3 = [0.0, 1.0, 0.0]
    radius: Length  # m, core radius
    tangential: Accel = 0.0  # m/s^2, positive = counter-clockwise seen from +axis
    inward: Accel = 0.0  # m/s^2 toward the axis
    updraft: Accel = 0.0  # m/s^2 along the axis
    start_time: Time = 0.0  # s
    ramp_time: Time = Field(0.0, ge=0)  # s

    @model_validator(mode="after")
    def _axis(self):
        require_nonzero(self.axis, "axis")
        return self


Force = Annotated[Union[GravityForce, TornadoForce], Field(discriminator="type")]


class PrescribedSection(_Model):
    """``[prescribed]``: water moved by a formula instead of the solver (foamfx/solver/prescribed.py).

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
    export: ExportSection = ExportSection()  # run settings of `foamfx export` (foamfx/scene/outputs.py)
    render: RenderSection = RenderSection()  # and of `foamfx render`
    cache: CacheSection = CacheSection()  # how the caches are stored (foamfx/scene/storage.py)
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


_describe = describe  # the old name (foamfx.foam.settings imports it)


def _validate(data, where, prefix=""):
    try:
        return Scene.model_validate(data)
    except ValidationError as e:
        loc, msg = describe(e.errors()[0])
        raise SceneError(f"{where}: {prefix}{loc}: {msg}") from None


class LoadedScene:
    """A validated scene plus where it came from."""

    def __init__(self, model, path, preset, raw, presets=()):
        self.model = model
        self.path = Path(path)
        self.preset = preset
        self.raw = raw  # the merged dict that was validated
        self.presets = tuple(presets)  # names of the file's [presets.NAME] tables

    @property
    def label(self):
        """How messages name this scene: its file, and the preset if one was chosen."""
        return f"{self.path}" + (f" [preset {self.preset}]" if self.preset else "")

    def resolve(self, relative):
        """A path from the scene file, relative to its folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)

    def __getattr__(self, name):
        return getattr(self.model, name)


def load(path, preset=None):
    """Read, merge ``preset`` and validate a scene file; :class:`SceneError` on any problem.

    The base file is validated on its own, then merged with each of its
    presets and validated again: every value of the file is checked, also
    one that the chosen preset overrides.
    """
    path = Path(path)
    raw = read_toml(path)
    presets = raw.pop("presets", {})
    if not isinstance(presets, dict):
        raise SceneError(f"{path}: presets: must be a table of [presets.NAME] tables")
    for name, section in presets.items():
        if not isinstance(section, dict):
            raise SceneError(f"{path}: presets.{name}: must be a table ([presets.{name}]), "
                             f"got {type(section).__name__}")
    if preset is not None and preset not in presets:
        names = ", ".join(sorted(presets)) or "none"
        raise SceneError(f"{path}: presets.{preset}: no such preset (available: {names})")
    try:
        base = _validate(raw, path)
        merged_presets = {name: deep_merge(raw, section) for name, section in presets.items()}
    except RecursionError:
        raise SceneError(f"{path}: tables nested too deeply") from None
    merged = raw if preset is None else merged_presets[preset]
    where = f"{path}" + (f" [preset {preset}]" if preset else "")
    model = base if preset is None else _validate(merged, where)
    for name, other in merged_presets.items():
        if name != preset:
            _validate(other, path, f"presets.{name}.")
    scene = LoadedScene(model, path, preset, merged, sorted(presets))
    for i, collider in enumerate(model.colliders):
        if isinstance(collider.solid, MeshShape) and not scene.resolve(collider.solid.file).is_file():
            raise SceneError(f"{where}: colliders.{i}.solid.file: mesh file "
                             f"{scene.resolve(collider.solid.file)} not found")
    for key, shape in usd_shapes(model):
        if not scene.resolve(shape.file).is_file():
            raise SceneError(f"{where}: {key}.file: USD file {scene.resolve(shape.file)} not found")
    return scene


def usd_shapes(model):
    """(dotted key, UsdShape) of every USD solid and emitter volume of a Scene model, in order."""
    out = [(f"colliders.{i}.solid", c.solid) for i, c in enumerate(model.colliders)]
    out += [(f"emitters.{i}.volume", e.volume) for i, e in enumerate(model.emitters)]
    return [(key, shape) for key, shape in out if isinstance(shape, UsdShape)]
