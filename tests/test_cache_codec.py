"""Compressed cache frames (format 2, foamfx.io.cache_codec): lossless bit for bit, quantized within
its bounds, foam over quantized water within its tolerance, old caches still open, damage named."""

import json
import zipfile

import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.io import cache_codec
from foamfx.io.cache import Attribute, CacheError, CacheWriter
from foamfx.cli.main import main
from foamfx.foam.foam_pass import run_foam
from foamfx.foam.water import WaterFrame
from foamfx.solver.simulate import simulate
from helpers import SCENES, assert_one_line, write_old_layout

DAM = SCENES / "dam_break.toml"


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """The tiny dam break simulated once (lossless), its water written again quantized, and the
    foam pass over each: {"lossless": OUT, "quantized": OUT}."""
    root = tmp_path_factory.mktemp("codec")
    simulate(DAM, root / "lossless", preset="tiny", quiet=True)
    cache_io.recode(root / "lossless" / "water", root / "quantized" / "water", "quantized")
    for name in ("lossless", "quantized"):
        run_foam(DAM, root / name, root / name, preset="tiny", quiet=True)
    return {"lossless": root / "lossless", "quantized": root / "quantized"}


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint8)


def frame_bytes_per_particle(c, f):
    return c.path(f).stat().st_size / c[f].count


# -- lossless -------------------------------------------------------------------------------------

EXTRA = {a.name: a for a in [
    Attribute("weight", "float64", 1, "", "a float64 attribute"),
    Attribute("flags", "uint8", 2, "", "two bytes"),
    Attribute("alive", "bool", 1, "", "a bool"),
    Attribute("tag", "int16", 1, "", "an int16"),
]}


def test_lossless_round_trip_is_bit_exact_for_every_attribute_and_dtype(tmp_path, shots, monkeypatch):
    water = cache_io.open(shots["lossless"])
    foam = cache_io.open(shots["lossless"], "foam")
    assert water.manifest["format_version"] == 2 and water.manifest["compression"]["precision"] == "lossless"
    for c in (water, foam):
        f = c.frames[-1]
        assert c[f].storage == ("blosc2", "lossless") and c[f].count > 100
    # the solver's own frames: L stored as its residual from omega I, decoded to the same bits
    assert water[water.frames[-1]].encoding["angular_momentum"]["stored"] == "residual"
    # every dtype, awkward floats (-0, subnormals, the largest float32), several Blosc2 chunks
    monkeypatch.setattr(cache_codec, "CHUNK_BYTES", 4096)
    rng = np.random.default_rng(3)
    src = water[water.frames[-1]]
    n = src.count
    arrays = {name: np.array(src[name]) for name in src}
    arrays["velocity"][:4] = [[-0.0, 1e-45, -3e-39], [3.4028235e38, -3.4028235e38, 0.0],
                              [1e-30, -1e-30, 2.0], [np.float32(1) / 3, 7.0, -1.5]]
    arrays["angular_momentum"][::7] = rng.normal(size=arrays["angular_momentum"][::7].shape)  # residual too big
    arrays.update(weight=rng.normal(size=n), flags=rng.integers(0, 256, (n, 2), dtype=np.uint8),
                  alive=rng.random(n) < 0.5, tag=rng.integers(-2**15, 2**15, n, dtype=np.int16))
    attributes = {**cache_io.WATER_ATTRIBUTES, **EXTRA}
    writer = CacheWriter(tmp_path / "w", attributes)
    writer.write_manifest({k: v for k, v in water.manifest.items() if k != "attributes"})
    writer.write_frame(5, arrays, {"time": 0.5})
    writer.write_frame(6, {k: a[:0] for k, a in arrays.items()}, {"time": 0.6})  # an empty frame
    back = cache_io.open(tmp_path / "w")
    frame = back[5]
    assert frame.encoding["angular_momentum"]["stored"] == "bits"  # not worth a residual: its own bits
    assert len(cache_codec.chunk_table(frame._npz.zip.read("position.b2"), frame.path, "position.b2")) > 1
    for name, a in arrays.items():
        got = frame[name]
        assert got.dtype == a.dtype and got.shape == a.shape, name
        assert np.array_equal(_bits(got), _bits(a)), name
        out = np.full(a.shape, 1, dtype=a.dtype)  # decoding into a kept array gives the same bits
        assert frame.read(name, out) is out and np.array_equal(_bits(out), _bits(a)), name
    assert all(back[6][name].shape == attributes[name].shape(0) for name in attributes)
    # the residual path with a known answer: L within a few ulps of I omega, some rows off by 1-2
    L = _predicted_L(src, water.manifest["particle_inertia"])
    L.view(np.int32)[::5] += np.int32(2)
    L.view(np.int32)[1::5] -= np.int32(1)
    arrays.update(angular_momentum=L, omega=np.array(src["omega"]))
    writer.write_frame(7, arrays, {"time": 0.7})
    frame = back[7]
    assert frame.encoding["angular_momentum"]["stored"] == "residual"
    assert np.array_equal(_bits(frame["angular_momentum"]), _bits(L))


def _predicted_L(frame, inertia):
    return (frame["omega"].astype(np.float64) * inertia).astype(np.float32)


def test_lossless_is_at_most_48_bytes_per_water_particle(shots):
    water = cache_io.open(shots["lossless"])
    sizes = [frame_bytes_per_particle(water, f) for f in water.frames[1:]]
    assert max(sizes) <= 48.0, sizes  # 72 B uncompressed


# -- quantized ------------------------------------------------------------------------------------

def test_quantized_error_within_its_bounds_per_attribute(shots):
    lossless, quantized = cache_io.open(shots["lossless"]), cache_io.open(shots["quantized"])
    assert quantized.manifest["compression"]["precision"] == "quantized"
    dx = lossless.dx
    for f in lossless.frames[1:]:
        a, b = lossless[f], quantized[f]
        assert b.storage == ("blosc2", "quantized")
        assert b.encoding["position"]["stored"] == "grid"
        assert b.encoding["angular_momentum"]["stored"] == "derived"  # L = I omega (Eq. 13): not stored
        for name in a:
            x, y = a[name], b[name]
            assert y.dtype == x.dtype and y.shape == x.shape, name
            if name == "position":
                err = np.abs(y.astype(np.float64) - x).max()
                assert err <= dx / 1000, (name, err / dx)
            elif x.dtype.kind == "f":
                err = np.abs(y.astype(np.float64) - x)
                assert np.all(err <= 1e-3 * np.abs(x.astype(np.float64))), (name, (err / np.abs(x)).max())
                assert np.any(y != x), name  # really rounded: not the lossless bits
            else:
                assert np.array_equal(x, y), name
        assert frame_bytes_per_particle(quantized, f) <= 24.0


def test_quantized_keeps_the_bound_for_subnormals_and_far_positions(tmp_path):
    """Elements the rounding would move too far keep their bits; positions beyond the int32 grid
    are stored whole: the bounds hold for every particle, not on average."""
    n = 64
    rng = np.random.default_rng(0)
    arrays = {name: rng.normal(size=spec.shape(n)).astype(spec.dtype) for name, spec in cache_io.WATER_ATTRIBUTES.items()}
    arrays["id"] = np.arange(n)
    arrays["velocity"][:3, 0] = [1e-42, -3e-41, 0.0]  # subnormal float32
    arrays["position"][0] = [1e9, 0.0, 0.0]  # 1e9 m / (dx / 512): beyond int32
    writer = CacheWriter(tmp_path / "w", cache_io.WATER_ATTRIBUTES, "quantized")
    writer.write_manifest({"fps": 30.0, "dx": 0.01, "domain": {"origin": [0, 0, 0], "size": [1, 1, 1],
                                                               "resolution": [100, 100, 100]},
                           "particle_inertia": 1e-6})
    writer.write_frame(1, arrays)
    frame = cache_io.open(tmp_path / "w")[1]
    assert frame.encoding["position"]["stored"] == "bits"
    assert np.array_equal(frame["position"], arrays["position"])
    assert np.array_equal(_bits(frame["velocity"][:3, 0]), _bits(arrays["velocity"][:3, 0]))
    assert frame.encoding["angular_momentum"]["stored"] == "bits"  # random L is no I omega
    for name in ("velocity", "omega", "angular_momentum", "acceleration"):
        x = arrays[name].astype(np.float64)
        assert np.all(np.abs(frame[name] - x) <= 1e-3 * np.abs(x)), name


def test_foam_on_quantized_water_within_its_tolerance(shots):
    """docs/cache_format.md: per frame with >= 100 foam, the count within 5 % of the pass over
    the lossless water and at most 35 % of the foam in other 2 dx cells (measured on the tiny
    dam break: 2.7 % and 0.24; a foam pass with another seed differs by 3.5 % and 0.22)."""
    a, b = cache_io.open(shots["lossless"], "foam"), cache_io.open(shots["quantized"], "foam")
    assert a.frames == b.frames
    dx = a.dx
    checked = 0
    totals = [0, 0]
    for f in a.frames:
        fa, fb = a[f], b[f]
        totals[0] += fa.count
        totals[1] += fb.count
        if fa.count < 100:
            continue
        assert abs(fb.count - fa.count) <= 0.05 * fa.count, (f, fa.count, fb.count)
        cells = [np.unique(np.floor(fr["position"] / (2 * dx)).astype(np.int64), axis=0, return_counts=True)
                 for fr in (fa, fb)]
        hist = [dict(zip(map(tuple, k), c)) for k, c in cells]
        moved = sum(abs(hist[0].get(k, 0) - hist[1].get(k, 0)) for k in hist[0].keys() | hist[1].keys())
        assert moved <= 0.35 * (fa.count + fb.count), (f, moved / (fa.count + fb.count))
        checked += 1
    assert checked >= 3
    assert abs(totals[1] - totals[0]) <= 0.02 * totals[0], totals


def test_checkpoints_keep_full_precision_in_quantized_mode(tmp_path):
    """The solver resumes from its checkpoints, never from the frames: a quantized run resumed
    after frame 3 writes the same frames as one that never stopped."""
    simulate(DAM, tmp_path / "once", preset="tiny", frames=(1, 5), quiet=True, cache_precision="quantized")
    simulate(DAM, tmp_path / "twice", preset="tiny", frames=(1, 3), quiet=True, cache_precision="quantized",
             checkpoint_every=1)
    simulate(DAM, tmp_path / "twice", preset="tiny", frames=(1, 5), quiet=True, cache_precision="quantized")
    once, twice = cache_io.open(tmp_path / "once"), cache_io.open(tmp_path / "twice")
    assert once.frames == twice.frames == [1, 2, 3, 4, 5]
    for f in once.frames:
        assert once[f].storage[1] == "quantized"
        for name in once.attributes:
            assert np.array_equal(_bits(once[f][name]), _bits(twice[f][name])), (f, name)


# -- old caches -----------------------------------------------------------------------------------

def test_caches_written_before_compression_still_open(tmp_path, shots):
    import shutil

    shutil.copytree(shots["lossless"] / "water", tmp_path / "water")
    held = write_old_layout(tmp_path / "water")  # the layout np.savez wrote before format 2
    old = cache_io.open(tmp_path)
    assert old.manifest["format_version"] == 1
    new = cache_io.open(shots["lossless"])
    for f in new.frames:
        frame = old[f]
        assert not frame.compressed and frame.storage == ("none", "lossless")
        with zipfile.ZipFile(old.path(f)) as z:
            assert "position.npy" in z.namelist()
        for name in new.attributes:
            assert np.array_equal(_bits(frame[name]), _bits(new[f][name])), (f, name)
            assert np.array_equal(frame[name], held[f][name])
    # the foam pass's reader takes both layouts to the same float64 water
    f = new.frames[-1]
    a, b = WaterFrame.from_cache_frame(old[f], {}), WaterFrame.from_cache_frame(new[f], {})
    for key in ("id", "x", "v", "omega", "acceleration"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key


# -- inspect and damage ---------------------------------------------------------------------------

def test_inspect_shows_codec_and_bytes_per_particle(shots, capsys):
    assert main(["inspect", str(shots["quantized"])]) == 0
    text = capsys.readouterr().out
    water = cache_io.open(shots["quantized"])
    total = sum(water.path(f).stat().st_size for f in water.frames)
    particles = sum(water[f].count for f in water.frames)
    lines = [line for line in text.splitlines() if line.strip().startswith("codec ")]
    assert len(lines) == 2  # water and foam
    assert lines[0].strip().startswith("codec blosc2 (zstd 1, shuffle + bytedelta), quantized: "
                                       f"{total / particles:.1f} B per particle per frame (72 B uncompressed)")
    assert "lossless" in lines[1] and "(92 B uncompressed)" in lines[1]
    assert main(["inspect", str(shots["lossless"] / "water"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["caches"]["water"]
    assert report["storage"]["codec"] == ["blosc2"] and report["storage"]["precision"] == ["lossless"]
    lossless = cache_io.open(shots["lossless"])
    for p in report["per_frame"]:
        assert p["bytes_per_particle"] == pytest.approx(lossless.path(p["frame"]).stat().st_size / p["count"])


def _rewrite_member(path, member, change):
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    members[member] = change(members[member])
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


def _flip_on_disk(path, member):
    """Flip one byte in the middle of ``member``'s data in the file itself (the zip's CRC-32 stays)."""
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    with open(path, "r+b") as f:
        f.seek(info.header_offset + 26)
        name_len, extra_len = int.from_bytes(f.read(2), "little"), int.from_bytes(f.read(2), "little")
        at = info.header_offset + 30 + name_len + extra_len + info.compress_size // 2
        f.seek(at)
        byte = f.read(1)[0]
        f.seek(at)
        f.write(bytes([byte ^ 0x5A]))


def _lying_chunk(data):
    """A Blosc2 chunk header claiming 2^31 - 1 bytes inside."""
    data = bytearray(data)
    data[4:8] = (2**31 - 1).to_bytes(4, "little")
    return bytes(data)


def _meta_without_velocity_record(data):
    import io

    meta = json.loads(str(np.load(io.BytesIO(data))))
    del meta["encoding"]["velocity"]
    buf = io.BytesIO()
    np.save(buf, np.array(json.dumps(meta)))
    return buf.getvalue()


@pytest.mark.parametrize("member, change, needle", [
    ("velocity.b2", None, "'velocity'"),                     # compressed bytes damaged on disk
    ("omega.b2", lambda d: d[:40], "omega.b2"),               # cut short
    ("position.b2", _lying_chunk, "'position'"),              # a header promising 2 GiB
    ("__meta__.npy", _meta_without_velocity_record, "encoding.velocity"),
])
def test_a_corrupted_compressed_frame_is_one_line_naming_the_file(tmp_path, shots, capsys, member, change, needle):
    import shutil

    out = tmp_path / "shot"
    shutil.copytree(shots["lossless"] / "water", out / "water")
    path = out / "water" / "frame_000003.npz"
    if change is None:
        _flip_on_disk(path, member)
    else:
        _rewrite_member(path, member, change)
    status = main(["inspect", str(out), "--frames", "3"])
    assert_one_line(status, capsys.readouterr().err, str(path), needle)
    with pytest.raises(CacheError, match="frame_000003.npz"):
        WaterFrame.from_cache_frame(cache_io.open(out)[3], {})


def test_the_l_prediction_is_the_float64_product_rounded_once():
    """_predicted takes no float64 temporary and gives (of.astype(float64) * scale).astype(float32)."""
    rng = np.random.default_rng(9)
    of = (rng.normal(0.0, 1.0, (40001, 3)) * rng.choice([1e-30, 1e-5, 1.0, 1e20], (40001, 3))).astype(np.float32)
    for scale in (7.947285970052083e-05, 1.0 / 3.0, 2.5e4):
        expected = (of.astype(np.float64) * scale).astype(np.float32)
        assert np.array_equal(cache_codec._predicted(of, scale).view(np.int32), expected.view(np.int32))
