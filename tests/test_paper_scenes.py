"""The built-in scenes (houdini_style_scenes/): every file and preset loads, and every scene's
``tiny`` preset runs the whole pipeline through the real command line with foam born in it.

Parametrised over the files found in the folder, so a new scene is covered without editing
this test. A scene in STILL is water at rest: there the foam pass must birth nothing.
"""

import math
import re
import tomllib

import numpy as np
import pytest
from PIL import Image

from foamfx.io import cache as cache_io
from foamfx.cli.main import main
from foamfx.scene.model import load
from helpers import SCENES, foamfx_cli

SCENE_FILES = sorted(SCENES.glob("*.toml"))
#: Scenes whose water rests for the whole shot: no foam may be born.
STILL = {"water_box_rest"}
#: The paper's figures that have a scene (Figs. 5, 6, 9: 2D validation; 10, 12-14: foam scenes).
PAPER_FIGURES = {5, 6, 9, 10, 12, 13, 14}
#: Frames of each tiny shot exported and validated (the last ones).
#: A scene has settled when its water's mean speed at the last frame is below this share of its peak.
SETTLED = 0.8


def _presets(path):
    return sorted(tomllib.loads(path.read_text()).get("presets", {}))


def _header(path):
    """The file's leading comment block, as one string."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# "))
    return " ".join(lines)


def _figures(text):
    """Figure numbers named as 'Figure N', 'Figures N-M' or 'Fig. N' in ``text``."""
    found = set()
    for a, b in re.findall(r"Fig(?:ure|ures|\.)\s*(\d+)(?:\s*-\s*(\d+))?", text):
        found.update(range(int(a), int(b or a) + 1))
    return found


@pytest.mark.parametrize("path,preset", [(p, name) for p in SCENE_FILES for name in (None, *_presets(p))],
                         ids=lambda v: getattr(v, "stem", v or "base"))
def test_every_scene_file_loads_with_every_preset(path, preset):
    scene = load(path, preset)
    cameras = [c.name for c in scene.model.cameras]
    assert cameras, f"{path.name}: no camera frames the action"
    foam = scene.model.foam
    assert foam.camera is None or foam.camera in cameras
    if scene.model.prescribed is None:
        assert scene.model.fluids or scene.model.emitters, f"{path.name} [{preset}]: no water"


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.stem)
def test_every_scene_file_says_what_it_shows_and_has_the_three_presets(path):
    header = _header(path)
    assert len(header) > 40, f"{path.name}: starts without a comment saying what it shows"
    assert "tiny" in _presets(path)
    if _figures(header):  # a scene of the paper: tiny, preview and the paper's own sizes
        assert {"tiny", "preview", "paper"} <= set(_presets(path))


def test_the_paper_scenes_cover_its_figures_at_table_2_sizes():
    figures = {}
    for path in SCENE_FILES:
        for figure in _figures(_header(path)):
            figures.setdefault(figure, path)
    assert PAPER_FIGURES <= set(figures), f"missing figures {sorted(PAPER_FIGURES - set(figures))}"
    for figure in (10, 12, 13, 14):  # Table 2: 150^3 grid, 400 x 300 nodes at h = 2
        paper = load(figures[figure], "paper").model
        assert paper.domain.resolution == 150 and paper.domain.dim == 3, figures[figure].name
        assert paper.foam.nodes == [400, 300] and paper.foam.spacing == 2.0, figures[figure].name
    # the tornado's pool holds Table 2's 1.7 M water particles (Fig. 13) within x1.3, at 150 cells
    # (8 per cell)
    tornado = load(figures[13], "paper").model
    dx = max(tornado.domain.size) / tornado.domain.resolution
    seeded = sum(math.prod(f.volume.size) for f in tornado.fluids) / dx ** 3 * 8
    assert 1.7e6 / 1.3 <= seeded <= 1.7e6 * 1.3


def _cli(capsys, *args):
    """``foamfx ARGS`` through the command line's own entry point, in this process (one interpreter
    and one load of the compiled kernels for all commands); returns (exit status, stdout + stderr)."""
    capsys.readouterr()
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out + captured.err


def _cli_ok(capsys, *args):
    status, text = _cli(capsys, *args)
    assert status == 0, f"foamfx {' '.join(map(str, args))}: exit {status}: {text[-3000:]}"


def _foam_frames(folder):
    """[(frame, ids set, meta)] of the foam cache."""
    foam = cache_io.open(folder, "foam")
    out = []
    for f in foam.frames:
        frame = foam[f]
        out.append((f, set(frame["id"].tolist()), frame.meta, frame["position"], frame["id"]))
    return foam, out


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.stem)
def test_tiny_preset_runs_the_whole_pipeline_with_foam(path, tmp_path, capsys):
    out = tmp_path / "shot"
    # the pipeline as an artist runs it; the preview images of the second half at a small size
    _cli_ok(capsys, "run", path, "--preset", "tiny", "--out", out, "--stages", "sim,foam,export", "--quiet")
    water = cache_io.open(out)
    last = water.frames[-1]
    mid = water.frames[len(water.frames) // 2]
    status, findings = _cli(capsys, "validate-export", out)
    assert status == 0, findings[-3000:]
    _cli_ok(capsys, "render", out, "--out", out / "render", "--frames", f"{mid}:{last}", "--size", "160x120",
            "--no-video", "--quiet")
    assert (out / "usd" / "foamfx.usda").is_file()
    assert len(list((out / "vdb").glob("*.vdb"))) == len(water.frames)
    with Image.open(out / "render" / f"frame_{last:06d}.png") as im:
        assert np.asarray(im.convert("L")).max() > 0  # the camera sees the water

    foam, frames = _foam_frames(out)
    assert foam.frames == water.frames
    counts = np.array([len(ids) for _, ids, _, _, _ in frames])
    born = np.array([meta["born"] for _, _, meta, _, _ in frames])
    assert np.array_equal(counts, [meta["counts"]["foam"] for _, _, meta, _, _ in frames])
    if path.stem in STILL:
        assert counts.max() == 0 and born.sum() == 0
        return
    assert counts.max() > 0, f"{path.name}: no foam born at the tiny preset"
    # foam leaves only by dissolution: the ids that vanish are exactly the ones the stage removed
    vanished = removed = 0
    moved = []
    for (_, ids0, _, x0, id0), (_, ids1, meta1, x1, id1) in zip(frames, frames[1:]):
        vanished += len(ids0 - ids1)
        removed += meta1["stages"]["dissolution"]["removed"]["lifespan"]
        common, i0, i1 = np.intersect1d(id0, id1, return_indices=True)
        if common.size:
            moved.append(np.linalg.norm(x1[i1] - x0[i0], axis=1).mean())
        assert len(ids1) == len(ids0) - len(ids0 - ids1) + meta1["born"]  # no id reused, none lost
        assert meta1["stages"]["dissolution"]["removed_max_opacity"] <= \
            meta1["stages"]["dissolution"]["opacity_bound"] + 1e-9  # no foam pops out
    assert removed > 0 and vanished == removed, f"{path.name}: foam never dissolved"
    assert max(moved) > 0.1 * water.manifest["dx"]  # the foam moves with the water
    # where the scene settles, the foam has passed its peak by the end
    speed = [float(np.linalg.norm(water[f]["velocity"], axis=1).mean()) if len(water[f]["id"]) else 0.0
             for f in water.frames]
    if speed[-1] < SETTLED * max(speed):
        assert counts[-1] < counts.max(), f"{path.name}: the water settled but the foam did not dissolve"


def _eq17(section, x0, t):
    k, w = 2 * np.pi / section.wavelength, 2 * np.pi * section.frequency
    x = x0 + section.speed * t
    y = section.origin[1] + section.amplitude * np.sin(k * x) * np.cos(w * t)
    return x, y


def test_the_wave_scene_writes_eq17_water_that_fig9_uses(tmp_path, capsys):
    from foamfx.experiments import fig9

    path = SCENES / "fig9_wave.toml"
    section = load(path).model.prescribed
    out = tmp_path / "wave"
    _cli_ok(capsys, "sim", path, "--preset", "tiny", "--out", out, "--quiet")
    water = cache_io.open(out)
    fps = water.fps
    x0 = section.origin[0] + section.spacing * np.arange(section.particles)
    omega = None
    for f in water.frames:
        frame = water[f]
        t = (f - water.frames[0]) / fps
        assert np.array_equal(frame["id"], np.arange(section.particles))
        x, y = _eq17(section, x0, t)
        np.testing.assert_allclose(frame["position"][:, 0], x, atol=1e-5)
        np.testing.assert_allclose(frame["position"][:, 1], y, atol=1e-5)
        # the same water as the validation experiment's (Eq. 17 with fig9's constants and spins)
        ref = fig9.wave_frame(f, t, x0, frame["omega"][:, 2].astype(np.float64))
        np.testing.assert_allclose(frame["position"], ref.x, atol=1e-5)
        np.testing.assert_allclose(frame["velocity"], ref.v, atol=1e-5)
        # velocity: Eq. (17)'s derivative, checked against a central difference of the positions
        xp, yp = _eq17(section, x0, t + 1e-6)
        xm, ym = _eq17(section, x0, t - 1e-6)
        np.testing.assert_allclose(frame["velocity"][:, 1], (yp - ym) / 2e-6, atol=1e-4)
        # omega held, |omega_z| <= omega_max, the rest zero
        if omega is None:
            omega = frame["omega"].copy()
        assert np.array_equal(frame["omega"], omega)
        if f > water.frames[0]:  # the frame acceleration, as the solver defines it
            prev = water[f - 1]["velocity"].astype(np.float64)
            np.testing.assert_allclose(frame["acceleration"],
                                       np.linalg.norm(frame["velocity"] - prev, axis=1) * fps, rtol=1e-4, atol=1e-4)
        else:
            assert not frame["acceleration"].any()
    assert np.abs(omega[:, 2]).max() <= section.omega_max and np.ptp(omega[:, 2]) > section.omega_max
    assert not omega[:, :2].any()
    # fig9's seeded spins are the scene's (seed 9)
    rng = np.random.default_rng(fig9.SEED)
    np.testing.assert_allclose(omega[:, 2], rng.uniform(-fig9.OMEGA_MAX, fig9.OMEGA_MAX, fig9.WATER), rtol=1e-6)
    # the frame acceleration tends to Eq. (17)'s second derivative: |d - |a|| = O(dt)
    last = water.frames[-1]
    t = (last - water.frames[0]) / fps
    h = 1e-4
    ay = (_eq17(section, x0, t + h)[1] - 2 * _eq17(section, x0, t)[1] + _eq17(section, x0, t - h)[1]) / h ** 2
    d = water[last]["acceleration"]
    assert np.max(np.abs(d - np.abs(ay))) < 0.1 * np.abs(ay).max()
    # resuming rewrites nothing; a changed wave is refused until --force
    before = {p.name: p.stat().st_mtime_ns for p in (out / "water").glob("frame_*.npz")}
    _cli_ok(capsys, "sim", path, "--preset", "tiny", "--out", out, "--quiet")
    assert {p.name: p.stat().st_mtime_ns for p in (out / "water").glob("frame_*.npz")} == before
    changed = tmp_path / "changed.toml"
    changed.write_text(path.read_text().replace("amplitude = 0.3 ", "amplitude = 0.2 "))
    refused = foamfx_cli("sim", changed, "--preset", "tiny", "--out", out, "--quiet")
    assert refused.returncode == 2 and "different scene" in refused.stderr and len(refused.stderr.splitlines()) == 1


@pytest.mark.parametrize("edit,key", [
    ("\n[prescribed]", '\n[[fluids]]\nvolume = { shape = "box", center = [0.0, 0.0, 0.0], size = [1.0, 1.0, 1.0] }\n'
                        "\n[prescribed]"),
    ("speed = 0.5 ", "speed = 3.0 "),
    ('kind = "wave"', 'kind = "tide"'),
], ids=["with-fluids", "leaves-domain", "unknown-kind"])
def test_a_bad_prescribed_section_is_one_line_naming_it(tmp_path, edit, key):
    text = (SCENES / "fig9_wave.toml").read_text()
    assert edit in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit, key, 1))
    result = foamfx_cli("sim", bad, "--out", tmp_path / "out", "--quiet")
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "bad.toml" in result.stderr and "prescribed" in result.stderr
    assert not list(tmp_path.glob("out/water/frame_*.npz"))  # nothing half-written


def test_fig6_validation_runs_the_scene_file():
    from foamfx.experiments import fig6

    raw = load(fig6.SCENE_FILE).raw
    assert fig6.scene("torque") == raw  # the file is the experiment (torque is its source)
    apic = fig6.scene("apic")
    assert apic["angular"]["source"] == "apic" and {k: v for k, v in apic.items() if k != "angular"} == \
        {k: v for k, v in raw.items() if k != "angular"}
    assert [f["volume"]["center"][0] for f in raw["fluids"]] == [0.5, fig6.IMPACT_X]
