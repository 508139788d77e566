"""Issue 25: every hostile input of the second outside round, one test each, through the real command line.

Each case builds its input from one tiny shot (the fuzz scene, simulated and
foamed once per module), runs ``foamfx.cli.main.main`` under a time limit
(tests/hostile_helpers.py: a hang fails) and checks the answer: exit status 2
with one line naming the file and the key, or exit 0 where the input is
valid; no traceback, no temporary file and no manifest without frames left.
"""

import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from foamfx.core.errors import CacheError
from foamfx.io import cache
from foamfx.cli.main import main

from hostile_helpers import (assert_clean, assert_refused, bounded_main, edit_json, lattice, png_header_claiming,
                             write_ascii_ply, write_binary_ply, write_usd_mesh, write_usd_points,
                             write_usda_strings)
from test_fuzz import TINY


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A finished 2-frame water cache and its foam pass (OUT/water, OUT/foam) of the fuzz scene."""
    root = tmp_path_factory.mktemp("hostile-shot")
    (root / "scene.toml").write_text(TINY)
    out = root / "shot"
    assert main(["sim", str(root / "scene.toml"), "--out", str(out), "--quiet"]) == 0
    assert main(["foam", str(root / "scene.toml"), "--water", str(out), "--out", str(out), "--quiet"]) == 0
    return root


@pytest.fixture
def work(shot, tmp_path):
    """A private copy of the shot and its scene in ``tmp_path``."""
    shutil.copytree(shot / "shot", tmp_path / "shot", symlinks=True)
    shutil.copy(shot / "scene.toml", tmp_path / "scene.toml")
    return tmp_path


def foam_args(work, *extra, out=None):
    return ["foam", work / "scene.toml", "--water", work / "shot", "--out", out or work / "pass", "--quiet", *extra]


def run_case(capsys, work, args):
    status, lines = bounded_main(capsys, args)
    assert_clean(status, lines, work)
    return status, lines


# -- the foam pass ------------------------------------------------------------------------------

FOAM_SETTINGS = [
    ("foam.spacing=1e-9", "foam.spacing"),
    ("foam.spacing=1e-300", "foam.spacing"),
    ("foam.motion.support=5e-324", "foam.motion.support"),
    ("foam.motion.cfl=5e-324", "foam.motion.cfl"),
    ("foam.nodes=[16384, 16384]", "foam.nodes"),
    ("foam.motion.inertia_factor=1e300", "foam.motion.inertia_factor"),
    ("foam.dissolution.lifespan_max=1e300", "foam.dissolution.lifespan_max"),
    ("foam.birth.curvature_iterations=1000000000", "foam.birth.curvature"),  # now curvature_smoothing
    ("foam.birth.curvature_step=5e-324", "birth.curvature_step"),  # infinitely many flow steps
    ("foam.birth.curvature_step=1e-300", "flow steps per frame"),
]


@pytest.mark.parametrize("setting,key", FOAM_SETTINGS, ids=[s for s, _ in FOAM_SETTINGS])
def test_foam_settings_out_of_bounds_are_refused(capsys, work, setting, key):
    status, lines = run_case(capsys, work, foam_args(work, "--set", setting))
    assert_refused(status, lines, key)
    assert not (work / "pass" / "foam" / cache.MANIFEST).exists()


def _fifo(path):
    os.mkfifo(path)
    return path


def _loop(path):
    os.symlink(path.name + ".b", path.with_name(path.name + ".a"))
    os.symlink(path.name + ".a", path.with_name(path.name + ".b"))
    return path.with_name(path.name + ".a")


MASKS = {
    "fifo": _fifo,
    "symlink-loop": _loop,
    "bomb-30000x30000": lambda p: png_header_claiming(p, 30000, 30000),
    "directory": lambda p: (p.mkdir(), p)[1],
}


@pytest.mark.parametrize("how", ["--mask", "foam.birth.mask"])
@pytest.mark.parametrize("kind", list(MASKS))
def test_hostile_masks_are_refused(capsys, work, kind, how):
    mask = MASKS[kind](work / "mask.png")
    extra = ["--mask", mask] if how == "--mask" else ["--set", f"foam.birth.mask={json.dumps(str(mask))}"]
    status, lines = run_case(capsys, work, foam_args(work, *extra))
    assert_refused(status, lines, str(mask), how)


# -- foam caches and resume state -----------------------------------------------------------------

def _flip_byte(path, where=0.5):
    data = bytearray(Path(path).read_bytes())
    i = int(where * len(data))
    data[i] ^= 0xFF
    Path(path).write_bytes(bytes(data))


READERS = {"inspect": ["inspect"], "export": ["export", "--ply"], "render": ["render", "--no-video"]}


def _reader_args(work, reader):
    extra = ["--out", work / "rendered"] if reader == "render" else ["--out", work / "exported"] \
        if reader == "export" else []
    return [*READERS[reader], work / "shot", *extra, "--quiet"] if reader != "inspect" else \
        [*READERS[reader], work / "shot"]


def _attributes(shot_dir, kind, frame):
    with cache.open(shot_dir, kind)[frame] as f:
        return {name: np.array(a) for name, a in f.items()}


def _assert_intact(work, shot, kind, frame):
    """The frame of ``work`` reads back bit for bit as the undamaged one of ``shot``: the flipped byte
    was one no reader uses (a zip header's time stamp or 'made by' field, the central directory's
    file attributes) and the data, which the zip's CRC-32 and Blosc2's headers guard, is whole."""
    damaged, pristine = _attributes(work / "shot", kind, frame), _attributes(shot / "shot", kind, frame)
    assert damaged.keys() == pristine.keys()
    for name in pristine:
        assert np.array_equal(damaged[name], pristine[name], equal_nan=True), name


@pytest.mark.parametrize("reader", list(READERS))
@pytest.mark.parametrize("kind", ["water", "foam"])
@pytest.mark.parametrize("where", [0.05, 0.5, 0.95])
def test_a_flipped_byte_in_a_frame_is_one_line(capsys, shot, work, reader, kind, where):
    frame = work / "shot" / kind / cache.frame_filename(2)
    _flip_byte(frame, where)
    status, lines = run_case(capsys, work, _reader_args(work, reader))
    if status == 0:
        with zipfile.ZipFile(frame) as z:
            damaged = z.testzip()
        if reader == "render":
            # the renderer reads only the attributes it draws: a damaged member it never opens is no
            # harm to its images (inspect and export read every member and refuse the file)
            assert damaged not in ("position.npy", "id.npy", "foam_type.npy", "opacity.npy"), damaged
            assert list((work / "rendered").glob("*.png"))
        if reader != "render" or damaged is None:
            _assert_intact(work, shot, kind, 2)
        return
    assert_refused(status, lines, frame.name)


def _structural_offsets(path, stride):
    """Byte offsets of ``path`` to flip: every byte of each zip header (local and central) and of each
    member's first 128 bytes (the .npy header, Blosc2's chunk header), and every ``stride``-th byte
    of the rest."""
    size = path.stat().st_size
    offsets = set(range(0, size, stride))
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        central = z.start_dir
    for info in infos:
        offsets.update(range(info.header_offset, min(size, info.header_offset + 30 + len(info.filename) + 128)))
    offsets.update(range(central, size))
    return sorted(offsets)


@pytest.mark.parametrize("kind", ["water", "foam"])
def test_every_header_byte_flipped_is_refused_or_harmless(shot, tmp_path, kind):
    """A byte sweep through the reader (the command line above samples three places): each flip is
    a CacheError naming the file, or a file whose attributes read back bit for bit; never another
    exception (numpy parses a .npy header with the tokenizer: a flipped quote was a TokenError)."""
    shutil.copytree(shot / "shot" / kind, tmp_path / kind)
    source = shot / "shot" / kind / cache.frame_filename(2)
    target = tmp_path / kind / cache.frame_filename(2)
    original = source.read_bytes()
    pristine = _attributes(shot / "shot", kind, 2)
    refused = harmless = 0
    for i in _structural_offsets(source, stride=13):
        data = bytearray(original)
        data[i] ^= 0xFF
        target.write_bytes(bytes(data))
        try:
            got = _attributes(tmp_path, kind, 2)
        except CacheError as e:
            assert str(target) in str(e), (i, str(e))
            refused += 1
            continue
        assert all(np.array_equal(got[n], pristine[n], equal_nan=True) for n in pristine), i
        harmless += 1
    assert refused > harmless > 0, (refused, harmless)


@pytest.mark.parametrize("reader", list(READERS))
@pytest.mark.parametrize("link", ["dangling", "loop"])
def test_a_frame_that_is_a_broken_link_is_refused_by_every_reader(capsys, work, reader, link):
    frame = work / "shot" / "water" / cache.frame_filename(2)
    frame.unlink()
    if link == "dangling":
        os.symlink("nowhere.npz", frame)
    else:
        os.symlink(cache.frame_filename(2), frame)  # itself
    status, lines = run_case(capsys, work, _reader_args(work, reader))
    assert_refused(status, lines, frame.name)


FOAM_MANIFEST_EDITS = {
    "water-null": (lambda m: m.update(water=None), "water"),
    "water.frames-string": (lambda m: m["water"].update(frames="x"), "water.frames"),
    "diagnostics-string": (lambda m: m.update(diagnostics="x"), "diagnostics"),
    "water.frames-digest-number": (lambda m: m["water"].update(frames={"1": 5}), "water.frames"),
}


@pytest.mark.parametrize("case", list(FOAM_MANIFEST_EDITS))
def test_an_edited_foam_manifest_is_refused_on_resume(capsys, work, case):
    edit, key = FOAM_MANIFEST_EDITS[case]
    manifest = work / "shot" / "foam" / cache.MANIFEST
    edit_json(manifest, edit)
    status, lines = run_case(capsys, work, foam_args(work, out=work / "shot"))
    assert_refused(status, lines, manifest, key)


def test_a_checkpoint_whose_meta_is_a_list_is_refused(capsys, work):
    folder = work / "shot" / "foam" / "checkpoints"
    path = sorted(folder.glob("*.npz"))[0]  # frame 1's
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = np.array(json.dumps([1, 2, 3]))
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    (work / "shot" / "foam" / cache.frame_filename(2)).unlink()  # the pass resumes from frame 1's checkpoint
    for p in folder.glob("*.npz"):
        if p != path:
            p.unlink()
    status, lines = run_case(capsys, work, foam_args(work, out=work / "shot"))
    assert_refused(status, lines, path.name, "meta")


def test_a_file_where_the_checkpoints_folder_goes_is_refused(capsys, work):
    folder = work / "shot" / "foam" / "checkpoints"
    shutil.rmtree(folder)
    folder.write_text("not a folder")
    status, lines = run_case(capsys, work, foam_args(work, "--force", out=work / "shot"))
    assert_refused(status, lines, "checkpoints")


@pytest.mark.parametrize("value", [5, [1], {"x": 1}])
def test_a_foam_pass_naming_its_water_by_a_non_path_is_refused(capsys, work, value):
    # a foam pass in a folder of its own follows its manifest's water.path
    alone = work / "alone"
    (alone).mkdir()
    shutil.copytree(work / "shot" / "foam", alone / "foam")
    edit_json(alone / "foam" / cache.MANIFEST, lambda m: m["water"].update(path=value))
    status, lines = run_case(capsys, work, ["inspect", alone])
    assert_refused(status, lines, "water.path")


# -- foamfx import --------------------------------------------------------------------------------

def _ply_sequence(folder, frames):
    folder.mkdir()
    for f, x in frames.items():
        write_ascii_ply(folder / f"frame_{f:04d}.ply", x)
    return str(folder / "frame_####.ply")


def _moved(x, dx=0.002):
    return x + np.array([dx, 0.0, 0.0])


FLAT = lattice(10)[:, :2]
IMPORT_POINTS = {
    "8-identical": np.zeros((8, 3)),
    "1000-identical": np.ones((1000, 3)),
    "one-plane": np.column_stack([FLAT, np.zeros(len(FLAT))]),
    "float32-offset-1e6": lattice(6, 0.01, (1e6, 1e6, 1e6)).astype(np.float32),
}


@pytest.mark.parametrize("case", list(IMPORT_POINTS))
def test_points_without_a_spacing_are_refused(capsys, work, case):
    x = IMPORT_POINTS[case]
    src = _ply_sequence(work / "src", {1: x, 2: x})
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "frame_0001.ply", "spacing")
    assert not (work / "imp" / "water" / cache.MANIFEST).exists()


@pytest.mark.parametrize("case", ["metersPerUnit-0", "scale-0"])
def test_usd_points_scaled_to_nothing_are_refused(capsys, work, case):
    frames = {1: lattice(), 2: _moved(lattice())}
    path = work / "src.usda"
    if case == "metersPerUnit-0":
        write_usd_points(path, frames, meters_per_unit=0.0)
        key = "metersPerUnit"
    else:
        write_usd_points(path, frames, scale=(0.0, 0.0, 0.0))
        key = "spacing"
    status, lines = run_case(capsys, work, ["import", path, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "src.usda", key)


@pytest.mark.parametrize("attr", ["points", "velocities", "ids"])
def test_usd_attributes_of_the_wrong_type_are_refused(capsys, work, attr):
    path = write_usda_strings(work / "src.usda", attr)
    status, lines = run_case(capsys, work, ["import", path, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "src.usda", attr)


def test_usd_time_samples_a_billion_frames_apart_are_refused(capsys, work):
    path = write_usd_points(work / "src.usda", {1: lattice(), 10**9: lattice()})
    status, lines = run_case(capsys, work, ["import", path, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "src.usda", "frame")


def test_a_ply_sequence_a_billion_frames_long_is_refused(capsys, work):
    (work / "src").mkdir()
    write_ascii_ply(work / "src" / "frame_1.ply", lattice())
    write_ascii_ply(work / "src" / "frame_999999999.ply", lattice())
    status, lines = run_case(capsys, work, ["import", str(work / "src" / "frame_#.ply"), "--out", work / "imp",
                                            "--quiet"])
    assert_refused(status, lines, "frame")


def test_ids_near_the_int64_maximum_are_refused(capsys, work):
    x = lattice()
    top = np.iinfo(np.int64).max - np.arange(len(x))
    path = write_usd_points(work / "src.usda", {1: x, 2: _moved(x)}, ids={1: top})
    status, lines = run_case(capsys, work, ["import", path, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "src.usda", "ids")


def test_a_usd_collider_with_a_face_index_out_of_range_is_refused(capsys, work):
    path = write_usd_mesh(work / "src.usda", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [0, 1, 7], [3])
    status, lines = run_case(capsys, work, ["import", path, "--out", work / "imp", "--collider", "/collider",
                                            "--quiet"])
    assert_refused(status, lines, "src.usda", "faceVertexIndices")


@pytest.mark.parametrize("fps", ["0", "-24", "nan", "inf", "1e9"])
def test_import_fps_out_of_bounds_is_refused(capsys, work, fps):
    src = _ply_sequence(work / "src", {1: lattice(), 2: _moved(lattice())})
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--fps", fps, "--quiet"])
    assert_refused(status, lines, "--fps")


def test_a_map_to_an_attribute_of_the_wrong_kind_is_refused(capsys, work):
    (work / "src").mkdir()
    for f in (1, 2):
        x = _moved(lattice(), 0.002 * f)
        write_ascii_ply(work / "src" / f"frame_{f:04d}.ply", x, ids=np.arange(len(x)))
    status, lines = run_case(capsys, work, ["import", str(work / "src" / "frame_####.ply"), "--out", work / "imp",
                                            "--map", "velocity=id", "--quiet"])
    assert_refused(status, lines, "frame_0001.ply", "velocity")
    assert not (work / "imp" / "water" / cache.MANIFEST).exists()


@pytest.fixture
def imported(work, capsys):
    """A finished import of a 3-frame PLY sequence (OUT/water with its import_state.npz)."""
    src = _ply_sequence(work / "src", {f: _moved(lattice(), 0.002 * f) for f in (1, 2, 3)})
    assert main(["import", src, "--out", str(work / "imp"), "--quiet"]) == 0
    capsys.readouterr()
    return src


STATE_EDITS = ["truncated", "not-a-zip", "frame-missing", "frame-string", "ids-2d"]


@pytest.mark.parametrize("case", STATE_EDITS)
def test_a_broken_import_state_is_refused_on_resume(capsys, work, imported, case):
    state = work / "imp" / "water" / "import_state.npz"
    if case == "truncated":
        state.write_bytes(state.read_bytes()[:100])
    elif case == "not-a-zip":
        state.write_bytes(b"garbage" * 10)
    else:
        with np.load(state) as z:
            arrays = {k: z[k] for k in z.files}
        if case == "frame-missing":
            del arrays["frame"]
        elif case == "frame-string":
            arrays["frame"] = np.array("x")
        else:
            arrays["ids"] = arrays["ids"].reshape(1, -1)
        with open(state, "wb") as f:
            np.savez(f, **arrays)
    (work / "imp" / "water" / cache.frame_filename(3)).unlink()  # the rerun must resume from the state
    status, lines = run_case(capsys, work, ["import", imported, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "import_state.npz")


@pytest.mark.parametrize("edit", ["import-null", "spacing-string", "particles-missing"])
def test_an_edited_import_manifest_with_its_fingerprint_kept_is_refused(capsys, work, imported, edit):
    manifest = work / "imp" / "water" / cache.MANIFEST
    change = {"import-null": lambda m: m.update({"import": None}),
              "spacing-string": lambda m: m["import"].update(spacing="x"),
              "particles-missing": lambda m: m["import"].pop("particles")}[edit]
    edit_json(manifest, change)
    (work / "imp" / "water" / cache.frame_filename(3)).unlink()
    status, lines = run_case(capsys, work, ["import", imported, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, cache.MANIFEST, "import")


def test_a_fifo_source_is_refused(capsys, work):
    fifo = _fifo(work / "src.usda")
    status, lines = run_case(capsys, work, ["import", fifo, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "src.usda")


def test_a_ply_frame_that_is_a_fifo_is_refused(capsys, work):
    src = _ply_sequence(work / "src", {1: lattice()})
    _fifo(work / "src" / "frame_0002.ply")
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "frame_0002.ply")


def test_a_binary_ply_holding_half_its_vertices_is_refused(capsys, work):
    (work / "src").mkdir()
    for f in (1, 2):
        write_binary_ply(work / "src" / f"frame_{f:04d}.ply", _moved(lattice(), 0.002 * f)[:108], claimed=216)
    status, lines = run_case(capsys, work, ["import", str(work / "src" / "frame_####.ply"), "--out", work / "imp",
                                            "--quiet"])
    assert_refused(status, lines, "frame_0001.ply", "vertex")


@pytest.mark.parametrize("collider", ["garbage.obj", "missing.obj", "/no/such/prim"])
def test_a_garbage_collider_is_refused_by_the_import(capsys, work, collider):
    src = _ply_sequence(work / "src", {1: lattice(), 2: _moved(lattice())})
    if collider == "garbage.obj":
        (work / "garbage.obj").write_bytes(b"\x00\xff garbage \n v x y z\n f 1 2 99\n")
        collider = str(work / "garbage.obj")
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--collider", collider, "--quiet"])
    assert_refused(status, lines, "--collider")


def test_prim_given_for_a_ply_sequence_is_refused(capsys, work):
    src = _ply_sequence(work / "src", {1: lattice(), 2: _moved(lattice())})
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--prim", "/water", "--quiet"])
    assert_refused(status, lines, "--prim")


def test_a_point_only_vtu_with_no_cells_imports(capsys, work):
    (work / "src").mkdir()
    for f in (1, 2):
        x = _moved(lattice(), 0.002 * f)
        points = " ".join(repr(float(v)) for v in x.ravel())
        (work / "src" / f"water_{f:04d}.vtu").write_text(
            '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">\n'
            f'<UnstructuredGrid><Piece NumberOfPoints="{len(x)}" NumberOfCells="0">\n'
            f'<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">{points}</DataArray></Points>\n'
            '<Cells><DataArray type="Int64" Name="connectivity" format="ascii"></DataArray>\n'
            '<DataArray type="Int64" Name="offsets" format="ascii"></DataArray>\n'
            '<DataArray type="UInt8" Name="types" format="ascii"></DataArray></Cells>\n'
            '</Piece></UnstructuredGrid></VTKFile>\n')
    status, lines = run_case(capsys, work, ["import", str(work / "src" / "water_####.vtu"), "--out", work / "imp",
                                            "--quiet"])
    assert status == 0, lines
    water = cache.open(work / "imp")
    assert water.frames == [1, 2]
    np.testing.assert_allclose(water[2]["position"], _moved(lattice(), 0.004), atol=1e-6)


def test_a_failed_import_leaves_no_manifest(capsys, work):
    src = _ply_sequence(work / "src", {1: lattice(), 2: np.full((5, 3), np.nan)})
    status, lines = run_case(capsys, work, ["import", src, "--out", work / "imp", "--quiet"])
    assert_refused(status, lines, "frame_0002.ply")
    # frame 1 may be on disk with its manifest (a resumable import); a manifest alone never (run_case)


# -- wedge and render -----------------------------------------------------------------------------

def test_a_wedge_value_of_300_digits_gets_a_short_folder(capsys, work):
    value = "0." + "0" * 297 + "1"
    status, lines = run_case(capsys, work, ["wedge", work / "scene.toml", "--water", work / "shot", "--out",
                                            work / "wedge", "--set", f"foam.motion.alpha=0,{value}", "--size",
                                            "32x24", "--no-video", "--quiet"])
    assert status == 0, lines
    folders = sorted(p.name for p in (work / "wedge").iterdir() if p.is_dir())
    assert len(folders) == 2 and all(len(name) < 100 for name in folders), folders
    rows = json.loads((work / "wedge" / "wedges.json").read_text())["wedges"]
    assert rows[1]["settings"]["foam.motion.alpha"] == value  # the table keeps the whole value


WEDGE_REFUSALS = {
    "out-is-a-file": (["--set", "foam.motion.alpha=0,1"], "--out"),
    "empty-key-part": (["--set", "foam..alpha=1"], "foam..alpha"),
    "fixed-bad-value": (["--set", "foam.motion.alpha=0,1", "--fixed", "foam.birth.gamma=-5"], "foam.birth.gamma"),
    "fixed-overridden": (["--set", "foam.motion.alpha=0,1", "--fixed", "foam.motion.alpha=x"], "foam.motion.alpha"),
}


@pytest.mark.parametrize("case", list(WEDGE_REFUSALS))
def test_wedge_refusals(capsys, work, case):
    extra, needle = WEDGE_REFUSALS[case]
    out = work / "wedge"
    if case == "out-is-a-file":
        out.write_text("in the way")
    status, lines = run_case(capsys, work, ["wedge", work / "scene.toml", "--water", work / "shot", "--out", out,
                                            *extra, "--size", "32x24", "--no-video", "--quiet"])
    assert_refused(status, lines, needle)


RENDER_REFUSALS = [
    (["--size", "1x16384"], "--size"),
    (["--size", "16384x16384"], "--size"),
    (["--size", ""], "--size"),
    (["--color-by", ""], "--color-by"),
    (["--background", ""], "--background"),
    (["--radius", "1e300"], "--radius"),
    (["--fps", "1e9"], "--fps"),
    (["--alpha", "nan"], "--alpha"),
    (["--sheet-max", "0"], "--sheet-max"),
]


@pytest.mark.parametrize("extra,needle", RENDER_REFUSALS, ids=[" ".join(e) for e, _ in RENDER_REFUSALS])
def test_render_options_out_of_bounds_are_refused(capsys, work, extra, needle):
    status, lines = run_case(capsys, work, ["render", work / "shot", "--out", work / "r", *extra, "--quiet"])
    assert_refused(status, lines, needle)
    assert not list((work / "r").glob("*.png")) if (work / "r").exists() else True


@pytest.mark.parametrize("inside", ["water", "foam", "water/sub"])
def test_render_out_inside_a_cache_is_refused(capsys, work, inside):
    before = sorted(p.name for p in (work / "shot" / "water").iterdir())
    status, lines = run_case(capsys, work, ["render", work / "shot", "--out", work / "shot" / inside, "--quiet"])
    assert_refused(status, lines, "--out")
    assert sorted(p.name for p in (work / "shot" / "water").iterdir()) == before


# -- scenes: the five left from the first round ---------------------------------------------------

def test_a_directory_named_like_a_scene_is_refused(capsys, work):
    (work / "x.toml").mkdir()
    for command in (["sim", work / "x.toml", "--out", work / "o"], ["run", work / "x.toml", "--out", work / "o"],
                    ["foam", work / "x.toml", "--water", work / "shot", "--out", work / "o"],
                    ["import", work / "x.toml", "--out", work / "o"]):
        status, lines = run_case(capsys, work, [*command, "--quiet"])
        assert_refused(status, lines, "x.toml")


def _scene_with(work, text):
    path = work / "edited.toml"
    path.write_text(TINY + text)
    return path


def test_a_mesh_collider_at_1e30_is_refused(capsys, work):
    (work / "far.obj").write_text("v -1e30 0 0\nv 1e30 0 0\nv 0 1e30 1e30\nf 1 2 3\n")
    scene = _scene_with(work, '\n[[colliders]]\nsolid = { shape = "mesh", file = "far.obj" }\n')
    status, lines = run_case(capsys, work, ["sim", scene, "--out", work / "o", "--quiet"])
    assert_refused(status, lines, "far.obj")


def test_export_of_positions_at_1e30_is_refused(capsys, work):
    frame = work / "shot" / "water" / cache.frame_filename(2)
    water = cache.open(work / "shot")
    old = water[2]
    arrays = {name: np.array(old[name]) for name in water.attributes}
    arrays["position"] = (arrays["position"] * 1e30).astype(np.float32)  # finite in float32
    meta = {k: v for k, v in old.meta.items() if k not in ("encoding", "frame", "count")}
    old.close()
    cache.CacheWriter(water.folder, water.attributes).write_frame(2, arrays, meta)
    status, lines = run_case(capsys, work, ["export", work / "shot", "--vdb", "--out", work / "e", "--quiet"])
    assert_refused(status, lines, frame.name, "position")


@pytest.mark.parametrize("dx", [1e-9, 1e9])
def test_a_manifest_dx_beyond_physical_bounds_is_refused(capsys, work, dx):
    manifest = work / "shot" / "water" / cache.MANIFEST
    edit_json(manifest, lambda m: m.update(dx=dx))
    status, lines = run_case(capsys, work, ["export", work / "shot", "--vdb", "--out", work / "e", "--quiet"])
    assert_refused(status, lines, cache.MANIFEST, "dx")


def test_a_tornado_axis_of_no_length_is_refused(capsys, work):
    scene = _scene_with(work, '\n[[forces]]\ntype = "tornado"\ncenter = [0.5, 0.5, 0.5]\naxis = [1e-200, 0.0, 0.0]\nradius = 0.2\n'
                              'tangential = 1.0\n')
    status, lines = run_case(capsys, work, ["sim", scene, "--out", work / "o", "--quiet"])
    assert_refused(status, lines, "forces.1.axis")


def test_a_float_domain_dim_is_refused_like_a_float_resolution(capsys, work):
    scene = work / "dim.toml"
    scene.write_text(TINY.replace("resolution = 8", "resolution = 8\ndim = 3.0"))
    status, lines = run_case(capsys, work, ["sim", scene, "--out", work / "o", "--quiet"])
    assert_refused(status, lines, "domain.dim")
