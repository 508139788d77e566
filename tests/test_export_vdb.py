"""OpenVDB export: grids read back with pyopenvdb and vdb_print, and the USD volume."""

import shutil
import subprocess

import numpy as np
import pytest
from conftest import make_manifest

from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES, CacheWriter
from exporters import raster
from exporters.pipeline import export
from exporters.layout import vdb_frame_path

import pyopenvdb as vdb  # noqa: E402 - installed by bootstrap.sh: missing is a failure
from pxr import Usd, UsdVol  # noqa: E402

DX = 0.05


def _water(tmp_path, positions, velocity=None, omega=None, dx=DX, origin=(0.0, 0.0, 0.0)):
    """A one-frame water cache holding exactly these particles."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = len(positions)
    manifest = make_manifest("water", [1], dx=dx)
    manifest["domain"]["origin"] = list(origin)
    writer = CacheWriter(tmp_path / "out" / "water", WATER_ATTRIBUTES)
    writer.write_manifest(manifest)
    zeros = np.zeros((n, 3))
    arrays = {name: np.zeros(spec.shape(n)) for name, spec in WATER_ATTRIBUTES.items()}
    writer.write_frame(1, arrays | {"id": np.arange(n), "position": positions,
                                    "velocity": zeros if velocity is None else np.broadcast_to(velocity, (n, 3)),
                                    "omega": zeros if omega is None else np.broadcast_to(omega, (n, 3))})
    return tmp_path / "out", manifest


def _dense(grid, pad=0):
    """(values, lo): the grid's active bounding box (+pad) as a dense array."""
    lo, hi = grid.evalActiveVoxelBoundingBox()
    lo = np.array(lo) - pad
    hi = np.array(hi) + pad
    shape = tuple(int(x) for x in hi - lo + 1)
    if grid.valueTypeName == "vec3s":
        shape += (3,)
    values = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(values, ijk=tuple(int(x) for x in lo))
    return values, lo


def _block(lo_cell, hi_cell, dx=DX, seed=0):
    """Eight jittered particles per cell over cells lo_cell..hi_cell-1, like the solver seeds."""
    rng = np.random.default_rng(seed)
    axes = [np.arange(2 * a, 2 * b) for a, b in zip(lo_cell, hi_cell)]
    sub = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float64)
    return (sub + 0.5 + rng.uniform(-0.25, 0.25, sub.shape)) * dx / 2


def test_grids_classes_transform_and_metadata(foam_cache):
    out, water, _ = foam_cache
    export(out, usd=False, vdb=True)
    for frame in water:
        path = vdb_frame_path(out, frame)
        assert path.name == f"foamfx.{frame:04d}.vdb"
        grids, meta = vdb.readAll(str(path))
        assert meta["frame"] == frame and meta["foamfx_version"]
        by_name = {g.name: g for g in grids}
        assert set(by_name) == {"density", "surface", "vel", "omega", "foam_density"}
        assert by_name["density"].gridClass == vdb.GridClass.FOG_VOLUME
        assert by_name["foam_density"].gridClass == vdb.GridClass.FOG_VOLUME
        assert by_name["surface"].gridClass == vdb.GridClass.LEVEL_SET
        assert by_name["surface"].background == pytest.approx(3 * DX, rel=1e-3)  # stored as half
        for name in ("vel", "omega"):
            assert by_name[name].valueTypeName == "vec3s"
            assert by_name[name].vectorType == vdb.VectorType.CONTRAVARIANT_RELATIVE
        for g in grids:
            assert g.transform.voxelSize() == pytest.approx((DX,) * 3)
            # voxel centres at integer ijk; voxel (0,0,0) is the domain's first cell
            assert g.transform.indexToWorld((0, 0, 0)) == pytest.approx((DX / 2,) * 3)
            assert g.transform.indexToWorld((4, 7, 2)) == pytest.approx((4.5 * DX, 7.5 * DX, 2.5 * DX))
            assert g["foamfx_frame"] == frame
            assert g.activeVoxelCount() > 0
        header = {g.name: g.metadata for g in vdb.readAllGridMetadata(str(path))}
        assert all(m.get("is_saved_as_half_float") for m in header.values())


@pytest.mark.parametrize("x", [(0.337, 0.512, 0.263), (0.0251, 0.9999, 0.4012)])
def test_single_particle_lands_in_the_voxel_that_contains_it(tmp_path, x):
    out, _ = _water(tmp_path, [x], velocity=(1.0, -2.0, 0.5), origin=(0.0, 0.0, 0.0))
    export(out, usd=False, vdb=True, half=False)
    grids = {g.name: g for g in vdb.readAll(str(vdb_frame_path(out, 1)))[0]}
    density, lo = _dense(grids["density"], pad=1)
    peak = tuple(int(i) for i in np.array(np.unravel_index(np.argmax(density), density.shape)) + lo)
    assert peak == tuple(int(i) for i in np.floor(np.array(x) / DX))  # the cell holding x
    assert peak == grids["density"].transform.worldToIndexCellCentered(x)
    centre = np.array(grids["density"].transform.indexToWorld(peak))
    assert np.all(np.abs(centre - np.array(x)) <= DX / 2 + 1e-9)
    vel, vlo = _dense(grids["vel"])
    active = np.abs(vel).sum(-1) > 0
    np.testing.assert_allclose(vel[active], np.tile([1.0, -2.0, 0.5], (active.sum(), 1)), rtol=1e-6)


@pytest.mark.parametrize("voxel", [None, 0.025])
def test_density_integral_is_count_times_particle_volume(foam_cache, voxel):
    out, water, foam = foam_cache
    export(out, usd=False, vdb=True, voxel_size=voxel)
    water_volume = (0.5 * DX) ** 3  # manifest: particle_mass = 1000 dx^3 / 8, water 1000 kg/m^3
    foam_volume = 4.0 / 3.0 * np.pi * (0.2 * DX) ** 3  # a sphere of the foam splat radius (conftest: 0.2 dx)
    for frame in water:
        grids = {g.name: g for g in vdb.readAll(str(vdb_frame_path(out, frame)))[0]}
        size = grids["density"].transform.voxelSize()[0]
        assert size == pytest.approx(voxel or DX)
        # foam counts by opacity: newborn (0) and dying foam weigh less than a whole particle
        visible = float(foam[frame]["opacity"].astype(np.float64).sum())
        assert 0.5 * len(foam[frame]["id"]) < visible < len(foam[frame]["id"])
        for name, expected in (("density", len(water[frame]["id"]) * water_volume),
                               ("foam_density", visible * foam_volume)):
            values, _ = _dense(grids[name])
            integral = float(values.astype(np.float64).sum()) * size ** 3
            # the trilinear splat conserves mass; half floats round each voxel to ~5e-4
            assert integral == pytest.approx(expected, rel=1e-4), name


def _foam(tmp_path, positions, opacity):
    """A one-frame foam cache (next to an empty water cache) holding exactly these particles."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = len(positions)
    out, _ = _water(tmp_path, np.zeros((0, 3)))
    writer = CacheWriter(out / "foam", FOAM_ATTRIBUTES)
    writer.write_manifest(make_manifest("foam", [1]))
    arrays = {name: np.zeros(spec.shape(n)) for name, spec in FOAM_ATTRIBUTES.items()}
    arrays.update(id=np.arange(n), position=positions, opacity=opacity, lifespan=np.ones(n))
    writer.write_frame(1, arrays)
    return out


def test_foam_density_is_the_opacity_weighted_trilinear_splat(tmp_path):
    # voxel centres at (i + 0.5) dx: the first particle sits a quarter voxel past the centre of (6, 9, 4)
    # in x, the second (invisible) 6 voxels further, the third (opaque) on the centre of (6, 15, 4)
    positions = np.array([[6.75, 9.5, 4.5], [12.75, 9.5, 4.5], [6.5, 15.5, 4.5]]) * DX
    out = _foam(tmp_path, positions, opacity=[0.5, 0.0, 1.0])
    export(out, usd=False, vdb=True, half=False)
    grid = {g.name: g for g in vdb.readAll(str(vdb_frame_path(out, 1)))[0]}["foam_density"]
    acc = grid.getConstAccessor()
    unit = 4.0 / 3.0 * np.pi * (0.2 * DX) ** 3 / DX ** 3  # one fully opaque particle, as a volume fraction
    assert acc.getValue((6, 9, 4)) == pytest.approx(0.5 * 0.75 * unit, rel=1e-6)
    assert acc.getValue((7, 9, 4)) == pytest.approx(0.5 * 0.25 * unit, rel=1e-6)
    assert acc.getValue((6, 15, 4)) == pytest.approx(unit, rel=1e-6)
    assert not acc.isValueOn((12, 9, 4))                                # the invisible one adds nothing
    assert grid.activeVoxelCount() == 3
    values, _ = _dense(grid)
    assert values.sum() == pytest.approx(1.5 * unit, rel=1e-6)


def _nearest_distance(points, particles, chunk=256):
    best = np.full(len(points), np.inf)
    for a in range(0, len(particles), chunk):
        diff = points[:, None, :] - particles[None, a:a + chunk, :]
        best = np.minimum(best, np.sqrt((diff ** 2).sum(-1)).min(1))
    return best


def test_surface_is_a_narrow_band_signed_distance(tmp_path):
    positions = _block((4, 4, 4), (14, 14, 14))  # a water box of 10^3 cells, 8000 particles
    out, _ = _water(tmp_path, positions)
    export(out, usd=False, vdb=True, half=False)
    surface = {g.name: g for g in vdb.readAll(str(vdb_frame_path(out, 1)))[0]}["surface"]
    band = 3 * DX
    values, lo = _dense(surface, pad=1)
    idx = np.stack(np.meshgrid(*[np.arange(a, a + s) for a, s in zip(lo, values.shape)], indexing="ij"), -1)
    acc = surface.getConstAccessor()
    active = np.array([acc.isValueOn(tuple(int(c) for c in ijk)) for ijk in idx.reshape(-1, 3)])
    active = active.reshape(values.shape)
    centres = (DX / 2 + idx * DX).reshape(-1, 3)
    exact = (_nearest_distance(centres, positions) - 0.5 * DX).reshape(values.shape)  # union of spheres
    assert np.all(np.abs(values[active]) < band)
    outside = active & (values > 0)
    inside = active & (values < 0)
    assert outside.sum() > 0 and inside.sum() > 0
    np.testing.assert_allclose(values[outside], exact[outside], atol=0.2 * DX)
    assert np.all(exact[inside] < 1e-6)  # negative only inside the spheres
    assert np.all(exact[outside] > -1e-6)
    # beyond the band: inactive, -background inside (flood fill), +background outside
    assert not acc.isValueOn((9, 9, 9)) and acc.getValue((9, 9, 9)) == pytest.approx(-band)
    assert acc.getValue((9, 40, 9)) == pytest.approx(band)
    # the zero crossing above the box lies within a particle radius of the top particles
    # (linear interpolation between voxel centres: a quarter voxel of slack)
    column = values[9 - lo[0], :, 9 - lo[2]]
    j = int(np.argmax((column[:-1] < 0) & (column[1:] >= 0)))
    ys = (lo[1] + np.arange(len(column)) + 0.5) * DX
    crossing = ys[j] + DX * column[j] / (column[j] - column[j + 1])
    top = positions[:, 1].max()
    assert top - 0.25 * DX < crossing < top + 0.5 * DX + 0.25 * DX


def test_splat_keeps_mass_and_centre_of_mass():
    rng = np.random.default_rng(0)
    positions = rng.uniform(0.2, 0.8, (500, 3)).astype(np.float32)
    translation = np.full(3, 0.05)
    lo = np.array([-2, -2, -2], dtype=np.int64)
    shape = (20, 20, 20)
    width = raster.slab_width(0)
    nslabs = -(-shape[0] // width)
    order = np.empty(500, dtype=np.int64)
    starts = np.empty(nslabs + 1, dtype=np.int64)
    raster.slab_sort(positions, translation, 10.0, int(lo[0]), width, nslabs, order, starts)
    assert sorted(order) == list(range(500))
    weight = np.zeros(shape, dtype=np.float32)
    none = np.zeros((0, 3), dtype=np.float32)
    unused = np.zeros((1, 1, 1, 3), np.float32)
    raster.splat_trilinear(positions, np.zeros(0, np.float32), none, none, translation, 10.0, lo, order, starts,
                           weight, unused, unused)
    assert weight.sum() == pytest.approx(500, rel=1e-5)
    idx = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1) + lo
    centre = (weight[..., None] * (translation + idx * 0.1)).sum((0, 1, 2)) / weight.sum()
    np.testing.assert_allclose(centre, positions.mean(0), atol=1e-5)  # trilinear keeps the first moment
    # per-particle weights: the grid holds the weighted total and the weighted centre
    w = rng.uniform(0.0, 1.0, 500).astype(np.float32)
    weighted = np.zeros(shape, dtype=np.float32)
    raster.splat_trilinear(positions, w, none, none, translation, 10.0, lo, order, starts, weighted, unused, unused)
    assert weighted.sum() == pytest.approx(w.sum(), rel=1e-5)
    centre = (weighted[..., None] * (translation + idx * 0.1)).sum((0, 1, 2)) / weighted.sum()
    np.testing.assert_allclose(centre, (w[:, None] * positions).sum(0) / w.sum(), atol=1e-5)


def test_vdb_print_reads_every_file_and_volume_fields_resolve(foam_cache):
    out, water, _ = foam_cache
    export(out, usd=True, vdb=True)
    tool = shutil.which("vdb_print")
    assert tool, "vdb_print should be on PATH (Debian package openvdb-tools)"
    for frame in water:
        run = subprocess.run([tool, "-l", str(vdb_frame_path(out, frame))], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert "Name: density" in run.stdout and "level set" in run.stdout
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    volume = UsdVol.Volume(stage.GetPrimAtPath("/foamfx/volume"))
    fields = volume.GetFieldPaths()
    assert set(fields) == {"density", "surface", "vel", "omega", "foam_density"}
    expect = {"density": ("float", "fogVolume"), "surface": ("float", "levelSet"), "vel": ("float3", "unknown"),
              "omega": ("float3", "unknown"), "foam_density": ("float", "fogVolume")}
    for name, path in fields.items():
        asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(path))
        assert asset.GetFieldNameAttr().Get() == name
        assert (asset.GetFieldDataTypeAttr().Get(), asset.GetFieldClassAttr().Get()) == expect[name]
        if name == "vel":
            assert asset.GetVectorDataRoleHintAttr().Get() == "Vector"
        assert asset.GetFilePathAttr().GetTimeSamples() == [float(f) for f in water]
        for frame in water:
            resolved = asset.GetFilePathAttr().Get(frame).resolvedPath
            assert resolved and resolved == str(vdb_frame_path(out, frame).resolve())
            header = {g.name: g for g in vdb.readAllGridMetadata(resolved)}
            assert header[name].valueTypeName == {"float": "float", "float3": "vec3s"}[expect[name][0]]
    for frame in water:  # extent = active voxels of every grid in that frame's file
        header = vdb.readAllGridMetadata(str(vdb_frame_path(out, frame)))
        lo = np.min([g["file_bbox_min"] for g in header], axis=0)
        hi = np.max([g["file_bbox_max"] for g in header], axis=0)
        expected = [DX / 2 + (lo - 0.5) * DX, DX / 2 + (hi + 0.5) * DX]
        np.testing.assert_allclose(np.asarray(volume.GetExtentAttr().Get(frame)), expected, rtol=1e-6, atol=1e-7)


def test_vdb_export_is_deterministic(foam_cache):
    out, _, _ = foam_cache
    export(out, usd=False, vdb=True, frames="2")
    first = {g.name: _dense(g) for g in vdb.readAll(str(vdb_frame_path(out, 2)))[0]}
    export(out, usd=False, vdb=True, frames="2", force=True)
    second = {g.name: _dense(g) for g in vdb.readAll(str(vdb_frame_path(out, 2)))[0]}
    for name, (values, lo) in first.items():
        np.testing.assert_array_equal(values, second[name][0])
        np.testing.assert_array_equal(lo, second[name][1])
