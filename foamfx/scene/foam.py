"""The scene's ``[foam]`` section: every setting of the foam pass, validated.

``[foam]`` holds what all stages share; ``[foam.birth]``, ``[foam.motion]`` and
``[foam.dissolution]`` belong to one stage each. docs/scene_format.md lists
every key with its unit and default. The water simulation never reads this
section (it is left out of the water cache's fingerprint), so changing foam
settings never asks for a re-simulation.
"""

from typing import Annotated, Literal, Optional

from pydantic import Field, model_validator

from foamfx.core.models import StrictModel as _Model  # strict types, no unknown keys, finite floats

# Bounds of the numeric keys: what physics allows with room to spare, and what float32 foam
# attributes and the loops of the pass can hold (issue 25). A value past one is refused by name
# before the pass starts, instead of overflowing or running for ever later.
MAX_ACCEL = 1e6  # m/s^2
MAX_CURVATURE = 1e6  # 1/m
MAX_FRAMES = 100_000
MAX_WEBER = 1e9
MAX_LENGTH = 1e3  # m
MAX_SPEED = 1e4  # m/s
MAX_RATE = 1e4  # 1/s (drags, pulls) or s of life per s (decays, gain)
MAX_LIFESPAN = 3600.0  # s: an hour, far past any shot
MAX_FRACTION = 1e9  # water-neighbour fractions (phi may exceed 1; 1e9 means "never", fig9_wave.toml)
MAX_INERTIA_FACTOR = 1.0  # m^2: k of I_f = k m, a radius of gyration of a metre
#: Steps of the curvature flow of Eq. (9): each smooths about one node further; more than the
#: widest projective space (16384 nodes) cannot change the map.
MAX_CURVATURE_ITERATIONS = 16384


# -- birth (paper §3.1) ---------------------------------------------------------------------------

#: Node rows of the paper's projective space (Table 1). Lengths given "per node" (depth_jump, the
#: step counts of old caches) are per node of this many rows: per 1/300 of the picture height.
REFERENCE_ROWS = 300


def _renamed(data, names):
    """``data`` (the raw section) with old key names moved to their new ones (a new one given wins)."""
    if not isinstance(data, dict) or not any(old in data for old in names):
        return data
    data = dict(data)
    for old, new in names.items():
        if old in data:
            value = data.pop(old)
            data.setdefault(new, value)
    return data

class BirthSection(_Model):
    """Where and how much foam is born (projection maps, regions, emission; docs/foam.md)."""

    # regions (Eqs. 6, 10)
    gamma: float = Field(4.0, ge=0, le=MAX_ACCEL)  # m/s^2, acceleration threshold of C = {d > gamma}
    beta: float = Field(10.0, ge=-MAX_CURVATURE, le=MAX_CURVATURE)  # 1/m, mean-curvature threshold of C* = {d > gamma and f > beta}
    auto: bool = False  # choose gamma and beta from the shot's own d and f (a query pass)
    auto_gamma_quantile: float = Field(0.5, gt=0, lt=1)  # gamma = this quantile of d over water nodes
    auto_beta_quantile: float = Field(0.9, gt=0, lt=1)  # beta = this quantile of f over C
    auto_gamma_min: float = Field(1.0, ge=0, le=MAX_ACCEL)  # m/s^2, auto never picks a lower gamma
    auto_frames: int = Field(12, ge=1, le=MAX_FRAMES)  # frames the query pass samples, evenly spread
    # emission (Weber number, docs/methods.md §1.2)
    rate: float = Field(1.0e5, ge=0, le=1.0e9)  # foam particles per m^2 (as seen by the camera) per s at Phi = 1
    weber_min: float = Field(12.0, ge=0, le=MAX_WEBER)  # Phi = 0 below (droplet break-up onset)
    weber_max: float = Field(600.0, gt=0, le=MAX_WEBER)  # Phi = 1 above
    weber_length: float = Field(0.01, ge=1e-9, le=MAX_LENGTH)  # m, the length L of We = rho |v|^2 L / sigma
    surface_tension: float = Field(0.0728, ge=1e-9, le=1e3)  # N/m, sigma (water at 20 C)
    mask: Optional[str] = None  # PNG scaling emission per pixel (white 1, black 0), scene-relative
    # maps (Eqs. 3-5, 9)
    splat_radius: float = Field(1.0, ge=1e-3, le=1e3)  # r of Eq. (3), in water particle radii
    # the curvature flow of Eq. (9) smooths over this length, as a fraction of the picture height
    # (4 nodes of the paper's 300 rows), whatever the node count: n = ceil((s N_y)^2 / tau) steps
    curvature_smoothing: float = Field(4.0 / 300.0, ge=0, le=0.25)
    curvature_step: float = Field(0.4, gt=0, le=0.5)  # largest tau of one flow step (stable <= 0.5)
    # a depth step between neighbouring nodes above this many water radii per 1/300 of the picture
    # height is an edge (a slope: the same surfaces are edges at any node count)
    depth_jump: float = Field(5.0, ge=1e-3, le=1e6)

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Caches written before the smoothing length: ``curvature_iterations`` n (the flow's steps
        whatever the node count) reads as the length those steps smooth over on 300 node rows."""
        if isinstance(data, dict) and "curvature_iterations" in data:
            data = dict(data)
            n = data.pop("curvature_iterations")
            if "curvature_smoothing" not in data and isinstance(n, int) and not isinstance(n, bool) and n >= 0:
                step = data.get("curvature_step", 0.4)
                step = step if isinstance(step, (int, float)) and 0 < step <= 0.5 else 0.4
                data["curvature_smoothing"] = (step * n) ** 0.5 / REFERENCE_ROWS
        return data

    @model_validator(mode="after")
    def _weber_range(self):
        if self.weber_max <= self.weber_min:
            raise ValueError("weber_max: must be greater than weber_min")
        return self


# -- motion (paper §3.2.2) ------------------------------------------------------------------------

#: The eigenvalue of an isotropic neighbourhood's P = sum_p W_pf (I - r r^T / |r|^2) in Eq. (15):
#: 2/3 in 3D. Solved implicitly, Eq. (15) moves the foam the share alpha lambda / (1 + alpha lambda)
#: of the way from the base velocity to the water's rigid motion, which saturates past alpha ~ 3.
ISOTROPIC_P = 2.0 / 3.0
#: Largest transfer_fraction: the one of alpha = 100, the schema's cap.
MAX_TRANSFER_FRACTION = 100.0 * ISOTROPIC_P / (1.0 + 100.0 * ISOTROPIC_P)


def alpha_of_transfer_fraction(fraction):
    """alpha of a transfer fraction f in [0, 1): f / (lambda (1 - f)), lambda = ISOTROPIC_P."""
    return float(fraction) / (ISOTROPIC_P * (1.0 - float(fraction)))


def transfer_fraction_of(alpha):
    """The transfer fraction alpha lambda / (1 + alpha lambda) of an alpha >= 0."""
    return float(alpha) * ISOTROPIC_P / (1.0 + float(alpha) * ISOTROPIC_P)


class MotionSection(_Model):
    """How foam moves: base advection, types, angular-momentum transfer (docs/foam_motion.md)."""

    # Eq. (15), solved implicitly (stable for any alpha >= 0; the velocity change is at most
    # sqrt(alpha)/2 times the rms rotational mismatch, so the range is capped where that bound
    # stops being useful)
    alpha: float = Field(10.0, ge=0, le=100)  # angular-momentum transfer constant of Eq. (15)
    # the same control on a scale that changes the look across its whole range: the share of the
    # way to the water's rigid motion (alpha = f / (2/3 (1 - f)); 0.5 -> 1.5, 0.9 -> 13.5); sets alpha
    transfer_fraction: Optional[float] = Field(None, ge=0, le=MAX_TRANSFER_FRACTION)
    wave_only: bool = False  # apply Eq. (15) to wave foam only: born in C* (birth_criterion 1; docs/foam_motion.md)
    tangential_surface: bool = True  # surface foam keeps only the tangential part of Eq. (15)
    support: float = Field(1.0, ge=0.05, le=4)  # h = support * dx, foam-water kernel radius (cells)
    # k in the paper's I_f = k m (m^2); default None: I_f = the water cache's particle_inertia
    inertia_factor: Optional[float] = Field(None, ge=1e-30, le=MAX_INERTIA_FACTOR)
    integrator: Literal["heun", "euler"] = "heun"  # heun: 2nd order (orbits keep their radius), 2 passes
    cfl: float = Field(1.0, ge=0.01, le=10)  # cells a foam or water particle may cross per substep
    min_substeps: int = Field(1, ge=1, le=64)
    max_substeps: int = Field(8, ge=1, le=64)
    # per_particle: each foam particle the substeps the water it can meet in the frame needs
    # (docs/foam_motion.md, "Substeps per particle"); frame: all of them the frame's fastest count
    substeps: Literal["per_particle", "frame"] = "per_particle"
    # types (re-evaluated every substep) by the water-neighbour fraction phi = sum w / w_full
    spray_fraction: float = Field(0.18, ge=0, le=MAX_FRACTION)  # phi below: spray (ballistic)
    bubble_fraction: float = Field(0.6, gt=0, le=MAX_FRACTION)  # phi above: bubble (buoyancy + drag)
    fast_speed: float = Field(1.0, ge=0, le=MAX_SPEED)  # m/s; surface foam on water this fast is fast_surface
    spray_drag: float = Field(0.0, ge=0, le=MAX_RATE)  # 1/s, air drag of spray
    bubble_buoyancy: float = Field(2.0, ge=0, le=1e3)  # k_b: buoyant acceleration = -k_b * gravity
    bubble_drag: float = Field(80.0, ge=0, le=MAX_RATE)  # 1/s, drag of bubbles towards the water velocity
    surface_hold: float = Field(5.0, ge=0, le=MAX_RATE)  # 1/s, pull of surface foam to phi = surface_level
    surface_level: float = Field(0.4, gt=0, lt=1)  # the neighbour fraction surface foam sits at

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Caches written before the fast_surface type was named: ``wave_speed`` is ``fast_speed``."""
        data = _renamed(data, {"wave_speed": "fast_speed"})
        if isinstance(data, dict) and data.get("transfer_fraction") is not None:
            f = data["transfer_fraction"]
            if isinstance(f, (int, float)) and not isinstance(f, bool) and 0 <= f <= MAX_TRANSFER_FRACTION:
                alpha = alpha_of_transfer_fraction(f)
                given = data.get("alpha")
                if given is not None and not (isinstance(given, (int, float)) and abs(given - alpha) <= 1e-9 *
                                              max(1.0, alpha)):
                    raise ValueError("alpha: give alpha or transfer_fraction, not both")
                data = {**data, "alpha": alpha}
        return data

    @model_validator(mode="after")
    def _ordered(self):
        if self.bubble_fraction <= self.spray_fraction:
            raise ValueError("bubble_fraction: must be greater than spray_fraction")
        if not self.spray_fraction < self.surface_level < self.bubble_fraction:
            raise ValueError("surface_level: must lie between spray_fraction and bubble_fraction")
        if self.max_substeps < self.min_substeps:
            raise ValueError("max_substeps: must be >= min_substeps")
        return self


# -- dissolution (paper §3.2.3) -------------------------------------------------------------------

class DissolutionSection(_Model):
    """How foam dies: lifespan from momentum, screen-density culling, opacity ramps."""

    lifespan_min: float = Field(2.0, gt=0, le=MAX_LIFESPAN)  # s, lifespan at birth of the weakest foam
    lifespan_max: float = Field(5.0, gt=0, le=MAX_LIFESPAN)  # s, at birth of the strongest; cap of the gain
    threshold: float = Field(0.0, ge=0, le=MAX_LIFESPAN)  # s, a particle whose lifespan falls below dies
    momentum_speed: float = Field(1.0, ge=1e-6, le=MAX_SPEED)  # m/s, speed at which the momentum gain saturates
    momentum_gain: float = Field(1.5, ge=0, le=MAX_RATE)  # s of life gained per s at momentum_speed or faster
    spray_decay: float = Field(1.0, ge=0, le=MAX_RATE)  # s of life lost per s, per type
    surface_decay: float = Field(1.0, ge=0)
    fast_surface_decay: float = Field(1.0, ge=0)
    bubble_decay: float = Field(1.0 / 3.0, ge=0, le=MAX_RATE)
    fade_in: float = Field(0.25, ge=0, le=MAX_LIFESPAN)  # s, opacity ramp after birth
    fade_out: float = Field(0.5, ge=0, le=MAX_LIFESPAN)  # s, opacity ramp before death (fading is irreversible)
    screen_density: float = Field(0.0, ge=0, le=1e6)  # foam particles per pixel above which foam is culled; 0 = off
    screen_cell: int = Field(4, ge=1, le=64)  # pixels, side of the culling cells

    @model_validator(mode="before")
    @classmethod
    def _legacy_keys(cls, data):
        """Caches written before the fast_surface type was named: ``wave_decay`` is its decay."""
        return _renamed(data, {"wave_decay": "fast_surface_decay"})

    @model_validator(mode="after")
    def _ordered(self):
        if self.lifespan_max < self.lifespan_min:
            raise ValueError("lifespan_max: must be >= lifespan_min")
        return self


#: Most curvature-flow steps (Eq. 9) per frame: the default is 40; 400 x 300 nodes smoothed over
#: the whole picture height (curvature_smoothing 0.25) would be 14 k.
MAX_CURVATURE_STEPS = 20000
#: [foam] keys that say how the pass runs, not what it computes (left out of its fingerprint).
RUN_SETTINGS = ("checkpoint_every", "diagnostics_every")


class FoamSection(_Model):
    """``[foam]``: the projective space and the shared settings of the foam pass."""

    camera: Optional[str] = None  # a [[cameras]] name; default: the first camera
    # N_x x N_y projective nodes
    nodes: list[Annotated[int, Field(ge=2, le=16384)]] = Field([400, 300], min_length=2, max_length=2)
    spacing: float = Field(2.0, ge=0.01, le=1024)  # h, pixels between projective nodes (image = nodes * h)
    seed: int = Field(0, ge=0, lt=2**63)
    particle_radius: Optional[float] = Field(None, gt=0, le=1e5)  # m, foam splat radius; default half the water's
    birth: BirthSection = BirthSection()
    motion: MotionSection = MotionSection()
    dissolution: DissolutionSection = DissolutionSection()
    # run settings (not part of the pass's fingerprint: a resumed pass may change them): a checkpoint
    # every n frames and the pass's last frame (a resume redoes at most n - 1 frames); the full
    # diagnostics (clumping, rotational energy, speed ratios: a sample and two neighbour searches
    # over all foam) every n frames and the last, the counts on every frame
    checkpoint_every: int = Field(1, ge=1, le=100000)  # frames
    diagnostics_every: int = Field(1, ge=1, le=100000)  # frames

    @model_validator(mode="after")
    def _curvature_steps(self):
        b = self.birth
        steps = (b.curvature_smoothing * self.nodes[1]) ** 2 / b.curvature_step  # flow_schedule's n
        if not steps <= MAX_CURVATURE_STEPS:
            raise ValueError(f"birth.curvature_smoothing: {b.curvature_smoothing:g} of {self.nodes[1]} node rows at "
                             f"birth.curvature_step {b.curvature_step:g} is {steps:.3g} flow steps per frame (at most "
                             f"{MAX_CURVATURE_STEPS}); lower it or foam.nodes, or raise birth.curvature_step")
        return self

    @model_validator(mode="after")
    def _image(self):
        for n, side in zip(self.nodes, ("width", "height")):
            if round(n * self.spacing) < 2:
                raise ValueError(f"spacing: nodes x spacing = {n} x {self.spacing:g} gives an image {side} of "
                                 f"{n * self.spacing:.3g} px; the projective space needs at least 2 px a side")
        return self
