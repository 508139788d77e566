"""The scene's ``[export]`` and ``[render]`` sections: settings of the two output stages.

They are run settings, not simulation input: the water cache's fingerprint
leaves them out (foamfx.solver.manifest.fingerprint), so changing them never asks
for a re-simulation, and the foam pass never reads them. docs/scene_format.md
lists every key with its unit and default.

Who reads them:

* ``foamfx run`` passes the scene file's sections to its export and render
  stages (foamfx.pipeline.job.job);
* ``foamfx export DIR`` and ``foamfx render DIR`` take them from the shot's
  water manifest (its ``parameters``: the scene as it was last simulated),
  and every command-line option given overrides the value found there.
"""

from typing import Annotated, Literal, Optional

from pydantic import Field, ValidationError, field_validator

from foamfx.io.cache import MANIFEST
from foamfx.core.errors import CacheError
from foamfx.core.models import StrictModel as _Model  # strict types, no unknown keys, finite floats

EXPORT_FORMATS = ("usd", "vdb", "ply", "vtu")
#: ``[export] attributes`` by default: what renderers shade, fade and blur with (= the exporters'
#: layout.DEFAULT_ATTRIBUTES; docs/attributes.md)
DEFAULT_EXPORT_ATTRIBUTES = ("velocity", "omega", "foam_type", "lifespan", "age", "opacity")


class ExportSection(_Model):
    """``[export]``: what ``foamfx export`` writes (docs/exporting.md)."""

    # DIR/usd (point instancers + value-clip root), DIR/vdb, DIR/ply, DIR/vtu
    formats: list[Literal["usd", "vdb", "ply", "vtu"]] = Field(["usd", "vdb"], min_length=1)
    # UsdGeomPoints prims next to the point instancers: Blender reads primvars only from these
    points: bool = True
    # cache attributes that go to USD and VDB besides position and id; ["all"]: every one
    attributes: list[str] = Field(default_factory=lambda: list(DEFAULT_EXPORT_ATTRIBUTES), min_length=0)
    voxel_size: Optional[float] = Field(None, gt=0, le=1e5)  # m, VDB voxel size; None: the simulation's dx
    full_float: bool = False  # VDB float grids as 32-bit floats (default 16-bit halves)

    @field_validator("formats")
    @classmethod
    def _unique(cls, formats):
        if len(set(formats)) != len(formats):
            raise ValueError("a format is listed twice")
        return formats


Pixels = Annotated[int, Field(ge=1, le=16384)]
Unit = Annotated[float, Field(ge=0.0, le=1.0)]


class RenderSection(_Model):
    """``[render]``: how ``foamfx render`` draws the preview (docs/rendering.md)."""

    size: Annotated[list[Pixels], Field(min_length=2, max_length=2)] = [1280, 720]  # [width, height] px
    camera: Optional[str] = None  # a [[cameras]] name; None: the first camera (or automatic framing)
    color_by: Optional[str] = None  # type, lifespan, age, omega, speed, ... or any cache attribute
    range: Optional[Annotated[list[float], Field(min_length=2, max_length=2)]] = None  # [lo, hi] of color_by
    key: bool = True  # draw the colour key on color_by images
    alpha: float = Field(0.07, gt=0, le=1)  # splat alpha c_a of Eq. (16)
    footprint: Literal["fixed", "radius"] = "fixed"  # 3x3 pixels, or the projected particle radius
    radius: Optional[float] = Field(None, gt=0, le=1e5)  # m, for footprint "radius"; None: the manifest's
    background: Annotated[list[Unit], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]  # RGB, 0..1
    srgb: bool = False  # colours are linear: sRGB-encode the PNGs
    fps: Optional[float] = Field(None, gt=0, le=1000)  # MP4 frame rate; None: the cache's fps
    video: bool = True  # write preview.mp4
    sheet_max: int = Field(36, ge=1)  # most frames on contact_sheet.png

    @field_validator("range")
    @classmethod
    def _ordered(cls, lo_hi):
        if lo_hi is not None and not lo_hi[0] < lo_hi[1]:
            raise ValueError("must be [lo, hi] with lo < hi")
        return lo_hi


SECTIONS = {"export": ExportSection, "render": RenderSection}


def from_manifests(caches, name):
    """The ``[name]`` section recorded in the first of ``caches`` whose manifest has one.

    A water manifest records the whole scene under ``parameters``; a cache
    written before these sections existed (or a foam cache alone) gives the
    defaults. A recorded section that no longer validates is a CacheError
    naming the manifest and key.
    """
    model = SECTIONS[name]
    for cache in caches:
        recorded = (cache.manifest.get("parameters") or {}).get(name)
        if recorded is None:
            continue
        try:
            return model.model_validate(recorded)
        except ValidationError as e:
            error = e.errors()[0]
            loc = ".".join(str(p) for p in error["loc"])
            raise CacheError(f"{cache.folder / MANIFEST}: parameters.{name}.{loc}: "
                             f"{error['msg']}") from None
    return model()
