"""``[export] attributes``: what goes to USD and VDB by default, on request, and its size per point."""

import os

import numpy as np
import pytest
from conftest import make_manifest, write_synthetic_cache

from exporters.layout import usd_frame_path, vdb_frame_path
from exporters.pipeline import export
from foamfx.core.errors import FoamfxError
from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES, CacheWriter
from foamfx.scene.outputs import ExportSection

from pxr import Usd, UsdGeom  # noqa: E402

DEFAULT_PRIMVARS = {"water": {"id", "omega"}, "foam": {"id", "omega", "foamType", "lifespan", "age", "displayOpacity"}}


def _shot(tmp_path, count, small_ids=True, frames=(1,)):
    out = tmp_path / "out"
    for kind, attributes, seed in (("water", WATER_ATTRIBUTES, 0), ("foam", FOAM_ATTRIBUTES, 1)):
        written = write_synthetic_cache(tmp_path / f"raw_{kind}", kind, frames=frames, count=count, seed=seed)
        writer = CacheWriter(out / kind, attributes)
        writer.write_manifest(make_manifest(kind, list(frames)))
        for f, arrays in written.items():
            writer.write_frame(f, dict(arrays, id=(arrays["id"] - 2**33) // 3 if small_ids else arrays["id"]))
    return out


def _primvars(stage, path):
    return {str(pv.GetPrimvarName()) for pv in UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(path)).GetPrimvarsWithAuthoredValues()}


def test_default_export_is_the_renderers_set_once_and_under_60_bytes_a_point(tmp_path):
    out = _shot(tmp_path, 5000)
    section = ExportSection()
    export(out, vdb=False, points=section.points, attributes=section.attributes)
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    for kind in ("water", "foam"):
        for prim in (f"/foamfx/{kind}", f"/foamfx/{kind}Points"):
            assert _primvars(stage, prim) == DEFAULT_PRIMVARS[kind], prim
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath(f"/foamfx/{kind}"))
        assert not inst.GetAngularVelocitiesAttr().HasAuthoredValue()  # omega is there once, in rad/s
        assert inst.GetVelocitiesAttr().HasAuthoredValue()
        ids = np.asarray(inst.GetIdsAttr().Get(1))
        id_primvar = UsdGeom.PrimvarsAPI(inst).GetPrimvar("id")
        assert str(id_primvar.GetTypeName()) == "int[]"  # Blender reads int32, not the int64 ids
        np.testing.assert_array_equal(np.asarray(id_primvar.Get(1)), ids)
    points = 2 * 5000
    per_point = os.path.getsize(usd_frame_path(out, 1)) / points
    assert per_point <= 60.0, f"{per_point:.1f} B per point"


def test_attributes_on_request_reach_usd_and_vdb_and_unknown_names_are_refused(tmp_path):
    out = _shot(tmp_path, 300, small_ids=False)
    export(out, attributes=["velocity", "lifespan"])
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    assert _primvars(stage, "/foamfx/foam") == {"id", "lifespan"}
    assert _primvars(stage, "/foamfx/water") == {"id"}
    ids = np.asarray(UsdGeom.PointInstancer(stage.GetPrimAtPath("/foamfx/foam")).GetIdsAttr().Get(1))
    low = np.asarray(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/foamfx/foam")).GetPrimvar("id").Get(1))
    assert ids.max() > 2**32 and len(np.unique(low)) == len(ids)  # ids beyond int32: low bits, still unique
    import pyopenvdb

    grids = {g.name for g in pyopenvdb.readAllGridMetadata(str(vdb_frame_path(out, 1)))}
    assert grids == {"density", "surface", "vel", "foam_density"}  # no omega asked for: no omega grid
    export(out, attributes=["all"], force=True)
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    assert {"angularMomentum", "omegaPf", "birthFrame"} <= _primvars(stage, "/foamfx/foam")
    assert UsdGeom.PointInstancer(stage.GetPrimAtPath("/foamfx/water")).GetAngularVelocitiesAttr().HasAuthoredValue()
    grids = {g.name for g in pyopenvdb.readAllGridMetadata(str(vdb_frame_path(out, 1)))}
    assert "omega" in grids
    with pytest.raises(FoamfxError) as e:
        export(out, attributes=["velocity", "lifespan_"])
    assert "export.attributes" in str(e.value) and "'lifespan_'" in str(e.value) and "\n" not in str(e.value)
