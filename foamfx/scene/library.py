"""The scenes shipped with foamfx: houdini_style_scenes/ beside the package in a checkout."""

from pathlib import Path

#: The scene folder shipped with foamfx.
SCENES_DIR = Path(__file__).resolve().parents[2] / "houdini_style_scenes"


def builtin_scenes(folder=SCENES_DIR):
    """``[{"name", "path", "description", "presets"}]`` of every scene file in ``folder``, validated."""
    from foamfx.scene.model import load

    out = []
    for path in sorted(Path(folder).glob("*.toml")):
        scene = load(path)  # a broken built-in scene is an error, not a silent omission
        out.append({"name": scene.model.scene.name, "path": str(path), "presets": list(scene.presets),
                    "description": scene.model.scene.description})
    return out
