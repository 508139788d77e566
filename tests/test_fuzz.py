"""Fuzz tier (issue 14): generated hostile scenes and corrupted caches through the real command line.

Hypothesis mutates a tiny valid scene (a value replaced by a wrong type,
NaN/Inf, a huge or negative number, a nested table; a key deleted or added;
the same inside a preset) and corrupts a tiny valid cache (manifest keys
removed or retyped, frame files truncated or swapped for a bare .npy), and
runs ``foamfx.cli.main`` in this process. Every example must end with exit
status 0, 2 or 3; a failure must print exactly one error line (warnings may
come before it) and no traceback; no temporary file (``.NAME.PID.tmp.EXT``,
foamfx.io.atomic) may be left, and every frame file a successful run leaves
must read back. An exception escaping ``main`` is a bug and fails the test
with Hypothesis' smallest example.

The default tier is bounded and deterministic (``derandomize``, a few dozen
examples, a few seconds). The long tier runs the same properties with many
more examples: ``FOAMFX_FUZZ_EXAMPLES=2000 pytest -m fuzz`` (README, the fuzz-tier paragraph under "Two commands").
"""

import copy
import json
import math
import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from foamfx.io import cache
from foamfx.cli.main import main

pytestmark = pytest.mark.fuzz

#: Examples per property: small by default (CI), large for the long tier.
EXAMPLES = int(os.environ.get("FOAMFX_FUZZ_EXAMPLES", "0")) or None
FUZZ = settings(max_examples=EXAMPLES or 25, deadline=None, derandomize=EXAMPLES is None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
                database=None)

#: 8^3 cells, ~500 particles, 2 frames: each simulated example costs well under 0.5 s once compiled.
TINY = """\
[scene]
name = "fuzz"
fps = 24.0
frames = [1, 2]
seed = 1

[domain]
origin = [0.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
resolution = 8

[solver]
cfl = 5.0
max_substeps = 4
gravity = [0.0, -9.81, 0.0]
pressure = { tolerance = 1e-5, max_iterations = 200 }

[angular]
enabled = true
damping = 0.0

[[fluids]]
volume = { shape = "box", center = [0.5, 0.15, 0.5], size = [1.0, 0.3, 1.0] }
velocity = [0.5, 0.0, 0.0]

[[colliders]]
solid = { shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.15 }
motion = { linear_velocity = [0.0, 0.0, 0.0], ramp_time = 0.1 }

[[emitters]]
volume = { shape = "sphere", center = [0.2, 0.7, 0.5], radius = 0.1 }
velocity = [0.0, -1.0, 0.0]
frames = [1, 2]

[[forces]]
type = "uniform"
acceleration = [0.1, 0.0, 0.0]

[[cameras]]
name = "main"
position = [0.5, 0.6, 2.5]
look_at = [0.5, 0.3, 0.5]

[foam]
nodes = [40, 30]

[render]
size = [32, 24]
"""
BASE = tomllib.loads(TINY)


# -- a TOML writer for generated scenes (inline tables only: any nesting, any value) -------------

def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def to_toml(scene):
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in scene.items())


def leaf_paths(value, prefix=()):
    """Every path (tuple of keys and indices) to a value inside ``value``, tables and lists included."""
    paths = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            paths += leaf_paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            paths += leaf_paths(v, prefix + (i,))
    return paths


PATHS = leaf_paths(BASE)

HOSTILE = st.sampled_from([
    float("nan"), float("inf"), float("-inf"), 1e300, -1e300, 1e-300, 0.0, -1.0, 0.5,
    -1, 0, 3, 2**63 - 1, -2**63, 10**6,
    True, "", "big", "ü" * 3, [], [1.0], [1.0, 2.0, 3.0, 4.0], ["a", "b", "c"], {}, {"x": {"y": {"z": 1}}},
])
MUTATION = st.sampled_from(["replace", "delete", "add_key", "table", "preset"])


def _parent(scene, path):
    node = scene
    for k in path[:-1]:
        node = node[k]
    return node


def mutate(scene, path, how, value):
    """``scene`` (a copy) with one mutation at ``path``."""
    scene = copy.deepcopy(scene)
    parent, key = _parent(scene, path), path[-1]
    if how == "replace":
        parent[key] = value
    elif how == "delete":
        del parent[key]
    elif how == "add_key":
        target = parent[key] if isinstance(parent[key], dict) else parent
        if isinstance(target, list):
            target.append(value)  # an extra element: a list of the wrong length
        else:
            target[f"extra_{len(path)}"] = value
    elif how == "table":
        parent[key] = {"nested": {"deeper": value}}
    elif how == "preset":  # the same replacement, hidden in a preset the run chooses
        preset = node = {}
        for k in path[:-1]:
            if isinstance(k, int):
                return scene  # arrays of tables are replaced whole by a preset: mutate the base instead
            node = node.setdefault(k, {})
        node[key] = value
        scene["presets"] = {"p": preset}
    return scene


def leftovers(folder):
    """Temporary files (foamfx.io.atomic's ``.NAME.PID.tmp.EXT``) under ``folder``."""
    return [p for p in Path(folder).rglob("*") if p.name.startswith(".") and ".tmp" in p.name]


def run_main(capsys, args):
    """(status, stderr lines) of foamfx.cli.main; an exception other than argparse's exit propagates."""
    try:
        status = main([str(a) for a in args])
    except SystemExit as e:  # argparse usage errors exit 2 through SystemExit
        status = e.code
    err = capsys.readouterr().err
    return status, err.strip().splitlines()


def assert_clean(status, lines, folder):
    assert status in (0, 2, 3), (status, lines)
    assert not any("Traceback" in line for line in lines), lines
    if status != 0:
        errors = [line for line in lines if "warning:" not in line]
        assert len(errors) == 1 and errors[0].startswith("foamfx: error: "), lines
    assert leftovers(folder) == []


# -- scenes -------------------------------------------------------------------------------------

@FUZZ
@given(path=st.sampled_from(PATHS), how=MUTATION, value=HOSTILE)
def test_mutated_scenes_exit_cleanly(capsys, path, how, value):
    scene = mutate(BASE, path, how, value)
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        file = Path(tmp) / "scene.toml"
        file.write_text(to_toml(scene))
        out = Path(tmp) / "out"
        preset = ["--preset", "p"] if "presets" in scene else []
        status, lines = run_main(capsys, ["sim", file, "--out", out, "--quiet", *preset])
        assert_clean(status, lines, tmp)
        water = out / "water"
        if status == 0:  # what a successful run leaves reads back, every frame of it
            c = cache.open(water)
            m = c.manifest
            assert list(c.frames) == list(range(m["frame_start"], m["frame_end"] + 1))
            for frame in c.frames:
                assert np.isfinite(c[frame]["position"]).all()
        elif (water / cache.MANIFEST).exists():  # a run stopped later keeps only complete files
            c = cache.open(water)
            assert len(c.frames) >= 1  # no manifest without a frame (it would block the corrected rerun)
            for frame in c.frames:
                assert c[frame]["position"].shape[1] == 3


def test_the_unmutated_fuzz_scene_runs(tmp_path, capsys):
    """The base of the mutations is valid: a mutation, not the base, is what the fuzz tests."""
    file = tmp_path / "scene.toml"
    file.write_text(to_toml(BASE))
    assert tomllib.loads(file.read_text()) == BASE
    status, lines = run_main(capsys, ["sim", file, "--out", tmp_path / "out", "--quiet"])
    assert status == 0, lines
    water = cache.open(tmp_path / "out" / "water")
    assert 100 < len(water[2]["id"]) < 5000


# -- caches -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_shot(tmp_path_factory):
    """A finished 2-frame water cache of the fuzz scene (simulated once per module)."""
    root = tmp_path_factory.mktemp("fuzz-shot")
    (root / "scene.toml").write_text(TINY)
    assert main(["sim", str(root / "scene.toml"), "--out", str(root / "shot"), "--quiet"]) == 0
    return root / "shot"


#: Manifest keys the readers use (docs/cache_format.md).
MANIFEST_KEYS = ["attributes", "kind", "fps", "frame_start", "frame_end", "dx", "dim", "domain",
                 "particle_radius", "particle_mass", "cameras", "fingerprint", "parameters"]
#: Corruptions today's readers already turn into one line (a torn file of any length).
TRUNCATIONS = st.one_of(
    st.tuples(st.just("truncate_frame"), st.sampled_from([1, 2]), st.floats(0.0, 0.999)),
    st.tuples(st.just("truncate_manifest"), st.just(None), st.floats(0.0, 0.999)),
)
#: Corruptions of content: the manifest and frame metadata schema of issue 14 item 5.
CONTENT = st.one_of(
    st.tuples(st.just("manifest_delete"), st.sampled_from(MANIFEST_KEYS), st.just(None)),
    st.tuples(st.just("manifest_retype"), st.sampled_from(MANIFEST_KEYS), HOSTILE),
    st.tuples(st.just("bare_npy"), st.sampled_from([1, 2]), st.just(None)),
)
READERS = st.sampled_from([["inspect"], ["inspect", "--json"], ["export", "--formats", "ply"]])


def corrupt(water, how, key, value):
    manifest = water / cache.MANIFEST
    if how.startswith("manifest"):
        data = json.loads(manifest.read_text())
        if how == "manifest_delete":
            data.pop(key, None)
        else:
            data[key] = value
        manifest.write_text(json.dumps(data))  # NaN / Infinity as Python's json writes them
    elif how == "truncate_frame":
        frame = water / cache.frame_filename(key)
        frame.write_bytes(frame.read_bytes()[:int(value * frame.stat().st_size)])
    elif how == "bare_npy":
        frame = water / cache.frame_filename(key)
        with open(frame, "wb") as f:
            np.save(f, np.zeros((4, 3), dtype=np.float32))
    elif how == "truncate_manifest":
        manifest.write_bytes(manifest.read_bytes()[:int(value * manifest.stat().st_size)])


def check_corrupted(capsys, shot_source, corruption, reader):
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        shot = Path(tmp) / "shot"
        shutil.copytree(shot_source, shot)
        corrupt(shot / "water", *corruption)
        status, lines = run_main(capsys, [reader[0], shot, *reader[1:]])
        assert_clean(status, lines, tmp)


@FUZZ
@given(corruption=TRUNCATIONS, reader=READERS)
def test_truncated_caches_exit_cleanly(capsys, tiny_shot, corruption, reader):
    check_corrupted(capsys, tiny_shot, corruption, reader)


@settings(FUZZ)
@given(corruption=CONTENT, reader=READERS)
def test_corrupted_manifests_and_frames_exit_cleanly(capsys, tiny_shot, corruption, reader):
    check_corrupted(capsys, tiny_shot, corruption, reader)
