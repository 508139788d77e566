"""Fuzz tier, USD shot input: cameras (``[[cameras]] usd``) and solids (``shape = "usd"``) from hostile stages.

A valid layout stage (a camera keyed on a dolly, a rock mesh on an xform) is
written with pxr, one mutation applied to it (a lens value, a transform, the
mesh's topology, the stage's units, or the file's bytes), and the fuzz scene
reads it: ``foamfx sim`` with the rock as a collider and ``foamfx foam`` with
the camera. Every run must end as tests/test_fuzz.py's groups do: exit 0, or
exit 2 with one line naming the file and key, no traceback, nothing half
written; a mutation in NONSENSE must be refused. The default tier draws a few
cases (derandomized); ``FOAMFX_FUZZ_EXAMPLES`` draws more, and
test_every_usd_mutation_once runs each case once.
"""

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hostile_helpers import bounded_main
from test_fuzz import EXAMPLES, LATER, TINY, check_stage, tiny_shot  # noqa: F401 - tiny_shot is a fixture

pytestmark = pytest.mark.fuzz

NAN, INF = math.nan, math.inf
#: (target, attribute, values): a mutation sets ``attribute`` of the camera, the rock or the stage.
MUTATIONS = [
    ("camera", "focalLength", [0.0, -35.0, NAN, INF, 1e-300, 1e300]),
    ("camera", "verticalAperture", [0.0, -24.0, NAN, 1e300]),
    ("camera", "horizontalAperture", [0.0, NAN]),
    ("camera", "clippingRange", [(10.0, 1.0), (0.0, 0.0), (NAN, 1.0), (-1.0, 100.0), (0.1, INF)]),
    ("camera", "projection", ["orthographic"]),
    ("camera", "verticalApertureOffset", [3.0]),
    ("camera", "translate", [(NAN, 0.0, 0.0), (1e300, 0.0, 0.0), (INF, 0.0, 0.0)]),
    ("camera", "scale", [(0.0, 0.0, 0.0), (-1.0, 1.0, 1.0), (1e-30, 1e-30, 1e-30)]),
    ("camera", "samples", [(1.0, 1e9), (1.0, 1.0 + 1e-9), (-1e12, 2.0)]),
    ("camera", "prim", ["/set/missing", "/set/rock", "/set", "", "not a path"]),
    ("rock", "points", ["nan", "huge", "empty", "one", "flat"]),
    ("rock", "faceVertexIndices", ["out_of_range", "negative", "short"]),
    ("rock", "faceVertexCounts", ["zero", "two", "mismatch", "huge"]),
    ("rock", "scale", [(0.0, 0.0, 0.0), (1e300, 1.0, 1.0), (NAN, 1.0, 1.0)]),
    ("rock", "deforming", ["topology", "nan_at_frame_2"]),
    ("rock", "prim", ["/set/cam", "/set/missing", "/set"]),
    ("stage", "metersPerUnit", [0.0, -1.0, NAN, 1e-300, 1e300]),
    ("stage", "upAxis", ["X", "W"]),
    ("stage", "timeCodesPerSecond", [0.0, -24.0, NAN, 1e-300]),
    ("file", "bytes", ["truncated", "flipped", "empty", "garbage", "fifo", "directory", "dangling", "usdc_flipped"]),
]
CASES = [(target, attribute, value) for target, attribute, values in MUTATIONS for value in values]
#: Cases with no valid reading: each must be refused (exit 2), not run.
NONSENSE = {
    ("camera", "focalLength"): {0.0, -35.0, NAN, INF, 1e-300},  # 1e-300 is 0 in USD's float
    ("camera", "verticalAperture"): {0.0, -24.0, NAN},
    ("camera", "clippingRange"): {(10.0, 1.0), (0.0, 0.0), (NAN, 1.0), (-1.0, 100.0)},
    ("camera", "projection"): {"orthographic"},
    ("camera", "verticalApertureOffset"): {3.0},
    ("camera", "translate"): {(NAN, 0.0, 0.0), (INF, 0.0, 0.0)},
    ("camera", "scale"): {(0.0, 0.0, 0.0)},
    ("camera", "prim"): {"/set/missing", "/set/rock", "/set", "", "not a path"},
    ("rock", "points"): {"nan", "empty", "one"},
    ("rock", "faceVertexIndices"): {"out_of_range", "negative", "short"},
    ("rock", "faceVertexCounts"): {"mismatch", "huge"},
    ("rock", "scale"): {(NAN, 1.0, 1.0)},
    ("rock", "deforming"): {"topology", "nan_at_frame_2"},
    ("rock", "prim"): {"/set/cam", "/set/missing", "/set"},
    ("stage", "metersPerUnit"): {0.0, -1.0, NAN},
    ("stage", "timeCodesPerSecond"): {0.0, -24.0, NAN, 1e-300},
    ("file", "bytes"): {"truncated", "empty", "garbage", "fifo", "directory", "dangling", "usdc_flipped"},
}


def _is_nonsense(target, attribute, value):
    def same(a, b):
        if isinstance(a, tuple) and isinstance(b, tuple):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        if isinstance(a, float) and isinstance(b, float):
            return a == b or (math.isnan(a) and math.isnan(b))
        return a == b
    return any(same(value, v) for v in NONSENSE.get((target, attribute), ()))


def _rock(lo=(0.4, 0.05, 0.4), hi=(0.6, 0.15, 0.6)):
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return corners, np.array(quads)


def write_set(path, target, attribute, value):
    """The layout stage ``path`` (/set/dolly/cam and /set/rock) with one mutation; returns the file to name."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(24.0)
    stage.SetStartTimeCode(1.0)
    stage.SetEndTimeCode(2.0)
    UsdGeom.Xform.Define(stage, "/set")
    dolly = UsdGeom.Xform.Define(stage, "/set/dolly")
    move = dolly.AddTranslateOp()
    times = value if (target, attribute) == ("camera", "samples") else (1.0, 2.0)
    for k, t in enumerate(times):
        move.Set(Gf.Vec3d(0.5 + 0.05 * k, 0.6, 2.5), float(t))
    cam = UsdGeom.Camera.Define(stage, "/set/dolly/cam")
    cam.AddRotateXOp().Set(-7.0)
    lens = {"focalLength": 35.0, "verticalAperture": 24.0, "horizontalAperture": 24.0 * 4 / 3,
            "clippingRange": (0.1, 100.0), "projection": "perspective", "verticalApertureOffset": 0.0}
    if target == "camera" and attribute in lens:
        lens[attribute] = value
    cam.CreateFocalLengthAttr(lens["focalLength"])
    cam.CreateVerticalApertureAttr(lens["verticalAperture"])
    cam.CreateHorizontalApertureAttr(lens["horizontalAperture"])
    cam.CreateClippingRangeAttr(Gf.Vec2f(*lens["clippingRange"]))
    cam.CreateProjectionAttr(lens["projection"])
    cam.CreateVerticalApertureOffsetAttr(lens["verticalApertureOffset"])
    if target == "camera" and attribute == "translate":
        cam.AddTranslateOp(opSuffix="shake").Set(Gf.Vec3d(*value))
    if target == "camera" and attribute == "scale":
        cam.AddScaleOp().Set(Gf.Vec3f(*value))

    rock = UsdGeom.Mesh.Define(stage, "/set/rock")
    points, quads = _rock()
    counts, indices = [4] * len(quads), quads.reshape(-1).tolist()
    if target == "rock" and attribute == "points":
        points = {"nan": np.where(np.arange(8)[:, None] == 3, np.nan, points), "huge": points * 1e300,
                  "empty": np.zeros((0, 3)), "one": points[:1], "flat": points * [1.0, 0.0, 1.0]}[value]
    if target == "rock" and attribute == "faceVertexIndices":
        indices = {"out_of_range": indices[:-1] + [8], "negative": [-1] + indices[1:], "short": indices[:-3]}[value]
    if target == "rock" and attribute == "faceVertexCounts":
        counts = {"zero": [0] + counts, "two": [2] + counts[1:] + [2], "mismatch": counts[:-1],
                  "huge": [2**31 - 1] + counts[1:]}[value]
        if value == "two":
            indices = indices[:2] + indices[4:] + indices[:2]
    rock.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    rock.CreateFaceVertexIndicesAttr().Set(Vt.IntArray([int(i) for i in indices]))
    rock.CreateFaceVertexCountsAttr().Set(Vt.IntArray([int(c) for c in counts]))
    if target == "rock" and attribute == "scale":
        rock.AddScaleOp().Set(Gf.Vec3d(*value))
    if target == "rock" and attribute == "deforming":
        moved = points + [0.0, 0.02, 0.0]
        if value == "topology":
            rock.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)), 1.0)
            rock.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(moved[:6].astype(np.float32)), 2.0)
        else:
            moved[2] = np.nan
            rock.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)), 1.0)
            rock.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(moved.astype(np.float32)), 2.0)
    if target == "stage":
        layer = stage.GetRootLayer()
        if attribute == "metersPerUnit":
            layer.pseudoRoot.SetInfo("metersPerUnit", float(value))
        elif attribute == "upAxis":
            layer.pseudoRoot.SetInfo("upAxis", value)
        else:
            layer.pseudoRoot.SetInfo("timeCodesPerSecond", float(value))
    stage.GetRootLayer().Save()
    if target != "file":
        return path
    data = path.read_bytes()
    if value == "truncated":
        path.write_bytes(data[:len(data) // 2])
    elif value == "flipped":
        flipped = bytearray(data)
        flipped[len(data) // 3] ^= 0xFF
        path.write_bytes(bytes(flipped))
    elif value == "empty":
        path.write_bytes(b"")
    elif value == "garbage":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif value in ("fifo", "directory", "dangling"):
        path.unlink()
        {"fifo": os.mkfifo, "directory": os.mkdir, "dangling": lambda p: os.symlink("nowhere.usda", p)}[value](path)
    elif value == "usdc_flipped":
        binary = path.with_suffix(".usdc")
        Sdf.Layer.FindOrOpen(str(path)).Export(str(binary))
        flipped = bytearray(binary.read_bytes())
        for i in range(len(flipped) // 2, len(flipped), 97):
            flipped[i] ^= 0xFF
        binary.write_bytes(bytes(flipped))
        return binary
    return path


def _scene(folder, usd_file, target, attribute, value):
    prim = lambda default: value if attribute == "prim" and target == ("camera" if default.endswith("cam")
                                                                        else "rock") else default
    text = TINY.replace('solid = { shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.15 }',
                        f'solid = {{ shape = "usd", file = "{usd_file.name}", prim = "{prim("/set/rock")}" }}')
    camera = f'[[cameras]]\nname = "main"\nusd = {{ file = "{usd_file.name}", prim = "{prim("/set/dolly/cam")}" }}\n'
    text = text.replace('[[cameras]]\nname = "main"\nposition = [0.5, 0.6, 2.5]\nlook_at = [0.5, 0.3, 0.5]\n', camera)
    assert text.count(usd_file.name) == 2
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def run_usd_case(capsys, tiny_shot, target, attribute, value):
    """Simulate (a rock mutation or a broken file) or foam (a camera mutation) with the mutated stage."""
    with tempfile.TemporaryDirectory(prefix="foamfx-fuzz-usd-") as tmp:
        tmp = Path(tmp)
        usd_file = write_set(tmp / "set.usda", target, attribute, value)
        scene = _scene(tmp, usd_file, target, attribute, value)
        nonsense = _is_nonsense(target, attribute, value)
        if target in ("rock", "stage", "file"):
            args = ["sim", scene, "--out", tmp / "out", "--quiet"]
        else:
            shutil.copytree(tiny_shot, tmp / "shot")
            args = ["foam", scene, "--water", tmp / "shot", "--out", tmp / "out", "--quiet"]
        status = check_stage(capsys, "usd_shot", args, tmp, nonsense)
        if status != 0:
            status_again, lines = bounded_main(capsys, args)
            assert status_again == status and len(lines) == 1
            if target != "file" or value != "dangling":
                assert usd_file.name in lines[0] or "scene.toml" in lines[0], lines
        return status


@LATER
@given(case=st.sampled_from(CASES))
def test_fuzz_usd_shot_inputs(capsys, tiny_shot, case):
    run_usd_case(capsys, tiny_shot, *case)


@pytest.mark.skipif(not EXAMPLES, reason="the long fuzz tier (FOAMFX_FUZZ_EXAMPLES=N) runs every case")
@pytest.mark.parametrize("case", CASES, ids=[f"{t}-{a}-{v}" for t, a, v in CASES])
def test_every_usd_mutation_once(capsys, tiny_shot, case):
    run_usd_case(capsys, tiny_shot, *case)
