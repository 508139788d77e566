"""PLY and VTU point clouds read back with meshio hold every cache attribute."""

import meshio
import numpy as np

from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES
from exporters.pipeline import export
from exporters.layout import points_frame_path


def _ply_value(data, name, components):
    if components == 1:
        return data[name]
    suffixes = ("x", "y", "z") if components == 3 else [str(c) for c in range(components)]
    return np.stack([data[f"{name}_{s}"] for s in suffixes], axis=1)


def test_ply_holds_every_attribute(foam_cache):
    out, water, foam = foam_cache
    report = export(out, usd=False, vdb=False, ply=True)
    assert report.count("ply") == 6
    for kind, frames, attributes in (("water", water, WATER_ATTRIBUTES), ("foam", foam, FOAM_ATTRIBUTES)):
        for frame, written in frames.items():
            path = points_frame_path(out, kind, frame, "ply")
            assert path.name == f"{kind}.{frame:04d}.ply"
            mesh = meshio.read(path)
            np.testing.assert_array_equal(mesh.points, written["position"])
            for name, spec in attributes.items():
                if name == "position":
                    continue
                got = _ply_value(mesh.point_data, name, spec.components)
                if name == "id":  # ids above 2^31 travel as exact doubles
                    assert got.dtype == np.float64
                    np.testing.assert_array_equal(got.astype(np.int64), written["id"])
                else:
                    np.testing.assert_array_equal(got, written[name], err_msg=f"{path} {name}")


def test_vtu_holds_every_attribute_with_its_dtype(foam_cache):
    out, water, foam = foam_cache
    export(out, usd=False, vdb=False, vtu=True)
    for kind, frames, attributes in (("water", water, WATER_ATTRIBUTES), ("foam", foam, FOAM_ATTRIBUTES)):
        for frame, written in frames.items():
            mesh = meshio.read(points_frame_path(out, kind, frame, "vtu"))
            np.testing.assert_array_equal(mesh.points, written["position"])
            assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == len(written["id"])
            for name in attributes:
                if name == "position":
                    continue
                got = mesh.point_data[name]
                assert got.dtype == written[name].dtype, name
                np.testing.assert_array_equal(got, written[name])


def test_small_ids_stay_integers_in_ply(tmp_path):
    from conftest import write_synthetic_cache

    from exporters.ply import ply_columns

    written = write_synthetic_cache(tmp_path / "out" / "foam", "foam", frames=(1,), count=20)
    arrays = dict(written[1])
    arrays["id"] = np.arange(20, dtype=np.int64)
    columns = ply_columns(FOAM_ATTRIBUTES, arrays)
    assert columns["id"].dtype == np.int32 and columns["foam_type"].dtype == np.int32
    assert {"omega_x", "omega_y", "omega_z", "lifespan"} <= set(columns)
