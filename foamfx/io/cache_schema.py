"""What a cache's ``manifest.json`` and a frame's ``__meta__`` must hold, checked on open.

A cache may come from anywhere (another machine, a hand edit, a disk that
filled up), so :mod:`foamfx.io.cache` validates both against these pydantic
models before any reader uses a value: a wrong type, a missing field, a NaN
or a negative size is one line naming the file and the dotted field
(CacheError, exit status 2), never a traceback later in the foam pass, an
exporter or the renderer. Fields the readers do not use pass through
unchecked (``extra="allow"``), so newer writers can add some; the ones
checked are those readers rely on (docs/cache_format.md lists them).

The frame header check (:func:`check_frame_members`) reads only each
array's ``.npy`` header inside the zip: a header claiming 10^12 rows, a
dtype other than the manifest's or a length other than the frame's
``count`` is refused before numpy allocates anything.
"""

import math
import zipfile
import tokenize
import zlib
from typing import Annotated, Literal, Optional

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StrictInt, ValidationError

from foamfx.core.errors import CacheError


#: What numpy and zipfile raise on a damaged .npz (a flipped byte, a torn or foreign file); readers
#: of frames, checkpoints and import states turn exactly these into CacheError. numpy parses a
#: member's .npy header with the tokenizer: a flipped quote there is a TokenError.
BROKEN_FILE_ERRORS = (zipfile.BadZipFile, zlib.error, NotImplementedError, ValueError, OSError, EOFError,
                      KeyError, RecursionError, UnicodeDecodeError, SyntaxError, tokenize.TokenError)


def _finite(value):
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value}")
    return value


Finite = Annotated[float, AfterValidator(_finite)]
Positive = Annotated[float, Field(gt=0), AfterValidator(_finite)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]

#: Array element types a cache attribute may have (numpy names).
DTYPES = ("float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "bool")


#: Cell sizes (m) a cache may record: below a micrometre or above a thousand kilometres no
#: writer of foamfx produces one, and the exporters' index transforms are singular in float32.
MIN_DX = 1e-6
MAX_DX = 1e6


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)


class AttributeSpec(_Open):
    dtype: Literal[DTYPES]
    components: StrictInt = Field(ge=1, le=16)
    units: str = ""
    description: str = ""


class Domain(_Open):
    origin: Vec3
    size: Annotated[list[Positive], Field(min_length=3, max_length=3)]
    resolution: Annotated[list[Annotated[StrictInt, Field(ge=1)]], Field(min_length=3, max_length=3)]


class Manifest(_Open):
    format_version: StrictInt
    kind: Optional[str] = None
    fps: Annotated[float, Field(gt=0), AfterValidator(_finite)]
    dx: Annotated[float, Field(ge=MIN_DX, le=MAX_DX), AfterValidator(_finite)]
    dim: Optional[Literal[2, 3]] = None
    frame_start: Optional[StrictInt] = None
    frame_end: Optional[StrictInt] = None
    domain: Optional[Domain] = None
    particle_radius: Optional[Positive] = None
    particle_volume: Optional[Positive] = None
    particle_mass: Optional[Positive] = None
    particle_inertia: Optional[Annotated[float, Field(ge=0), AfterValidator(_finite)]] = None
    up_axis: Optional[Literal["Y", "Z"]] = None
    meters_per_unit: Optional[Positive] = None
    cameras: Optional[list[dict]] = None
    scene: Optional[dict] = None
    parameters: Optional[dict] = None
    water: Optional[dict] = None
    attributes: dict[str, AttributeSpec]


class FrameMeta(_Open):
    frame: StrictInt
    count: StrictInt = Field(ge=0)
    time: Optional[Finite] = None


def _first_error(error, where):
    e = error.errors()[0]
    loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith(("function-", "lax-")))
    msg = "required field is missing" if e["type"] == "missing" else e["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    elif e["type"] != "missing" and not isinstance(e.get("input"), (dict, list)):
        msg += f", got {repr(e.get('input'))[:40]}"
    return CacheError(f"{where}: {loc or 'top level'}: {msg}")


def validate_manifest(data, where):
    """Check a parsed manifest; CacheError naming ``where`` and the field when it is unusable."""
    if not isinstance(data, dict):
        raise CacheError(f"{where}: top level: a manifest is a JSON object, got {type(data).__name__}")
    try:
        model = Manifest.model_validate(data)  # strict: "30" is no fps, 3.0 no int; 30 is a float
    except ValidationError as e:
        raise _first_error(e, where) from None
    if model.frame_start is not None and model.frame_end is not None and model.frame_start > model.frame_end:
        raise CacheError(f"{where}: frame_end: {model.frame_end} is before frame_start {model.frame_start}")
    for name, kind in (("id", "iu"), ("position", "f")):
        spec = model.attributes.get(name)
        if spec is None:
            raise CacheError(f"{where}: attributes.{name}: required attribute is missing")
        if np.dtype(spec.dtype).kind not in kind:
            raise CacheError(f"{where}: attributes.{name}.dtype: {spec.dtype} is not "
                             f"{'an integer' if name == 'id' else 'a float'} type")
    return model


def validate_frame_meta(data, where):
    """Check a frame's ``__meta__``; CacheError naming the frame file and the field."""
    if not isinstance(data, dict):
        raise CacheError(f"{where}: __meta__: a JSON object, got {type(data).__name__}")
    try:
        return FrameMeta.model_validate(data)
    except ValidationError as e:
        raise _first_error(e, f"{where}: __meta__") from None


def check_frame_members(zf, attributes, count, where):
    """Every declared attribute's ``.npy`` header in the open zip ``zf`` against the manifest and ``count``.

    ``attributes`` maps names to foamfx.io.cache.Attribute. Reads headers only.
    """
    for name, spec in attributes.items():
        member = f"{name}.npy"
        try:
            info = zf.getinfo(member)
            with zf.open(member) as f:
                version = np.lib.format.read_magic(f)
                read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                        else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read(f)
                header = f.tell()
        except KeyError:
            continue  # a missing attribute has its own message
        except BROKEN_FILE_ERRORS as e:
            raise CacheError(f"{where}: attribute {name!r}: unreadable array header ({e})") from None
        expected = spec.shape(count)
        if dtype != np.dtype(spec.dtype) or tuple(shape) != expected:
            raise CacheError(f"{where}: attribute {name!r}: {dtype} {tuple(shape)} in the file, the manifest "
                             f"and __meta__.count say {spec.dtype} {expected}")
        if info.file_size != header + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize:
            raise CacheError(f"{where}: attribute {name!r}: {info.file_size - header} bytes of data for "
                             f"{tuple(shape)} {dtype} (truncated or padded)")


# -- resume state: what a rerun reads back before it goes on -------------------------------------

Digest = Annotated[str, Field(min_length=1, max_length=64)]
FrameKey = Annotated[str, Field(pattern=r"^-?[0-9]{1,9}$")]


class FoamWater(_Open):
    """A foam manifest's ``water``: the water cache it read and each frame's digest."""

    path: str
    frames: dict[FrameKey, Digest]
    fingerprint: Optional[str] = None
    manifest_fingerprint: Optional[str] = None


class FoamResume(_Open):
    """The fields of a foam manifest a resumed pass reuses (foamfx.foam.run)."""

    fingerprint: str
    water: FoamWater
    diagnostics: dict[FrameKey, dict] = {}
    auto: Optional[dict] = None


def _validate(model, data, where, what):
    if not isinstance(data, dict):
        raise CacheError(f"{where}: top level: {what} is a JSON object, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise _first_error(e, where) from None


def validate_foam_resume(data, where):
    """Check the resumable part of a foam manifest; CacheError naming ``where`` and the field."""
    return _validate(FoamResume, data, where, "a foam manifest")


def foam_water_path(manifest, where):
    """The water cache path a foam manifest names (``water.path``), or None; CacheError if it is no path."""
    water = manifest.get("water")
    if water is None:
        return None
    if not isinstance(water, dict):
        raise CacheError(f"{where}: water: a JSON object, got {type(water).__name__}")
    path = water.get("path")
    if path is not None and (not isinstance(path, str) or not path or "\0" in path):
        raise CacheError(f"{where}: water.path: a folder path (a string), got {repr(path)[:40]}")
    return path


class CheckpointMeta(_Open):
    """A foam checkpoint's ``meta`` (foamfx.foam.checkpoint)."""

    frame: StrictInt
    next_id: StrictInt = Field(ge=0, lt=2**62)
    fingerprint: str
    rng: dict


def validate_checkpoint_meta(data, where):
    return _validate(CheckpointMeta, data, f"{where}: meta", "a checkpoint's meta")


class ImportParticles(_Open):
    """``import.particles`` of an imported water manifest: what the rerun derives with."""

    dx: Positive
    h: Positive
    radius: Positive
    volume: Positive
    mass: Positive
    inertia: Positive


class ImportSpacing(_Open):
    spacing: Positive


class ImportSection(_Open):
    """``import`` of an imported water manifest (foamfx.importer.run)."""

    spacing: ImportSpacing
    particles: ImportParticles
    id_matching: dict = {}


def validate_import_resume(data, where):
    """Check the ``import`` section a resumed import reuses; CacheError naming ``where`` and the field."""
    if not isinstance(data, dict) or not isinstance(data.get("import"), dict):
        got = type(data.get("import")).__name__ if isinstance(data, dict) else type(data).__name__
        raise CacheError(f"{where}: import: a JSON object, got {got}")
    try:
        return ImportSection.model_validate(data["import"])
    except ValidationError as e:
        error = _first_error(e, where)
        raise CacheError(str(error).replace(f"{where}: ", f"{where}: import.", 1)) from None


def check_import_state(arrays, where):
    """The arrays of an ``import_state.npz``: kinds and shapes, before any is used (CacheError)."""
    scalars = {"frame": "iu", "next_id": "iu"}
    for name, kinds in scalars.items():
        a = arrays.get(name)
        if a is None:
            raise CacheError(f"{where}: {name}: missing")
        if a.shape != () or a.dtype.kind not in kinds:
            raise CacheError(f"{where}: {name}: an integer scalar, got {a.dtype} {a.shape}")
    n = None
    for name, (kinds, trailing) in {"ids": ("iu", ()), "x": ("f", (3,)), "v": ("f", (3,)), "pred_v": ("f", (3,)),
                                    "L": ("f", (3,)), "lower": ("f", None), "upper": ("f", None)}.items():
        a = arrays.get(name)
        if a is None:
            raise CacheError(f"{where}: {name}: missing")
        if a.dtype.kind not in kinds:
            raise CacheError(f"{where}: {name}: dtype {a.dtype}")
        if trailing is None:
            ok = a.shape == (3,)
        else:
            n = a.shape[0] if n is None and a.ndim >= 1 else n
            ok = a.ndim == 1 + len(trailing) and a.shape[1:] == trailing and a.shape[0] == n
        if not ok:
            raise CacheError(f"{where}: {name}: shape {a.shape}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise CacheError(f"{where}: {name}: NaN/Inf values")
