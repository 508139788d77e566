"""`foamfx inspect` and foamfx.inspect.report: statistics against numpy, USD/VDB read-back, errors, TD examples."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from foamfx.io.cache import FOAM_TYPES, META_KEY
from foamfx.cli.main import main as foamfx_main
from foamfx.core.errors import FoamfxError
from foamfx.inspect.report import attribute_stats, histogram, inspect_cache, inspect_path, inspect_usd, inspect_vdb
from helpers import write_old_layout

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "docs" / "examples"
PCTS = (1, 5, 50, 95, 99)


def numpy_stats(a):
    """What attribute_stats must report, straight from numpy."""
    a = np.asarray(a, dtype=np.float64)
    rows = a[np.isfinite(a).all(axis=1)] if a.ndim == 2 else a[np.isfinite(a)]
    values = np.linalg.norm(rows, axis=1) if a.ndim == 2 else rows
    out = {"min": values.min(), "mean": values.mean(), "max": values.max(), "nan": np.isnan(a).sum(),
           "inf": np.isinf(a).sum(), "finite": len(values)}
    out.update({f"p{q}": v for q, v in zip(PCTS, np.percentile(values, PCTS))})
    if a.ndim == 2:
        out["component_min"], out["component_max"] = rows.min(axis=0), rows.max(axis=0)
    return out


def assert_stats_equal(got, a):
    for key, value in numpy_stats(a).items():
        np.testing.assert_allclose(got[key], value, rtol=1e-12, err_msg=key)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "foamfx", *map(str, args)], capture_output=True, text=True)


def test_attribute_stats_match_numpy_with_nan_and_inf():
    rng = np.random.default_rng(1)
    vectors = rng.normal(size=(500, 3)).astype(np.float32)
    vectors[3, 1], vectors[7, 0], vectors[7, 2] = np.nan, np.inf, np.nan
    scalars = rng.uniform(0, 5, 300)
    scalars[:4] = [np.nan, -np.inf, np.inf, np.nan]
    got_v, got_s = attribute_stats(vectors), attribute_stats(scalars)
    assert_stats_equal(got_v, vectors)
    assert_stats_equal(got_s, scalars)
    assert (got_v["nan"], got_v["inf"], got_v["finite"], got_v["of"]) == (2, 1, 498, "magnitude")
    assert (got_s["nan"], got_s["inf"], got_s["of"]) == (2, 2, "value")
    empty = attribute_stats(np.full(3, np.nan))
    assert empty["min"] is None and empty["nan"] == 3


def test_inspect_json_equals_numpy_on_a_known_cache(foam_cache):
    out, water, foam = foam_cache
    r = run_cli("inspect", out, "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)          # stdout is JSON only
    assert set(report["caches"]) == {"water", "foam"}
    for kind, written in (("water", water), ("foam", foam)):
        c = report["caches"][kind]
        assert c["frames"] == {"first": 1, "last": 3, "count": 3, "missing": []}
        assert [p["count"] for p in c["per_frame"]] == [len(written[f]["id"]) for f in (1, 2, 3)]
        assert c["stats_frame"] == 3
        for name, array in written[3].items():
            assert_stats_equal(c["stats"][name], array)
    for p in report["caches"]["foam"]["per_frame"]:
        expected = np.bincount(foam[p["frame"]]["foam_type"], minlength=len(FOAM_TYPES))
        assert p["counts_by_type"] == {name: int(expected[v]) for name, v in FOAM_TYPES.items()}
    assert report["caches"]["water"]["per_frame"][0]["counts_by_type"] == {"water": len(water[1]["id"])}


def test_foam_report_equals_numpy_per_type_opacity_and_births(foam_cache):
    out, _, foam = foam_cache
    report = json.loads(run_cli("inspect", out, "--json").stdout)["caches"]["foam"]["foam"]
    assert report["frame"] == 3 and report["water"] == {"path": "../water", "fingerprint": "synthetic-water-0"}
    f = foam[3]
    for name, value in FOAM_TYPES.items():
        mask = f["foam_type"] == value
        t = report["types"][name]
        assert t["count"] == mask.sum() > 0
        for attr in ("lifespan", "age", "opacity"):
            values = f[attr][mask].astype(np.float64)
            got = t[attr]
            np.testing.assert_allclose([got["min"], got["mean"], got["p50"], got["max"]],
                                       [values.min(), values.mean(), np.median(values), values.max()], rtol=1e-12)
    assert sum(t["count"] for t in report["types"].values()) == len(f["id"]) and report["other_types"] == 0
    o = f["opacity"]
    assert report["opacity"] == {"invisible": int((o == 0).sum()), "fading": int(((o > 0) & (o < 1)).sum()),
                                 "opaque": int((o == 1).sum()), "outside_0_1": 0}
    assert report["opacity"]["invisible"] > 0 and report["opacity"]["fading"] > 0
    b = report["birth"]
    assert (b["first"], b["last"], b["after_frame"]) == (f["birth_frame"].min(), 3, 0)
    assert b["this_frame"] == (f["birth_frame"] == 3).sum() > 0
    assert b["by_criterion"] == {"acceleration": int((f["birth_criterion"] == 0).sum()),
                                 "wave": int((f["birth_criterion"] == 1).sum()), "other": 0}
    assert b["per_frame"] == [{"frame": k, "born": int((foam[k]["birth_frame"] == k).sum())} for k in (1, 2, 3)]
    text = run_cli("inspect", out / "foam").stdout
    assert f"opacity: {report['opacity']['invisible']} invisible (0)" in text
    assert "births per frame: 1: " in text and "computed from water cache ../water" in text


def test_inspect_usd_foam_prim_counts_by_type(foam_cache):
    from exporters import export

    out, _, foam = foam_cache
    export(out, usd=True, vdb=False, frames="2")
    report = inspect_usd(out / "usd" / "foamfx.usda", frame=2)
    prim = report["prims"]["/foamfx/foam"]
    expected = np.bincount(foam[2]["foam_type"], minlength=len(FOAM_TYPES))
    assert prim["counts_by_type"] == dict({n: int(expected[v]) for n, v in FOAM_TYPES.items()}, other=0)
    assert_stats_equal(prim["stats"]["displayOpacity"], foam[2]["opacity"])
    assert "counts_by_type" not in report["prims"]["/foamfx/water"]


def test_inspect_one_frame_and_importable_functions(water_cache):
    out, water = water_cache
    report = inspect_cache(out / "water", frame=2)
    c = report["caches"]["water"]
    assert [p["frame"] for p in c["per_frame"]] == [2] and c["stats_frame"] == 2
    assert_stats_equal(c["stats"]["velocity"], water[2]["velocity"])
    same = inspect_path(out / "water" / "frame_000002.npz")
    assert same["caches"]["water"]["stats"] == c["stats"]


def write_nan_cache(src, dst):
    """Copy a cache and overwrite frame 2 with np.savez directly (CacheWriter refuses NaN): the
    copy is in the format 1 layout, which a reader of format 2 still opens."""
    shutil.copytree(src, dst)
    write_old_layout(dst)
    path = dst / "frame_000002.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["omega"][5] = np.nan
    arrays["velocity"][:3, 0] = np.nan
    np.savez(path, **arrays)
    assert META_KEY in arrays
    return arrays


def test_inspect_counts_nan_and_keeps_stats_finite(water_cache, tmp_path):
    out, _ = water_cache
    arrays = write_nan_cache(out / "water", tmp_path / "nan")
    report = inspect_cache(tmp_path / "nan", frame=2)["caches"]["water"]   # kind from the manifest
    assert report["stats"]["omega"]["nan"] == 3 and report["stats"]["velocity"]["nan"] == 3
    assert_stats_equal(report["stats"]["omega"], arrays["omega"])


def test_inspect_usd_points_counts_and_primvar_stats(tmp_path):
    from pxr import Sdf, Usd, UsdGeom, Vt

    path = tmp_path / "foam.usda"
    stage = Usd.Stage.CreateNew(str(path))
    points = UsdGeom.Points.Define(stage, "/foamfx/foam")
    rng = np.random.default_rng(2)
    written = {}
    for t, n in ((1, 20), (2, 35)):
        p = rng.normal(size=(n, 3)).astype(np.float32)
        life = rng.uniform(0, 3, n).astype(np.float32)
        points.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), t)
        points.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.arange(n, dtype=np.int64)), t)
        pv = UsdGeom.PrimvarsAPI(points).CreatePrimvar("lifespan", Sdf.ValueTypeNames.FloatArray,
                                                       UsdGeom.Tokens.vertex)
        pv.Set(Vt.FloatArray.FromNumpy(life), t)
        written[t] = (p, life)
    stage.GetRootLayer().Save()
    report = inspect_usd(path)
    prim = report["prims"]["/foamfx/foam"]
    assert prim["type"] == "Points" and prim["counts"] == [{"time": 1.0, "count": 20}, {"time": 2.0, "count": 35}]
    assert prim["stats_time"] == 2.0
    assert_stats_equal(prim["stats"]["points"], written[2][0])
    assert_stats_equal(prim["stats"]["lifespan"], written[2][1])
    assert prim["stats"]["lifespan"]["interpolation"] == "vertex"
    assert_stats_equal(inspect_usd(path, frame=1)["prims"]["/foamfx/foam"]["stats"]["lifespan"], written[1][1])


def test_inspect_vdb_grids(tmp_path):
    import pyopenvdb as vdb

    dense = np.zeros((6, 5, 4), np.float32)
    dense[1:4, 1:3, 1:3] = np.arange(12, dtype=np.float32).reshape(3, 2, 2) + 0.5
    grid = vdb.FloatGrid(0.0)
    grid.copyFromArray(dense)
    grid.name, grid.gridClass = "density", vdb.GridClass.FOG_VOLUME
    grid.transform = vdb.createLinearTransform(voxelSize=0.05)
    path = tmp_path / "fluid.0001.vdb"
    vdb.write(str(path), grids=[grid], metadata={"foamfx_frame": 1})
    report = json.loads(run_cli("inspect", path, "--json").stdout)
    g = report["grids"]["density"]
    assert (g["type"], g["class"], g["active_voxels"]) == ("float", "fog volume", 12)
    np.testing.assert_allclose(g["voxel_size"], [0.05] * 3)
    assert (g["min"], g["max"]) == (0.5, 11.5)
    assert report["metadata"]["foamfx_frame"] == 1
    assert inspect_vdb(path)["grids"] == report["grids"]


def test_histogram_png(foam_cache, tmp_path):
    out, _, foam = foam_cache
    png = tmp_path / "hist" / "lifespan.png"
    result = histogram(out, "lifespan", png, frame=2)
    assert result["count"] == len(foam[2]["lifespan"]) and result["frame"] == 2
    assert Image.open(png).size[0] > 100
    code = foamfx_main(["inspect", str(out), "--hist", "omega", "--out", str(tmp_path / "omega.png")])
    assert code == 0 and Image.open(tmp_path / "omega.png").format == "PNG"
    with pytest.raises(FoamfxError, match="attributes: no 'vorticity'"):
        histogram(out, "vorticity", tmp_path / "x.png")


@pytest.mark.parametrize("case", ["missing", "corrupt_frame", "corrupt_manifest", "corrupt_usd", "corrupt_vdb",
                                  "missing_vdb"])
def test_missing_or_corrupt_input_is_one_line_and_exit_2(water_cache, tmp_path, capfd, case):
    out, _ = water_cache
    target = {"missing": tmp_path / "nowhere", "corrupt_frame": out / "water" / "frame_000003.npz",
              "corrupt_manifest": out / "water", "corrupt_usd": tmp_path / "bad.usda",
              "corrupt_vdb": tmp_path / "bad.vdb", "missing_vdb": tmp_path / "none.vdb"}[case]
    if case == "corrupt_frame":
        target.write_bytes(b"PK\x03\x04 not really a zip")
    if case == "corrupt_manifest":
        (out / "water" / "manifest.json").write_text("{ not json")
    if case == "corrupt_usd":
        target.write_text("#usda 1.0\n( this is not usd")
    if case == "corrupt_vdb":
        target.write_bytes(b"\x00" * 64)
    code = foamfx_main(["inspect", str(target), "--json"])
    captured = capfd.readouterr()          # file-descriptor level: catches pxr / OpenVDB C++ output too
    assert code == 2 and captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("foamfx: error:") and target.name in lines[0]


def test_inspect_cli_subprocess_error_exit_status(tmp_path):
    r = run_cli("inspect", tmp_path / "missing_dir")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0 and "missing_dir: no such file or directory" in r.stderr


def run_example(name, *args):
    return subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], capture_output=True, text=True)


def test_example_scripts_pass_on_a_good_cache(water_cache):
    out, water = water_cache
    r = run_example("check_omega.py", out)
    assert r.returncode == 0, r.stderr
    lines = [ln.split() for ln in r.stdout.splitlines()[2:]]
    max_omega = {int(ln[0]): float(ln[1]) for ln in lines}
    expected = {f: np.linalg.norm(water[f]["omega"].astype(np.float64), axis=1).max() for f in water}
    assert max_omega.keys() == expected.keys()
    for f in expected:
        assert max_omega[f] == pytest.approx(expected[f], rel=1e-3)
    r = run_example("compare_frames.py", out, 1, 3)
    assert r.returncode == 0, r.stderr
    common = len(np.intersect1d(water[1]["id"], water[3]["id"]))
    assert f"tracked {common}," in r.stdout


def test_example_scripts_fail_on_nan_and_on_thresholds(water_cache, tmp_path):
    out, _ = water_cache
    write_nan_cache(out / "water", tmp_path / "nan")
    r = run_example("check_omega.py", tmp_path / "nan")
    assert r.returncode == 1 and "frame 2: omega: 3 NaN/Inf values" in r.stderr
    r = run_example("compare_frames.py", tmp_path / "nan", 1, 2)
    assert r.returncode == 1 and "non-finite velocity" in r.stderr
    assert run_example("check_omega.py", out, "--max-omega", "0.5").returncode == 1
    assert run_example("compare_frames.py", out, "--max-dv", "0.01").returncode == 1
    assert run_example("check_omega.py", tmp_path / "nowhere").returncode == 2
