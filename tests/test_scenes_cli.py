"""``foamfx scenes`` lists every built-in scene, each valid, described and with a tiny preset."""

import json

from helpers import SCENES, foamfx_cli


def test_every_builtin_scene_is_listed_valid_and_described():
    result = foamfx_cli("scenes", "--json")
    assert result.returncode == 0, result.stderr
    listed = json.loads(result.stdout)
    files = sorted(SCENES.glob("*.toml"))
    assert [entry["path"] for entry in listed] == [str(p) for p in files]
    for entry in listed:
        assert entry["description"].strip(), entry["path"]
        assert "tiny" in entry["presets"], entry["path"]  # every scene runs in seconds for tests
    names = {entry["name"] for entry in listed}
    assert {"dam_break", "rotating_emitter", "two_boxes", "tornado", "u_corridor"} <= names
    table = foamfx_cli("scenes")
    assert table.returncode == 0 and len(table.stdout.splitlines()) == len(files)
