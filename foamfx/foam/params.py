"""The scene's ``[foam]`` section: every setting of the foam pass, validated.

``[foam]`` holds what all stages share; ``[foam.birth]``, ``[foam.motion]`` and
``[foam.dissolution]`` belong to one stage each. docs/scene_format.md lists
every key with its unit and default. The water simulation never reads this
section (it is left out of the water cache's fingerprint), so changing foam
settings never asks for a re-simulation.
"""

from typing import Optional

from pydantic import BaseModel, ConfigDict, Field


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


# -- birth (paper §3.1) ---------------------------------------------------------------------------

class BirthSection(_Model):
    """Where and how much foam is born (projection maps, regions, emission)."""

    gamma: float = Field(1.0, ge=0)  # m/s^2, threshold on the acceleration map D (Eq. 6)
    beta: float = Field(0.1, ge=0)  # threshold on the curvature map F (Eq. 10)


# -- motion (paper §3.2.2) ------------------------------------------------------------------------

class MotionSection(_Model):
    """How foam moves: base advection, types, angular-momentum transfer."""

    alpha: float = Field(10.0, ge=0)  # angular-momentum transfer constant of Eq. (15)
    wave_only: bool = False  # apply Eq. (15) to wave foam only (paper §6)


# -- dissolution (paper §3.2.3) -------------------------------------------------------------------

class DissolutionSection(_Model):
    """How foam dies: lifespan, screen-density culling, opacity ramps."""

    lifespan_min: float = Field(2.0, gt=0)  # s
    lifespan_max: float = Field(5.0, gt=0)  # s


class FoamSection(_Model):
    """``[foam]``: the projective space and the shared settings of the foam pass."""

    camera: Optional[str] = None  # a [[cameras]] name; default: the first camera
    nodes: list[int] = Field([400, 300], min_length=2, max_length=2)  # N_x x N_y projective nodes
    spacing: float = Field(2.0, gt=0)  # h, pixels between projective nodes (image = nodes * h)
    seed: int = Field(0, ge=0)
    birth: BirthSection = BirthSection()
    motion: MotionSection = MotionSection()
    dissolution: DissolutionSection = DissolutionSection()
