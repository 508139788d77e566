"""``foamfx scenes``: the built-in scenes of houdini_style_scenes/ with their descriptions and presets."""

import json
import sys

from foamfx.scene.library import SCENES_DIR, builtin_scenes


def register(sub):
    p = sub.add_parser("scenes", help="list the built-in scenes (name, presets, description)",
                       description=f"List the scene files in {SCENES_DIR.name}/ with their one-line "
                                   "descriptions and presets. Each loads and validates as it is listed.")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=_run)


def _run(args):
    scenes = builtin_scenes()
    if args.json:
        print(json.dumps(scenes, indent=2))
        return 0
    presets = {s["name"]: "[" + ", ".join(s["presets"]) + "]" for s in scenes}
    width = max(len(s["name"]) for s in scenes)
    pwidth = max(len(p) for p in presets.values())
    for s in scenes:
        print(f"{s['name']:<{width}}  {presets[s['name']]:<{pwidth}}  {s['description']}")
    print(f"({len(scenes)} scenes in {SCENES_DIR})", file=sys.stderr)
    return 0
