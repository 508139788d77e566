"""The settings of one foam pass: the scene's ``[foam]`` section, ``--set`` and CLI overrides.

Everything goes through the same pydantic schema as the scene file
(:class:`foamfx.scene.model.Scene`), so an override is checked exactly like the key
written in the file, and a bad one is a one-line error naming it::

    foamfx: error: --set foam.birth.gama=2: foam.birth.gama: unknown key
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from pydantic import ValidationError

from foamfx.core.errors import SceneError
from foamfx.scene.model import Scene, _describe, deep_merge, load


@dataclass(frozen=True)
class FoamSettings:
    """params : FoamSection; cameras : list of camera dicts from the scene (may be empty);
    scene_path : Path; preset : str or None; mask : absolute Path of the mask PNG or None;
    cache_precision : the scene's ``[cache] precision`` (how the foam frames are stored)."""

    params: object
    cameras: list
    scene_path: Path
    preset: Optional[str]
    mask: Optional[Path]
    cache_precision: str = "lossless"


def parse_set(text):
    """``"foam.birth.gamma=2.0"`` -> (["birth", "gamma"], 2.0); values are TOML, else plain strings."""
    key, sep, value = str(text).partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(f"--set {text}: expected KEY=VALUE, e.g. foam.birth.gamma=2.0")
    parts = key.split(".")
    if parts[0] != "foam" or len(parts) < 2 or not all(parts):
        raise SceneError(f"--set {text}: {key}: only foam.* keys can be set here")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # a bare word: a camera name, a file
    return parts[1:], parsed


def _nest(path, value):
    out = value
    for key in reversed(path):
        out = {key: out}
    return out


def load_settings(scene_path, preset=None, sets=(), gamma=None, beta=None, auto=None, mask=None,
                  camera=None):
    """:class:`FoamSettings` from a scene file, ``--set`` strings and the dedicated CLI options."""
    scene = load(scene_path, preset)
    overrides, sources = {}, []
    for text in sets:
        path, value = parse_set(text)
        overrides = deep_merge(overrides, _nest(path, value))
        sources.append((["foam"] + path, f"--set {text}"))
    cli = {("birth", "gamma"): ("--gamma", gamma), ("birth", "beta"): ("--beta", beta),
           ("birth", "auto"): ("--auto", auto), ("camera",): ("--camera", camera),
           ("birth", "mask"): ("--mask", None if mask is None else str(Path(mask).resolve()))}
    for path, (option, value) in cli.items():
        if value is not None:
            overrides = deep_merge(overrides, _nest(list(path), value))
            sources.append((["foam", *path], f"{option} {value}"))
    where = f"{scene.path}" + (f" [preset {preset}]" if preset else "")
    merged = deep_merge(scene.raw, {"foam": overrides}) if overrides else scene.raw
    try:
        model = Scene.model_validate(merged)
    except ValidationError as e:
        error = e.errors()[0]
        loc, msg = _describe(error)
        keys = [str(p) for p in error["loc"]]
        origin = next((src for path, src in sources if keys[:len(path)] == path or path[:len(keys)] == keys),
                      where)
        raise SceneError(f"{origin}: {loc}: {msg}") from None
    params = model.foam
    mask_path = None
    if params.birth.mask is not None:
        from_cli = mask is not None or any(path[:3] == ["foam", "birth", "mask"] for path, _ in sources)
        mask_path = Path(params.birth.mask) if from_cli else scene.resolve(params.birth.mask)
        mask_path = mask_path.resolve()
    from foamfx.world.camera_usd import scene_camera_dicts

    cameras = scene_camera_dicts(model.cameras, scene.path, model.scene.fps)
    return FoamSettings(params, cameras, scene.path, preset, mask_path, model.cache.precision)
