"""The water cache: round trips, and clear errors for damaged files."""

import json

import numpy as np
import pytest

import foamfx
from foamfx.io.cache import WATER_ATTRIBUTES, CacheWriter
from foamfx.core.errors import CacheError, NumericalError


def test_round_trip_equals_what_was_written(water_cache):
    out, written = water_cache
    cache = foamfx.io.cache.open(out)
    assert cache.frames == sorted(written)
    assert set(cache.attributes) == set(WATER_ATTRIBUTES)
    for f, arrays in written.items():
        frame = cache[f]
        assert frame.count == len(arrays["id"])
        for name, array in arrays.items():
            got = frame[name]
            assert got.dtype == np.dtype(WATER_ATTRIBUTES[name].dtype)
            np.testing.assert_array_equal(got, array)
    # the folder itself opens too, and iteration is in frame order
    assert [fr.frame for fr in foamfx.io.cache.open(out / "water")] == sorted(written)


def test_exported_attributes_are_float32(water_cache):
    out, _ = water_cache
    frame = foamfx.io.cache.open(out)[1]
    for name in ("position", "velocity", "omega", "angular_momentum", "acceleration"):
        assert frame[name].dtype == np.float32
    assert frame["id"].dtype == np.int64


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_damaged_frame_file_names_the_file(water_cache, damage):
    out, _ = water_cache
    path = out / "water" / "frame_000002.npz"
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a zip" * 50)
    else:
        path.write_bytes(b"")
    with pytest.raises(CacheError) as info:
        cache = foamfx.io.cache.open(out)
        frame = cache[2]
        for name in frame:
            frame[name]
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_pickled_arrays_are_refused_not_executed(tmp_path, water_cache):
    out, _ = water_cache
    path = out / "water" / "frame_000001.npz"
    arrays = dict(np.load(path))
    arrays["position"] = np.array([object()] * 3, dtype=object)  # needs pickle to load
    np.savez(path, **arrays)
    with pytest.raises(CacheError, match="frame_000001.npz"):
        foamfx.io.cache.open(out)[1]["position"]


def test_missing_and_corrupt_manifest(tmp_path, water_cache):
    with pytest.raises(CacheError, match="no such file"):
        foamfx.io.cache.open(tmp_path / "nowhere")
    with pytest.raises(CacheError, match="no foamfx cache here"):
        foamfx.io.cache.open(tmp_path)
    out, _ = water_cache
    (out / "water" / "manifest.json").write_text("{ half")
    with pytest.raises(CacheError, match="manifest.json: corrupt manifest"):
        foamfx.io.cache.open(out)


def test_writer_refuses_nan_and_wrong_shapes(tmp_path):
    writer = CacheWriter(tmp_path / "water", WATER_ATTRIBUTES)
    n = 4
    arrays = {name: np.zeros(spec.shape(n), dtype=spec.dtype) for name, spec in WATER_ATTRIBUTES.items()}
    arrays["omega"][1, 2] = np.nan
    with pytest.raises(NumericalError, match="omega"):
        writer.write_frame(1, arrays)
    arrays["omega"][1, 2] = 0.0
    arrays["velocity"] = np.zeros((n, 2))
    with pytest.raises(ValueError, match="velocity"):
        writer.write_frame(1, arrays)
    assert not list((tmp_path / "water").glob("*.npz"))  # nothing half-written


def test_frame_metadata_is_plain_json(water_cache):
    out, _ = water_cache
    with np.load(out / "water" / "frame_000003.npz", allow_pickle=False) as data:
        meta = json.loads(str(data["__meta__"]))
    assert meta["frame"] == 3 and meta["count"] == 220
