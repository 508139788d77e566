"""USD export: frame layers + value-clip root, read back with pxr, and the CLI."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import make_manifest

from foamfx.io.cache import Attribute, CacheWriter, FOAM_ATTRIBUTES
from exporters.pipeline import export
from exporters.layout import usd_frame_path, vdb_frame_path

import pxr  # noqa: E402 - a hard dependency: missing is a failure, not a skip
from pxr import Usd, UsdGeom  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable
#: Blender's USD importer reads only these custom primvar types (pitfall P6).
BLENDER_SAFE = {"float[]", "int[]", "float2[]", "float3[]", "vector3f[]", "point3f[]", "normal3f[]", "color3f[]"}


def _open_root(out):
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    assert stage, "root stage did not open"
    return stage


def _array(attr, t):
    value = attr.Get(t)
    assert value is not None, f"{attr.GetPath()} has no value at t={t}"
    return np.asarray(value)


#: The primvars each cache becomes, written out by hand (cache name -> primvar, USD type): camelCase,
#: except opacity, which is the displayOpacity that Hydra and Houdini (Alpha) read.
PRIMVARS = {
    "water": {"omega": ("omega", "vector3f[]"), "angular_momentum": ("angularMomentum", "vector3f[]"),
              "acceleration": ("acceleration", "float[]"),
              "acceleration_vector": ("accelerationVector", "vector3f[]")},
    "foam": {"foam_type": ("foamType", "int[]"), "lifespan": ("lifespan", "float[]"), "age": ("age", "float[]"),
             "birth_frame": ("birthFrame", "int[]"), "birth_criterion": ("birthCriterion", "int[]"),
             "omega": ("omega", "vector3f[]"), "angular_momentum": ("angularMomentum", "vector3f[]"),
             "omega_pf": ("omegaPf", "vector3f[]"), "opacity": ("displayOpacity", "float[]")},
}
RADIUS = {"water": 0.5 * 0.05, "foam": 0.2 * 0.05}  # conftest: foam splat radius 0.2 dx


def _check_primvars(prim, written, t, kind):
    """Every primvar of ``prim`` at ``t`` equals the cache array exactly (float32 / int32), and no others exist."""
    api = UsdGeom.PrimvarsAPI(prim)
    expected = PRIMVARS[kind]
    assert set(expected) | {"position", "velocity", "id"} == set(written), "test table out of date with the cache"
    authored = {str(pv.GetPrimvarName()) for pv in api.GetPrimvarsWithAuthoredValues()}
    assert authored == {pv for pv, _ in expected.values()} | {"id"}, authored
    ids = _array(api.GetPrimvar("id"), t)  # int32 for Blender: the int64 ids' low 32 bits
    assert ids.dtype == np.int32
    np.testing.assert_array_equal(ids.view(np.uint32), written["id"] & 0xFFFFFFFF)
    for name, (primvar, type_name) in expected.items():
        pv = api.GetPrimvar(primvar)
        assert str(pv.GetTypeName()) == type_name, (primvar, pv.GetTypeName())
        assert pv.GetInterpolation() == UsdGeom.Tokens.vertex and pv.GetElementSize() == 1
        got = _array(pv, t)
        assert got.dtype == written[name].dtype, name
        np.testing.assert_array_equal(got, written[name], err_msg=f"{prim.GetPath()} {primvar} at t={t}")


def test_clip_root_reads_back_every_frame_exactly(foam_cache):
    out, water, foam = foam_cache
    export(out, usd=True, vdb=False, points=True)
    stage = _open_root(out)
    counts = set()
    for kind, written_frames in (("water", water), ("foam", foam)):
        radius = RADIUS[kind]
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath(f"/foamfx/{kind}"))
        pts = UsdGeom.Points(stage.GetPrimAtPath(f"/foamfx/{kind}Points"))
        assert inst and pts
        sphere = UsdGeom.Sphere(stage.GetPrimAtPath(f"/foamfx/{kind}/Prototypes/sphere"))
        assert sphere.GetRadiusAttr().Get() == pytest.approx(radius)
        assert inst.GetPrototypesRel().GetTargets() == [sphere.GetPath()]
        for frame, w in written_frames.items():
            n = len(w["id"])
            counts.add(n)
            np.testing.assert_array_equal(_array(inst.GetPositionsAttr(), frame), w["position"])
            np.testing.assert_array_equal(_array(inst.GetVelocitiesAttr(), frame), w["velocity"])
            ids = _array(inst.GetIdsAttr(), frame)
            assert ids.dtype == np.int64 and ids.max() > 2**31  # no truncation (pitfall P5)
            np.testing.assert_array_equal(ids, w["id"])
            np.testing.assert_allclose(_array(inst.GetAngularVelocitiesAttr(), frame), np.degrees(w["omega"]),
                                       rtol=1e-6, atol=1e-5)  # degrees/s on instancers (P8)
            np.testing.assert_array_equal(_array(inst.GetProtoIndicesAttr(), frame), np.zeros(n))
            # no radius attribute: unit scales and identity orientations are the schema's fallbacks
            assert not inst.GetScalesAttr().HasAuthoredValue() and not inst.GetOrientationsAttr().HasAuthoredValue()
            _check_primvars(inst.GetPrim(), w, frame, kind)

            np.testing.assert_array_equal(_array(pts.GetPointsAttr(), frame), w["position"])
            np.testing.assert_array_equal(_array(pts.GetIdsAttr(), frame), w["id"])
            np.testing.assert_array_equal(_array(pts.GetVelocitiesAttr(), frame), w["velocity"])
            np.testing.assert_allclose(_array(pts.GetWidthsAttr(), frame), np.full(n, 2 * radius))  # P9
            assert pts.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
            _check_primvars(pts.GetPrim(), w, frame, kind)
        # between frames a changing count is held, never interpolated
        assert len(inst.GetPositionsAttr().Get(2.5)) == len(written_frames[2]["id"])
    assert len(counts) == 6
    # the foam read back is alive: ids persist, ages grow by one frame, fading foam is there
    a, b = foam[1], foam[2]
    common, ia, ib = np.intersect1d(a["id"], b["id"], return_indices=True)
    assert 0 < len(common) < len(a["id"])  # some survive, some die
    np.testing.assert_allclose(b["age"][ib] - a["age"][ia], 1 / 24, rtol=1e-4)
    opacity = np.concatenate([f["opacity"] for f in foam.values()])
    assert (opacity == 0).any() and (opacity == 1).any() and ((opacity > 0) & (opacity < 1)).any()


def test_points_display_opacity_is_the_gprim_opacity_primvar(foam_cache):
    out, _, foam = foam_cache
    export(out, usd=True, vdb=False, points=True, frames="2")
    stage = _open_root(out)
    pts = UsdGeom.Points(stage.GetPrimAtPath("/foamfx/foamPoints"))
    opacity = pts.GetDisplayOpacityPrimvar()  # the schema's own accessor finds it
    assert opacity.HasAuthoredValue() and opacity.GetInterpolation() == UsdGeom.Tokens.vertex
    np.testing.assert_array_equal(_array(opacity, 2), foam[2]["opacity"])


def test_root_and_frame_layer_metadata(water_cache):
    out, written = water_cache
    export(out, usd=True, vdb=False)
    stage = _open_root(out)
    layer = stage.GetRootLayer()
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetFramesPerSecond() == stage.GetTimeCodesPerSecond() == 24.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 3.0)
    assert layer.defaultPrim == "foamfx" and stage.GetDefaultPrim().GetPath() == pxr.Sdf.Path("/foamfx")
    for key in ("upAxis", "metersPerUnit", "framesPerSecond", "timeCodesPerSecond"):
        assert layer.pseudoRoot.HasInfo(key), key  # P1: authored on the clip root itself
    for frame in written:
        path = usd_frame_path(out, frame)
        assert path.name == f"foamfx.{frame:04d}.usdc"
        frame_stage = Usd.Stage.Open(str(path))
        positions = UsdGeom.PointInstancer(frame_stage.GetPrimAtPath("/foamfx/water")).GetPositionsAttr()
        assert positions.GetTimeSamples() == [float(frame)]
        spec = frame_stage.GetRootLayer().GetAttributeAtPath("/foamfx/water.positions")
        assert spec is not None and not spec.HasDefaultValue()  # samples only, no default
        assert frame_stage.GetRootLayer().defaultPrim == "foamfx"


def test_extents_equal_usd_computation_at_every_sample(foam_cache):
    out, water, foam = foam_cache
    export(out, usd=True, vdb=False, points=True)
    stage = _open_root(out)
    for kind, frames in (("water", water), ("foam", foam)):
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath(f"/foamfx/{kind}"))
        pts = UsdGeom.Points(stage.GetPrimAtPath(f"/foamfx/{kind}Points"))
        for frame, w in frames.items():
            r = RADIUS[kind]
            expected = np.array([w["position"].min(0) - r, w["position"].max(0) + r])
            np.testing.assert_allclose(_array(inst.GetExtentAttr(), frame), expected, rtol=1e-6)
            np.testing.assert_allclose(_array(inst.GetExtentAttr(), frame),
                                       np.asarray(inst.ComputeExtentAtTime(frame, frame)), rtol=1e-6)
            np.testing.assert_allclose(
                _array(pts.GetExtentAttr(), frame),
                np.asarray(UsdGeom.Boundable.ComputeExtentFromPlugins(pts, Usd.TimeCode(frame))), rtol=1e-6)


def test_generic_attributes_become_blender_safe_primvars(tmp_path):
    attributes = dict(FOAM_ATTRIBUTES)
    extra = [Attribute("temperature", "float64", 1, "K", "double in the cache"),
             Attribute("cluster_id", "int64", 1, "", "small int64"),
             Attribute("tint_rgba", "float32", 4, "", "four components"),
             Attribute("cell", "int32", 3, "", "integer 3-vector"),
             Attribute("uv_coord", "float32", 2, "", "2-vector")]
    attributes.update({a.name: a for a in extra})
    writer = CacheWriter(tmp_path / "out" / "foam", attributes)
    writer.write_manifest(make_manifest("foam", [1]))
    rng = np.random.default_rng(3)
    n = 50
    arrays = {name: rng.normal(size=spec.shape(n)) for name, spec in attributes.items()}
    arrays["id"] = np.arange(n)
    arrays["foam_type"] = rng.integers(0, 4, n)
    arrays["cluster_id"] = rng.integers(0, 1000, n)
    arrays["cell"] = rng.integers(-5, 5, (n, 3))
    writer.write_frame(1, arrays)
    export(tmp_path / "out", usd=True, vdb=False)
    stage = _open_root(tmp_path / "out")
    prim = stage.GetPrimAtPath("/foamfx/foam")
    api = UsdGeom.PrimvarsAPI(prim)
    types = {pv.GetPrimvarName(): str(pv.GetTypeName()) for pv in api.GetPrimvars()}
    assert set(types.values()) <= BLENDER_SAFE, types
    assert types["temperature"] == "float[]" and types["clusterId"] == "int[]"
    assert types["uvCoord"] == "float2[]" and types["cell"] == "vector3f[]"
    np.testing.assert_allclose(np.asarray(api.GetPrimvar("temperature").Get(1)), arrays["temperature"], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(api.GetPrimvar("clusterId").Get(1)), arrays["cluster_id"])
    np.testing.assert_array_equal(np.asarray(api.GetPrimvar("cell").Get(1)), arrays["cell"])
    for c in range(4):
        np.testing.assert_allclose(np.asarray(api.GetPrimvar(f"tintRgba_{c}").Get(1)),
                                   arrays["tint_rgba"][:, c].astype(np.float32))


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([PYTHON, "-m", "foamfx", *map(str, args)], capture_output=True, text=True, cwd=REPO,
                          env=env, timeout=300)


def test_cli_skips_existing_frames_and_force_rewrites(foam_cache):
    out, water, _ = foam_cache
    first = _cli("export", out, "--quiet")
    assert first.returncode == 0, first.stderr
    files = [usd_frame_path(out, f) for f in water] + [vdb_frame_path(out, f) for f in water]
    assert all(p.exists() for p in files)
    before = {p: p.stat().st_ino for p in files}
    second = _cli("export", out)
    assert second.returncode == 0, second.stderr
    assert "usd 0 written, 3 skipped" in second.stdout and "vdb 0 written, 3 skipped" in second.stdout
    assert {p: p.stat().st_ino for p in files} == before  # untouched
    third = _cli("export", out, "--force", "--quiet", "--frames", "2:3")
    assert third.returncode == 0, third.stderr
    after = {p: p.stat().st_ino for p in files}
    changed = {p for p in files if after[p] != before[p]}
    assert changed == {usd_frame_path(out, 2), usd_frame_path(out, 3), vdb_frame_path(out, 2), vdb_frame_path(out, 3)}
    stage = _open_root(out)
    assert len(UsdGeom.PointInstancer(stage.GetPrimAtPath("/foamfx/foam")).GetPositionsAttr().Get(3)) == 320


def _one_line_error(run, *needles):
    assert run.returncode == 2, (run.returncode, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_cli_bad_input_is_one_line_exit_2(tmp_path, water_cache):
    out, _ = water_cache
    _one_line_error(_cli("export", tmp_path / "nowhere"), "nowhere", "no such file or directory")
    (tmp_path / "empty").mkdir()
    _one_line_error(_cli("export", tmp_path / "empty"), "empty", "no foamfx cache")
    _one_line_error(_cli("export", out, "--frames", "5:2"), "--frames")
    frame2 = out / "water" / "frame_000002.npz"
    frame2.write_bytes(frame2.read_bytes()[:100])  # truncated
    _one_line_error(_cli("export", out, "--usd", "--quiet"), "frame_000002.npz")
    assert usd_frame_path(out, 1).exists() and not usd_frame_path(out, 2).exists()


def test_missing_pyopenvdb_says_how_to_install_and_usd_still_works(water_cache):
    out, _ = water_cache
    code = ("import sys; sys.modules['pyopenvdb'] = None; from foamfx.cli.main import main; "
            "sys.exit(main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    run = subprocess.run([PYTHON, "-c", code, "export", str(out), "--vdb", "--quiet"], capture_output=True,
                         text=True, cwd=REPO, env=env, timeout=300)
    _one_line_error(run, "python3-openvdb", "--system-site-packages")
    run = subprocess.run([PYTHON, "-c", code, "export", str(out), "--usd", "--quiet"], capture_output=True,
                         text=True, cwd=REPO, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert usd_frame_path(out, 3).exists()


def test_exporting_in_pieces_gives_one_root_over_all_frames(water_cache):
    out, written = water_cache
    first = export(out, usd=True, vdb=False, frames="1")
    assert first.count("usd") == 1
    second = export(out, usd=True, vdb=False, frames="2:")
    assert second.count("usd") == 2 and second.count("usd", written=False) == 0
    again = export(out, usd=True, vdb=False)
    assert again.count("usd") == 0 and again.count("usd", written=False) == 3
    stage = _open_root(out)
    clips = Usd.ClipsAPI(stage.GetPrimAtPath("/foamfx"))
    assert [p.path for p in clips.GetClipAssetPaths()] == [f"./frames/foamfx.{f:04d}.usdc" for f in (1, 2, 3)]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 3.0)
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/foamfx/water"))
    for frame, w in written.items():
        np.testing.assert_array_equal(_array(inst.GetIdsAttr(), frame), w["id"])
