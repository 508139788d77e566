"""validate-export: clean exports pass, deliberately broken copies are caught."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foamfx.core.errors import FoamfxError
from exporters.pipeline import export
from exporters.layout import usd_frame_path, vdb_frame_path
from exporters.checks import validate_export

from pxr import Sdf, Usd, UsdValidation, Vt  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def exported(foam_cache):
    out, water, foam = foam_cache
    export(out, usd=True, vdb=True, points=True)
    return out


def _broken_copy(out, tmp_path, name):
    """A copy of the export to break; the caches come along so paths stay relative."""
    copy = tmp_path / name
    shutil.copytree(out, copy)
    return copy


def _edit_frame_layer(path, edit):
    layer = Sdf.Layer.FindOrOpen(str(path))
    edit(layer)
    layer.Save()
    layer.Reload(True)


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "foamfx", *map(str, args)], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=300)


def test_clean_export_has_no_findings(exported):
    assert validate_export(exported) == []
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    layers = [exported / "usd" / "foamfx.usda"] + sorted((exported / "usd" / "frames").glob("*.usdc"))
    for path in layers:
        errors = [e for e in UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
                  if not e.HasNoError() and e.GetType() == UsdValidation.ValidationErrorType.Error]
        assert errors == [], (path, [e.GetMessage() for e in errors])
    run = _cli("validate-export", exported)
    assert run.returncode == 0 and "valid" in run.stdout, run.stdout + run.stderr


def test_missing_extent_is_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "no_extent")
    _edit_frame_layer(usd_frame_path(bad, 2),
                      lambda layer: layer.GetPrimAtPath("/foamfx/water").RemoveProperty(
                          layer.GetPropertyAtPath("/foamfx/water.extent")))
    findings = validate_export(bad)
    assert any("/foamfx/water.extent @t=2" in f and "not authored" in f for f in findings), findings
    assert not any("t=1" in f or "t=3" in f for f in findings), findings


def test_wrong_primvar_length_is_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "short_primvar")

    def shorten(layer):
        attr = layer.GetAttributeAtPath("/foamfx/foam.primvars:lifespan")
        short = Vt.FloatArray.FromNumpy(np.ones(5, dtype=np.float32))
        layer.SetTimeSample(attr.path, 3.0, short)

    _edit_frame_layer(usd_frame_path(bad, 3), shorten)
    findings = validate_export(bad)
    assert any("/foamfx/foam.primvars:lifespan @t=3: length 5 != 320" in f for f in findings), findings


def test_wrong_extent_and_ids_length_are_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "bad_extent")

    def damage(layer):
        layer.SetTimeSample(Sdf.Path("/foamfx/waterPoints.extent"), 1.0,
                            Vt.Vec3fArray([(0, 0, 0), (0.5, 0.5, 0.5)]))
        layer.SetTimeSample(Sdf.Path("/foamfx/waterPoints.ids"), 1.0, Vt.Int64Array.FromNumpy(np.arange(3)))

    _edit_frame_layer(usd_frame_path(bad, 1), damage)
    findings = validate_export(bad)
    assert any("/foamfx/waterPoints.extent @t=1: authored" in f for f in findings), findings
    assert any("/foamfx/waterPoints.ids @t=1: length 3 != point count 200" in f for f in findings), findings


def test_missing_and_corrupt_vdb_files_are_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "no_vdb")
    vdb_frame_path(bad, 2).unlink()
    path3 = vdb_frame_path(bad, 3)
    path3.write_bytes(path3.read_bytes()[:200])
    findings = validate_export(bad)
    assert any("filePath @t=2" in f and "does not resolve" in f for f in findings), findings
    assert any(str(path3) in f and ("unreadable" in f or "vdb_print" in f) for f in findings), findings
    assert any("UnresolvableDependency" in f or "MissingReference" in f for f in findings), findings
    run = _cli("validate-export", bad, "--quiet")
    assert run.returncode == 1
    lines = run.stdout.strip().splitlines()
    assert len(lines) == len(findings) and all(line.strip() for line in lines)


def test_wrong_grid_name_and_missing_root_metadata_are_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "bad_root")
    root = Sdf.Layer.FindOrOpen(str(bad / "usd" / "foamfx.usda"))
    root.GetAttributeAtPath("/foamfx/volume/vel.fieldName").default = "velocity"
    root.pseudoRoot.ClearInfo("metersPerUnit")
    root.Save()
    root.Reload(True)
    findings = validate_export(bad)
    assert any("grid 'velocity' missing" in f for f in findings), findings
    assert any("metersPerUnit not authored" in f for f in findings), findings


def test_nothing_exported_is_a_one_line_error(tmp_path):
    with pytest.raises(FoamfxError, match="nothing exported"):
        validate_export(tmp_path)
    run = _cli("validate-export", tmp_path / "missing")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "missing" in run.stderr


def _edit_root_topology(out, edit):
    """Edit the topology layer: primvar metadata (type, interpolation) lives there, not in the clips."""
    _edit_frame_layer(out / "usd" / "foamfx.topology.usda", edit)


def test_foam_values_out_of_range_are_caught(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "foam_values")

    def damage(layer):
        for prim in ("/foamfx/foam", "/foamfx/foamPoints"):
            for name, value in (("displayOpacity", [1.5, -0.1]), ("lifespan", [-1.0])):
                path = Sdf.Path(f"{prim}.primvars:{name}")
                a = np.asarray(layer.QueryTimeSample(path, 2.0), dtype=np.float32).copy()
                a[:len(value)] = value
                layer.SetTimeSample(path, 2.0, Vt.FloatArray.FromNumpy(a))
            for name, value in (("foamType", [4, -1, 7]), ("birthCriterion", [2]), ("birthFrame", [3])):
                path = Sdf.Path(f"{prim}.primvars:{name}")
                a = np.asarray(layer.QueryTimeSample(path, 2.0), dtype=np.int32).copy()
                a[:len(value)] = value
                layer.SetTimeSample(path, 2.0, Vt.IntArray.FromNumpy(a))

    _edit_frame_layer(usd_frame_path(bad, 2), damage)
    findings = validate_export(bad)
    for prim in ("/foamfx/foam", "/foamfx/foamPoints"):
        for expected in (f"{prim}.primvars:displayOpacity @t=2: 2 of 310 values not in [0, 1] (min -0.1, max 1.5)",
                         f"{prim}.primvars:foamType @t=2: 3 of 310 values not a foam type 0..3",
                         f"{prim}.primvars:birthCriterion @t=2: 1 of 310 values not a birth criterion 0..1",
                         f"{prim}.primvars:lifespan @t=2: 1 of 310 values not >= 0 s",
                         f"{prim}.primvars:birthFrame @t=2: 1 of 310 particles born after frame 2"):
            assert any(expected in f for f in findings), (expected, findings)
    assert not any("t=1" in f or "t=3" in f for f in findings), findings
    assert validate_export(exported) == []  # the original is untouched


def test_foam_primvar_names_interpolation_and_element_size_are_checked(exported, tmp_path):
    bad = _broken_copy(exported, tmp_path, "foam_schema")

    def damage(layer):
        foam = layer.GetPrimAtPath("/foamfx/foam")
        foam.RemoveProperty(layer.GetPropertyAtPath("/foamfx/foam.primvars:age"))
        layer.GetAttributeAtPath("/foamfx/foam.primvars:omegaPf").SetInfo("interpolation", "uniform")
        layer.GetAttributeAtPath("/foamfx/foamPoints.primvars:lifespan").SetInfo("elementSize", 2)
        extra = Sdf.AttributeSpec(foam, "primvars:opacity", Sdf.ValueTypeNames.FloatArray)
        extra.SetInfo("interpolation", "vertex")
        extra.default = Vt.FloatArray(3)

    _edit_root_topology(bad, damage)
    findings = validate_export(bad)
    for expected in ("/foamfx/foam: primvars:age missing (the cache has it)",
                     "/foamfx/foam.primvars:omegaPf: interpolation 'uniform', expected 'vertex'",
                     "/foamfx/foamPoints.primvars:lifespan: elementSize 2, expected 1",
                     "/foamfx/foam: primvars:opacity is not an attribute of the cache"):
        assert any(expected in f for f in findings), (expected, findings)
    assert not any("/foamfx/foamPoints: primvars:age" in f for f in findings)


def test_export_that_no_longer_matches_the_foam_cache_is_caught(exported, tmp_path):
    from conftest import write_synthetic_cache

    bad = _broken_copy(exported, tmp_path, "stale")
    # the foam was re-tuned after the export: a new foam cache with other particles
    write_synthetic_cache(bad / "foam", "foam", count=290, seed=7)

    def reorder(layer):
        path = Sdf.Path("/foamfx/water.ids")
        ids = np.asarray(layer.QueryTimeSample(path, 2.0))
        layer.SetTimeSample(path, 2.0, Vt.Int64Array.FromNumpy(ids[::-1].copy()))

    _edit_frame_layer(usd_frame_path(bad, 2), reorder)
    findings = validate_export(bad)
    for f in (1, 2, 3):
        held = 290 + 10 * (f - 1)
        expected = f"/foamfx/foam @t={f}: {300 + 10 * (f - 1)} points but {bad / 'foam' / f'frame_{f:06d}.npz'} " \
                   f"holds {held}"
        assert any(expected in x for x in findings), (expected, findings)
    assert any("/foamfx/water.ids @t=2: differ from the ids in" in x for x in findings), findings
    assert not any("/foamfx/water.ids @t=1" in x or "/foamfx/water.ids @t=3" in x for x in findings)


def test_vdb_without_foam_density_is_caught(exported, tmp_path):
    import pyopenvdb as vdb

    bad = _broken_copy(exported, tmp_path, "no_foam_grid")
    path = vdb_frame_path(bad, 1)
    grids, meta = vdb.readAll(str(path))
    vdb.write(str(path), grids=[g for g in grids if g.name != "foam_density"], metadata=meta)
    findings = validate_export(bad)
    assert any(f"{path}: grid 'foam_density' missing" in f for f in findings), findings
    assert any("grid 'foam_density' missing in" in f and "t=1" in f for f in findings), findings  # the volume field


def test_foam_that_starts_later_exports_empty_prims_and_validates(tmp_path):
    from conftest import write_synthetic_cache
    from pxr import UsdGeom

    out = tmp_path / "out"
    write_synthetic_cache(out / "water", "water", frames=(1, 2, 3))
    foam = write_synthetic_cache(out / "foam", "foam", frames=(2, 3), count=120, seed=3)
    export(out, usd=True, vdb=True, points=True)
    assert validate_export(out) == []
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    for path in ("/foamfx/foam", "/foamfx/foamPoints"):
        prim = stage.GetPrimAtPath(path)
        positions = prim.GetAttribute("positions" if "Points" not in path else "points")
        assert len(positions.Get(1)) == 0 and len(positions.Get(2)) == len(foam[2]["id"])
        assert len(UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayOpacity").Get(1)) == 0
