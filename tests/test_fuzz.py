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
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foamfx.io import cache
from foamfx.cli.main import main

import hostile_helpers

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

[export]
attributes = ["velocity", "omega"]

[cache]
precision = "quantized"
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


def run_main(capsys, args):
    """(status, stderr lines) of foamfx.cli.main; an exception other than argparse's exit propagates."""
    try:
        status = main([str(a) for a in args])
    except SystemExit as e:  # argparse usage errors exit 2 through SystemExit
        status = e.code
    err = capsys.readouterr().err
    return status, err.strip().splitlines()


def assert_clean(status, lines, folder):
    return hostile_helpers.assert_clean(status, lines, folder, manifests_alone=True)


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


# == issue 25: the stages after the simulation ====================================================
#
# Four more groups, each through the real command line under a time limit (tests/hostile_helpers.py:
# a hang fails the example): the foam pass with hostile settings and masks, foam caches and their
# resume state corrupted, import sources mutated, render and wedge options out of bounds. Every
# example must exit 0, 2 or 3 with one error line, leave no temporary and no manifest without
# frames; a mutation that is nonsense by construction must not exit 0. FOAMFX_FUZZ_LOG=FILE appends
# one line per example (group, status, nonsense) so a long run that is stopped still has its counts.

from hostile_helpers import (assert_clean as assert_clean_stage, bounded_main, edit_json, lattice,  # noqa: E402
                             png_header_claiming, write_ascii_ply, write_binary_ply, write_usd_points)

#: The later groups cost a foam pass or a render an example: fewer by default (a few seconds a group).
LATER = settings(FUZZ, max_examples=EXAMPLES or 8)


def _log(group, status, nonsense):
    path = os.environ.get("FOAMFX_FUZZ_LOG")
    if path:
        with open(path, "a") as f:
            f.write(f"{group} {status} {int(bool(nonsense))}\n")


def check_stage(capsys, group, args, folder, nonsense):
    status, lines = bounded_main(capsys, args)
    _log(group, status, nonsense)
    assert_clean_stage(status, lines, folder)
    if nonsense:
        assert status != 0, (args, lines)
    return status


@pytest.fixture(scope="module")
def foam_shot(tiny_shot, tmp_path_factory):
    """The fuzz water cache with a finished foam pass beside it (OUT/water, OUT/foam)."""
    root = tmp_path_factory.mktemp("fuzz-foam")
    shutil.copytree(tiny_shot, root / "shot")
    (root / "scene.toml").write_text(TINY)
    assert main(["foam", str(root / "scene.toml"), "--water", str(root / "shot"), "--out", str(root / "shot"),
                 "--quiet"]) == 0
    return root


def _foam_leaves():
    from foamfx.scene.foam import FoamSection

    def walk(model, prefix):
        for name, info in model.model_fields.items():
            sub = info.annotation
            if isinstance(sub, type) and hasattr(sub, "model_fields"):
                yield from walk(sub, prefix + [name])
            else:
                yield ".".join(prefix + [name])

    return sorted(walk(FoamSection, ["foam"]))


FOAM_KEYS = _foam_leaves()
#: TOML texts of hostile values for a --set (a bare word stays a string).
HOSTILE_TOML = st.sampled_from([
    "nan", "inf", "-inf", "1e300", "-1e300", "1e-300", "5e-324", "0", "-1", "0.5", "3", "1000000000",
    "9223372036854775807", "-9223372036854775808", "true", '""', '"x"', "[]", "[1.0]", "[16384, 16384]",
    "[2, 2]", "[1, 100000]", "{}", "{ a = 1 }", "x", "'" + "9" * 300 + "'",
])
SPECIAL_FILES = st.sampled_from(["fifo", "loop", "dangling", "directory", "bomb", "empty", "garbage"])


def _special(path, kind):
    """``path`` made into a hostile file of ``kind``; returns the path to give."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "loop":
        os.symlink(path.name, path)
    elif kind == "dangling":
        os.symlink("nowhere", path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "bomb":
        png_header_claiming(path, 30000, 30000)
    elif kind == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(b"\x89PNG garbage" * 7)
    return path


@LATER
@given(key=st.sampled_from(FOAM_KEYS), value=HOSTILE_TOML, mask=st.one_of(st.none(), SPECIAL_FILES),
       via=st.sampled_from(["--mask", "--set"]))
def test_fuzz_foam_settings(capsys, tiny_shot, key, value, mask, via):
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        tmp = Path(tmp)
        (tmp / "scene.toml").write_text(TINY)
        args = ["foam", tmp / "scene.toml", "--water", tiny_shot, "--out", tmp / "pass", "--quiet"]
        if mask is None:
            args += ["--set", f"{key}={value}"]
        else:
            path = _special(tmp / "mask.png", mask)
            args += ["--mask", path] if via == "--mask" else ["--set", f"foam.birth.mask={json.dumps(str(path))}"]
        status = check_stage(capsys, "foam_settings", args, tmp, nonsense=mask is not None)
        if status == 0:  # what a finished pass leaves reads back
            foam = cache.open(tmp / "pass", "foam")
            assert foam.frames == [1, 2]
            for f in foam.frames:
                assert np.isfinite(foam[f]["position"]).all()


FOAM_CACHE_CORRUPTIONS = st.one_of(
    st.tuples(st.just("flip"), st.sampled_from(["water/frame_000002.npz", "foam/frame_000001.npz",
                                                "foam/frame_000002.npz", "foam/manifest.json"]),
              st.floats(0.0, 0.999)),
    st.tuples(st.just("flip_checkpoint"), st.just(None), st.floats(0.0, 0.999)),
    st.tuples(st.just("manifest"), st.sampled_from(["water", "water.frames", "water.path", "diagnostics",
                                                    "fingerprint", "auto", "frame_start", "dx", "cameras"]),
              HOSTILE),
    st.tuples(st.just("meta"), st.sampled_from(["frame", "next_id", "fingerprint", "rng", "whole"]), HOSTILE),
    st.tuples(st.just("special"), st.sampled_from(["foam/frame_000002.npz", "water/frame_000001.npz",
                                                   "foam/checkpoints", "foam/manifest.json"]), SPECIAL_FILES),
)
FOAM_READERS = st.sampled_from(["inspect", "export", "render", "resume"])


def _corrupt_foam(shot, how, key, value):
    if how == "flip":
        path = shot / key
        data = bytearray(path.read_bytes())
        data[int(value * len(data))] ^= 0xFF
        path.write_bytes(bytes(data))
    elif how == "flip_checkpoint":
        path = sorted((shot / "foam" / "checkpoints").glob("*.npz"))[-1]
        data = bytearray(path.read_bytes())
        data[int(value * len(data))] ^= 0xFF
        path.write_bytes(bytes(data))
        (shot / "foam" / "frame_000002.npz").unlink()  # resume reads the checkpoint of frame 1 ... or 2
    elif how == "manifest":
        def edit(m):
            node, parts = m, key.split(".")
            for p in parts[:-1]:
                node = node.get(p) if isinstance(node.get(p), dict) else node.setdefault(p, {})
            node[parts[-1]] = value
        edit_json(shot / "foam" / "manifest.json", edit)
    elif how == "meta":
        folder = shot / "foam" / "checkpoints"
        for path in folder.glob("*.npz"):
            with np.load(path) as z:
                arrays = {k: z[k] for k in z.files}
            meta = json.loads(str(arrays["meta"]))
            meta = value if key == "whole" else {**meta, key: value}
            arrays["meta"] = np.array(json.dumps(meta))
            with open(path, "wb") as f:
                np.savez(f, **arrays)
        (shot / "foam" / "frame_000002.npz").unlink()
    else:
        path = shot / key
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
        _special(path, value)


@LATER
@given(corruption=FOAM_CACHE_CORRUPTIONS, reader=FOAM_READERS)
def test_fuzz_foam_caches(capsys, foam_shot, corruption, reader):
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        tmp = Path(tmp)
        shot = tmp / "shot"
        shutil.copytree(foam_shot / "shot", shot, symlinks=True)
        _corrupt_foam(shot, *corruption)
        args = {"inspect": ["inspect", shot],
                "export": ["export", shot, "--ply", "--out", tmp / "exported", "--quiet"],
                "render": ["render", shot, "--no-video", "--out", tmp / "rendered", "--quiet"],
                "resume": ["foam", foam_shot / "scene.toml", "--water", shot, "--out", shot, "--quiet"]}[reader]
        how, key, value = corruption
        nonsense = how == "special" and value in ("fifo", "loop", "dangling", "directory") and not (
            key == "foam/checkpoints" and (reader != "resume" or value == "directory")) and not (key.startswith("foam/frame")
                                                                         and reader == "resume")
        check_stage(capsys, "foam_caches", args, tmp, nonsense)


SOURCE_MUTATIONS = st.sampled_from(["identical", "flat", "offset_1e6", "nan", "huge", "few", "short_binary",
                                    "flip_binary", "gap", "billion", "fifo_frame", "ids_top", "strings", "none",
                                    "vtu_points", "vtu_flip", "vtu_short"])
IMPORT_OPTIONS = st.sampled_from([[], ["--fps", "0"], ["--fps", "nan"], ["--fps", "1e9"], ["--fps", "-1"],
                                  ["--map", "velocity=id"], ["--map", "velocity=x"], ["--map", "id=x"],
                                  ["--map", "position=nope"], ["--prim", "/water"], ["--collider", "nope.obj"],
                                  ["--omega", "vorticity"], ["--frames", "5:9"]])
#: Mutations after which no valid import exists (an option may add its own refusal).
NONSENSE_SOURCES = {"identical", "flat", "offset_1e6", "nan", "huge", "few", "short_binary", "billion",
                    "fifo_frame", "strings", "vtu_short"}
NONSENSE_OPTIONS = {"0", "nan", "1e9", "-1", "velocity=id", "position=nope", "nope.obj", "5:9"}


def _source(folder, how, seed):
    """A 2-frame source (PLY sequence, or USD for ids/strings) with mutation ``how``; returns SRC."""
    rng = np.random.default_rng(seed)
    folder.mkdir()
    x1 = lattice(6, 0.05) + rng.uniform(-0.004, 0.004, (216, 3))
    frames = {1: x1, 2: x1 + [0.003, 0.0, 0.0]}
    if how == "strings":
        from hostile_helpers import write_usda_strings

        return write_usda_strings(folder / "src.usda", rng.choice(["points", "velocities", "ids"]))
    if how == "ids_top":
        top = {1: np.iinfo(np.int64).max - np.arange(216)}
        return write_usd_points(folder / "src.usda", frames, ids=top)
    if how == "identical":
        frames = {f: np.zeros((216, 3)) for f in frames}
    elif how == "flat":
        frames = {f: x * [1.0, 0.0, 1.0] for f, x in frames.items()}
    elif how == "offset_1e6":
        frames = {f: ((x * 0.1) + 1e6).astype(np.float32) for f, x in frames.items()}
    elif how == "nan":
        frames[2][5] = np.nan
    elif how == "huge":
        frames[2][5] = 1e300
    elif how == "few":
        frames = {f: x[:5] for f, x in frames.items()}
    elif how == "billion":
        frames = {1: frames[1], 999_999_999: frames[2]}
    if how.startswith("vtu_"):
        from test_vtu_points import write_point_only_vtu

        for f, x in frames.items():
            path = write_point_only_vtu(folder / f"frame_{f:04d}.vtu", x, rng, velocity=x * 0.1)
            data = bytearray(path.read_bytes())
            if how == "vtu_flip":
                data[int(rng.integers(0, len(data)))] ^= 0xFF
            elif how == "vtu_short":
                data = data[:int(rng.integers(len(data) // 4, len(data) - 30))]
            path.write_bytes(bytes(data))
        return str(folder / "frame_####.vtu")
    if how in ("short_binary", "flip_binary"):
        for f, x in frames.items():
            path = write_binary_ply(folder / f"frame_{f:04d}.ply", x if how == "flip_binary" else x[:108],
                                    claimed=216)
            if how == "flip_binary":
                data = bytearray(path.read_bytes())
                data[int(rng.integers(0, len(data)))] ^= 0xFF
                path.write_bytes(bytes(data))
    else:
        for f, x in frames.items():
            write_ascii_ply(folder / f"frame_{f:04d}.ply", x)
    if how == "gap":
        (folder / "frame_0002.ply").rename(folder / "frame_0003.ply")
    if how == "fifo_frame":
        (folder / "frame_0002.ply").unlink()
        os.mkfifo(folder / "frame_0002.ply")
    return str(folder / "frame_####.ply")


@LATER
@given(how=SOURCE_MUTATIONS, options=IMPORT_OPTIONS, seed=st.integers(0, 3))
def test_fuzz_import_sources(capsys, how, options, seed):
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        tmp = Path(tmp)
        src = _source(tmp / "src", how, seed)
        if str(src).endswith(".usda") and options[:1] in (["--prim"], ["--map"]):
            options = []  # a USD source has that prim; a --map may read around the mutated attribute
        nonsense = how in NONSENSE_SOURCES or (options and options[-1] in NONSENSE_OPTIONS) or (
            options[:1] == ["--prim"] and not str(src).endswith(".usda")) or how == "gap"
        status = check_stage(capsys, "import_sources", ["import", src, "--out", tmp / "imp", "--quiet", *options],
                             tmp, nonsense)
        if status == 0:
            water = cache.open(tmp / "imp")
            assert water.frames and all(np.isfinite(water[f]["omega"]).all() for f in water.frames)


RENDER_OPTIONS = st.sampled_from([
    ("--size", ["", "0x0", "1x16384", "16384x16384", "16x16", "64x48", "x", "99999999x2", "-5x5", "32x24 "]),
    ("--color-by", ["", " ", "nope", "speed", "type", "id", "omega"]),
    ("--background", ["", "1,1", "nan,0,0", "2,0,0", "0,0,0", "a,b,c"]),
    ("--radius", ["1e300", "0", "-1", "nan", "inf", "0.01"]),
    ("--fps", ["1e9", "0", "nan", "-3", "24"]),
    ("--alpha", ["nan", "0", "2", "1e-300", "0.5"]),
    ("--sheet-max", ["0", "-1", "99999999", "2"]),
    ("--range", ["", "1:0", "nan:1", "0:1", "a:b", "0:inf"]),
    ("--frames", ["", "9:12", "2:1", "1:2", "x"]),
    ("--out", ["water", "foam", "water/x", "foam/checkpoints", "elsewhere"]),
    ("--camera", ["", "nope", "main"]),
    ("--set", ["foam..alpha=1,2", "foam.motion.alpha=0," + "0." + "0" * 297 + "1", "foam.alpha=", "alpha=1,2",
               "foam.nope=1,2", "foam.motion.alpha=1,1", "foam.motion.alpha=-1,2"]),
    ("--fixed", ["foam.birth.gamma=-5", "foam.motion.alpha=x", "foam..gamma=1", "foam.birth.gamma=2"]),
])
#: Values that name no valid render or wedge: they must be refused.
VALID_OPTION_VALUES = {"16x16", "64x48", "32x24 ", "speed", "type", "id", "omega", "0,0,0", "0.01", "24", "0.5", "2",
                       "0:1", "1:2", "elsewhere", "main", "1e-300", "foam.birth.gamma=2",
                       "foam.motion.alpha=0," + "0." + "0" * 297 + "1"}


@LATER
@given(option=RENDER_OPTIONS, pick=st.integers(0, 100))
def test_fuzz_render_and_wedge_options(capsys, foam_shot, option, pick):
    name, values = option
    value = values[pick % len(values)]
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        tmp = Path(tmp)
        shot = tmp / "shot"
        shutil.copytree(foam_shot / "shot", shot, symlinks=True)
        if name in ("--set", "--fixed"):
            wedge = ["--set", value] if name == "--set" else ["--set", "foam.motion.alpha=0,1", "--fixed", value]
            args = ["wedge", foam_shot / "scene.toml", "--water", shot, "--out", tmp / "wedge", *wedge,
                    "--size", "32x24", "--no-video", "--quiet"]
            nonsense = value not in VALID_OPTION_VALUES
        else:
            out = shot / value if name == "--out" else tmp / "r"
            given_value = [] if name == "--out" else [name, value]
            args = ["render", shot, "--out", out, "--no-video", "--size", "32x24", *given_value, "--quiet"]
            if name == "--size":
                args = ["render", shot, "--out", out, "--no-video", name, value, "--quiet"]
            nonsense = value not in VALID_OPTION_VALUES
        before = sorted(p.name for p in (shot / "water").iterdir())
        check_stage(capsys, "render_wedge", args, tmp, nonsense)
        assert sorted(p.name for p in (shot / "water").iterdir()) == before  # the cache is never written


#: Export and cache-writing options: (command, option, values); VALID_WRITE_OPTIONS have a reading.
WRITE_OPTIONS = [
    ("export", "--attributes", ["", ",", "velocity", "all", "nope", "velocity,velocity", "position", "id",
                                "omega,age", "x" * 300, "velocity,nope", "ALL", "foam_type", "acceleration"]),
    ("export", "--voxel-size", ["0", "-1", "nan", "inf", "1e-300", "1e300", "0.05", "0.02"]),
    ("foam", "--cache-precision", ["", "lossless", "quantized", "lossy", "QUANTIZED", " quantized"]),
    ("import", "--cache-precision", ["lossless", "quantized", "bits"]),
]
VALID_WRITE_OPTIONS = {"", ",", "position", "id", "velocity", "all", "velocity,velocity", "omega,age", "foam_type",
                       "acceleration", "0.05", "0.02", "lossless", "quantized"}


@LATER
@given(option=st.sampled_from(WRITE_OPTIONS), pick=st.integers(0, 100))
def test_fuzz_export_and_cache_precision_options(capsys, foam_shot, option, pick):
    command, name, values = option
    value = values[pick % len(values)]
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-") as tmp:
        tmp = Path(tmp)
        shot = tmp / "shot"
        shutil.copytree(foam_shot / "shot", shot, symlinks=True)
        if command == "export":
            args = ["export", shot, "--out", tmp / "x", "--usd", "--vdb", name, value, "--quiet"]
        elif command == "foam":
            args = ["foam", foam_shot / "scene.toml", "--water", shot, "--out", tmp / "f", name, value, "--quiet"]
        else:
            src = _source(tmp / "src", "none", pick)
            args = ["import", src, "--out", tmp / "imp", name, value, "--quiet"]
        status = check_stage(capsys, "write_options", args, tmp, value not in VALID_WRITE_OPTIONS)
        if status == 0 and name == "--cache-precision":
            written = cache.open(tmp / ("f" if command == "foam" else "imp"), "foam" if command == "foam" else "water")
            assert written.manifest["compression"]["precision"] == value
        if status == 0 and name == "--attributes" and value != "all":
            from pxr import Usd

            layer = sorted((tmp / "x" / "usd").rglob("*.usd*"))
            assert layer and Usd.Stage.Open(str(layer[0]))
