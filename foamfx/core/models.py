"""Building blocks of the scene models (foamfx/scene/model.py, foamfx/scene/foam.py, foamfx/scene/outputs.py).

Every scene model derives from :class:`StrictModel`: unknown keys are
errors, types are strict (an integer is accepted for a float, nothing is
coerced from a string or a bool), and no float anywhere may be NaN or
infinite (``allow_inf_nan=False`` covers every float field and every float
inside a list, so ``fps = inf`` or ``gravity = [0, nan, 0]`` stop at the door
with the dotted key instead of reaching an integer conversion in the solver).

The bounds below are where a value stops being a scene and becomes a mistake:
they are far outside anything a shot uses, and inside what float64
arithmetic and the grid's int64 indexing handle exactly.
"""

import os
import re
import stat
import tomllib
from typing import Annotated

from pydantic import AllowInfNan, BaseModel, ConfigDict, Field

from foamfx.core.errors import SceneError

#: Largest |coordinate| (m) of a position, centre or translation: 1000 km. A dx of
#: 1e-6 m still has ~10 significant digits left next to it in float64.
MAX_COORD = 1.0e6
#: Largest length (m): domain sizes, shape sizes and radii.
MAX_LENGTH = 1.0e5
#: Largest speed (m/s) of a velocity given in a scene: 1000 km/s, far past anything water does.
MAX_SPEED = 1.0e6
#: Largest acceleration (m/s^2) of gravity or a force.
MAX_ACCEL = 1.0e6
#: Largest rate (rad/s) of an angular velocity.
MAX_RATE = 1.0e6
#: Largest time (s) of a start, end or ramp time: ~30 years.
MAX_TIME = 1.0e9
#: Frame numbers: the cache's file names hold six digits (frame_NNNNNN.npz).
MAX_FRAME = 999_999
#: Scene files above this size are not scenes (a scene is a few kB).
MAX_SCENE_BYTES = 16 << 20

Finite = Annotated[float, AllowInfNan(False)]
Coord = Annotated[float, AllowInfNan(False), Field(ge=-MAX_COORD, le=MAX_COORD)]
Length = Annotated[float, AllowInfNan(False), Field(gt=0, le=MAX_LENGTH)]
Time = Annotated[float, AllowInfNan(False), Field(ge=-MAX_TIME, le=MAX_TIME)]
Frame = Annotated[int, Field(ge=0, le=MAX_FRAME)]


def vec3(item=Finite):
    """A list of exactly three ``item`` values."""
    return Annotated[list[item], Field(min_length=3, max_length=3)]


Vec3 = vec3()
Point3 = vec3(Coord)  # m
Size3 = vec3(Length)  # m, every component > 0
Velocity3 = vec3(Annotated[float, AllowInfNan(False), Field(ge=-MAX_SPEED, le=MAX_SPEED)])  # m/s
Accel3 = vec3(Annotated[float, AllowInfNan(False), Field(ge=-MAX_ACCEL, le=MAX_ACCEL)])  # m/s^2
Rate3 = vec3(Annotated[float, AllowInfNan(False), Field(ge=-MAX_RATE, le=MAX_RATE)])  # rad/s
Angles3 = vec3(Annotated[float, AllowInfNan(False), Field(ge=-1e6, le=1e6)])  # degrees


class StrictModel(BaseModel):
    """Base of every scene model: strict types, no unknown keys, frozen, finite floats."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


# -- reading --------------------------------------------------------------------------------------

def read_toml(path):
    """The TOML table of the regular file ``path``; SceneError (one line) on anything else.

    The file is opened without blocking and checked to be a regular file
    before a byte is read, so a FIFO, a device or a symlink loop given as the
    scene is an error instead of a hang or a traceback.
    """
    from foamfx.core.paths import file_problem

    problem = file_problem(path)  # the one path check of every reader: no FIFO, directory or link loop
    if problem == "a directory, not a file":
        raise SceneError(f"{path}: is a directory, not a scene file")
    if problem is not None and problem != "no such file":
        raise SceneError(f"{path}: cannot open the scene file: {problem}")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except IsADirectoryError:
        raise SceneError(f"{path}: is a directory, not a scene file") from None
    except OSError as e:
        raise SceneError(f"{path}: cannot open the scene file: {e.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise SceneError(f"{path}: is a directory, not a scene file")
        if not stat.S_ISREG(info.st_mode):
            raise SceneError(f"{path}: not a regular file (a FIFO, socket or device): cannot be a scene")
        if info.st_size > MAX_SCENE_BYTES:
            raise SceneError(f"{path}: {info.st_size} bytes: too large for a scene file "
                             f"(limit {MAX_SCENE_BYTES >> 20} MiB)")
        try:
            data = f.read()
        except OSError as e:
            raise SceneError(f"{path}: cannot read the scene file: {e.strerror}") from None
    try:
        return tomllib.loads(data.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: not valid TOML ({e})") from None
    except RecursionError:
        raise SceneError(f"{path}: not valid TOML (tables or arrays nested too deeply)") from None


#: Tags of the discriminated unions: pydantic puts them in an error's location, a scene key never is one.
_UNION_TAGS = {"box", "sphere", "cylinder", "mesh", "usd", "uniform", "tornado"}
_KEY_PREFIX = re.compile(r"([A-Za-z_]\w*): (.*)", re.S)


def describe(error):
    """(dotted key, message) of a pydantic error; a validator's ``key: what`` extends the key."""
    parts = [str(p) for p in error["loc"] if str(p) not in _UNION_TAGS and not str(p).startswith("function-")]
    kind = error["type"]
    if kind == "extra_forbidden":
        return ".".join(parts), "unknown key"
    if kind == "missing":
        return ".".join(parts), "required key is missing"
    msg = error["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
        m = _KEY_PREFIX.fullmatch(msg)
        if m:
            parts.append(m.group(1))
            msg = m.group(2)
    if kind in ("union_tag_invalid",):
        msg = f"unknown kind {error['input'].get('shape') or error['input'].get('type')!r}" if isinstance(
            error.get("input"), dict) else msg
    if kind == "finite_number":
        msg = f"must be a finite number, got {error.get('input')!r}"
    return ".".join(parts), msg
