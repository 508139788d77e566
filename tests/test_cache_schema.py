"""Readers that check (foamfx.io.cache_schema): every damaged manifest or frame is one line, exit 2, file and field."""

import io
import json
import zipfile

import numpy as np
import pytest

import foamfx
from foamfx.io.cache import CacheError
from foamfx.cli.main import main
from helpers import assert_one_line, write_old_layout


def run_inspect(capsys, path):
    status = main(["inspect", str(path), "--json"])
    captured = capsys.readouterr()
    return status, captured.err


def edit_manifest(folder, change):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))
    return path


def _set(*keys, value):
    def change(m):
        for k in keys[:-1]:
            m = m[k]
        m[keys[-1]] = value
    return change


def _delete(*keys):
    def change(m):
        for k in keys[:-1]:
            m = m[k]
        del m[keys[-1]]
    return change


@pytest.mark.parametrize("change, field", [
    (_set("attributes", value=[1, 2]), "attributes"),
    (_delete("attributes", "position", "dtype"), "attributes.position.dtype"),
    (_set("attributes", "omega", "components", value="three"), "attributes.omega.components"),
    (_set("attributes", "velocity", "dtype", value="complex256"), "attributes.velocity.dtype"),
    (_delete("dx"), "dx"),
    (_set("dx", value="big"), "dx"),
    (_set("particle_radius", value=-1.0), "particle_radius"),
    (_set("particle_radius", value=float("inf")), "particle_radius"),
    (_set("fps", value="thirty"), "fps"),
    (_set("domain", "resolution", value=[20, 20]), "domain.resolution"),
    (_set("frame_end", value=0), "frame_end"),
    (_delete("attributes", "id"), "attributes.id"),
])
def test_a_damaged_manifest_names_the_file_and_field(water_cache, capsys, change, field):
    out, _ = water_cache
    path = edit_manifest(out / "water", change)
    assert_one_line(*run_inspect(capsys, out), str(path), field)


def test_a_manifest_that_is_a_folder_or_deeply_nested(water_cache, capsys, tmp_path):
    out, _ = water_cache
    manifest = out / "water" / "manifest.json"
    manifest.unlink()
    manifest.mkdir()
    assert_one_line(*run_inspect(capsys, out), str(manifest))
    manifest.rmdir()
    manifest.write_text("[" * 100_000 + "]" * 100_000)
    assert_one_line(*run_inspect(capsys, out), str(manifest))


def rewrite_frame(path, replace):
    """Rewrite the .npz at ``path`` with members replaced: ``{member: bytes}``."""
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    members.update(replace)
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


def npy_bytes(array):
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def lying_header(shape, dtype="<f4", data=b"\0" * 64):
    """An .npy member whose header claims ``shape`` but holds only ``data``."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue() + data


@pytest.mark.parametrize("damage, needle", [
    (lambda n: {"__meta__.npy": npy_bytes(np.array(json.dumps([1, 2, 3])))}, "__meta__"),
    (lambda n: {"__meta__.npy": npy_bytes(np.array(json.dumps({"frame": 2, "count": "many"})))},
     "__meta__: count"),
    (lambda n: {"position.npy": lying_header((10**12, 3))}, "'position'"),
    (lambda n: {"position.npy": npy_bytes(np.zeros((n, 3), dtype=np.float64))}, "'position'"),
    (lambda n: {"velocity.npy": npy_bytes(np.zeros((n + 1, 3), dtype=np.float32))}, "'velocity'"),
    (lambda n: {"omega.npy": lying_header((n, 3), data=b"\0" * 12)}, "'omega'"),
])
def test_a_damaged_frame_names_the_file_and_attribute(water_cache, capsys, damage, needle):
    """Frames of format 1 (.npy members; caches written before compression) are checked too."""
    out, written = water_cache
    write_old_layout(out / "water")
    path = out / "water" / "frame_000002.npz"
    rewrite_frame(path, damage(len(written[2]["id"])))
    assert_one_line(*run_inspect(capsys, out), str(path), needle)
    with pytest.raises(CacheError, match=needle.replace("'", "")):
        foamfx.io.cache.open(out)[2]


def test_a_bare_npy_in_place_of_a_frame(water_cache, capsys):
    out, _ = water_cache
    path = out / "water" / "frame_000003.npz"
    path.write_bytes(npy_bytes(np.zeros((5, 3), dtype=np.float32)))
    assert_one_line(*run_inspect(capsys, out), str(path), "not a frame file")


def test_valid_caches_still_open_and_read_back(water_cache, foam_cache):
    """The schema accepts what the writer writes, water and foam (the checks above are not just refusals)."""
    out, written = water_cache
    cache = foamfx.io.cache.open(out)
    for f, arrays in written.items():
        for name, array in arrays.items():
            np.testing.assert_array_equal(cache[f][name], array)
    foam_out, _, foam_written = foam_cache
    foam = foamfx.io.cache.open(foam_out, "foam")
    assert foam.frames == sorted(foam_written) and foam[foam.frames[-1]].count == len(foam_written[3]["id"])
