"""``foamfx import``: round trips through foamfx's own USD export, id matching, units and axes, refusals, resume.

The dam break here is the tiny preset (16^3, 8192 particles, 7 frames at 30 fps),
simulated once per module and exported with ``foamfx export --usd --points``.
"""

import json
import shutil
from pathlib import Path

import meshio
import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.cli.main import main
from foamfx.importer import convert as import_run
from foamfx.importer.readers import Z_UP_TO_Y_UP
from foamfx.solver.simulate import simulate

from helpers import SCENES

DAM_BREAK = SCENES / "dam_break.toml"
GRAVITY = np.array([0.0, -9.81, 0.0])


def cli(capsys, *args):
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


@pytest.fixture(scope="module")
def dam_break(tmp_path_factory):
    """The tiny dam break's shot folder, with its USD export (usd/foamfx.usda, water points)."""
    root = tmp_path_factory.mktemp("import_dam_break")
    shot = root / "orig"
    simulate(DAM_BREAK, shot, preset="tiny", quiet=True)
    assert main(["export", str(shot), "--usd", "--points", "--quiet"]) == 0
    return shot


@pytest.fixture(scope="module")
def imported(dam_break, tmp_path_factory):
    """{method: imported shot folder} of the dam break's USD export, with the dam break's scene."""
    root = tmp_path_factory.mktemp("import_back")
    out = {}
    for method in import_run.OMEGA_METHODS:
        out[method] = root / method
        code = main(["import", str(dam_break / "usd" / "foamfx.usda"), "--out", str(out[method]), "--scene",
                     str(DAM_BREAK), "--preset", "tiny", "--omega", method, "--quiet"])
        assert code == 0
    return out


def omega_correlation(a, b, frames):
    """Pearson correlation of the omega components of two caches over ``frames``, matched by id."""
    xs, ys = [], []
    for f in frames:
        fa, fb = a[f], b[f]
        order_a, order_b = np.argsort(fa["id"]), np.argsort(fb["id"])
        assert np.array_equal(fa["id"][order_a], fb["id"][order_b])
        xs.append(fa["omega"][order_a].ravel())
        ys.append(fb["omega"][order_b].ravel())
    return float(np.corrcoef(np.concatenate(xs), np.concatenate(ys))[0, 1])


# -- round trip ------------------------------------------------------------------------------------


def test_round_trip_keeps_positions_velocities_ids_and_d(dam_break, imported):
    orig = cache_io.open(dam_break)
    for method, shot in imported.items():
        back = cache_io.open(shot)
        assert back.frames == orig.frames
        assert back.fps == orig.fps and back.dx == orig.dx
        for key in ("particle_radius", "particle_mass", "particle_inertia"):
            assert back.manifest[key] == pytest.approx(orig.manifest[key], rel=1e-12), key
        for f in orig.frames:
            a, b = orig[f], back[f]
            for name in ("id", "position", "velocity"):
                np.testing.assert_array_equal(a[name], b[name], err_msg=f"{method} frame {f} {name}")
            if f > orig.frames[0]:  # the solver's first frame is the initial state, d = 0 by definition
                moving = a["acceleration"] > 0.05
                assert moving.mean() > 0.5
                np.testing.assert_allclose(b["acceleration"][moving], a["acceleration"][moving], rtol=0.01)
                np.testing.assert_allclose(b["acceleration_vector"], a["acceleration_vector"], rtol=0.01,
                                           atol=1e-3)
                # L = I omega (Eq. 13) with the manifest's inertia
                np.testing.assert_allclose(b["angular_momentum"], b["omega"] * back.manifest["particle_inertia"],
                                           rtol=1e-5, atol=1e-12)


def test_imported_omega_follows_the_solvers_and_the_default_is_the_better_method(dam_break, imported):
    orig = cache_io.open(dam_break)
    frames = orig.frames[1:]
    r = {m: omega_correlation(orig, cache_io.open(shot), frames) for m, shot in imported.items()}
    print(f"Pearson correlation with the in-solver omega: {r}")  # docs/import.md quotes these
    assert r[import_run.DEFAULT_OMEGA] == max(r.values())
    assert r[import_run.DEFAULT_OMEGA] >= 0.7
    assert 0.3 < r["vorticity"] < 1.0  # the same swirl, measured another way
    # the torque method spins up as the solver's does: mean |omega| within 25 % on the last frame
    last = orig.frames[-1]
    ours = np.linalg.norm(cache_io.open(imported["torque"])[last]["omega"], axis=1).mean()
    theirs = np.linalg.norm(orig[last]["omega"], axis=1).mean()
    assert 0.75 < ours / theirs < 1.25


def test_imported_manifest_records_source_and_measured_spacing(dam_break, imported):
    m = cache_io.open(imported["torque"]).manifest
    imp = m["import"]
    assert imp["source"]["format"] == "usd" and imp["source"]["prim"] == "/foamfx/waterPoints"
    assert imp["omega_method"] == "torque"
    # the tiny dam break is seeded 2 x 2 x 2 per cell of 1/16 m: spacing 1/32 m
    assert imp["spacing"]["spacing"] == pytest.approx(1.0 / 32.0, rel=0.05)
    assert m["domain"] == cache_io.open(dam_break).manifest["domain"]
    assert [c["name"] for c in m["cameras"]] == ["main", "side"]


# -- PLY sequences without ids --------------------------------------------------------------------


def write_shuffled_ply(orig, folder, with_velocity, seed=1):
    """The cache's frames as frame_####.ply without ids, rows shuffled; returns {frame: true ids by row}."""
    folder.mkdir()
    rng = np.random.default_rng(seed)
    truth = {}
    for f in orig.frames:
        fr = orig[f]
        p = rng.permutation(fr.count)
        data = {}
        if with_velocity:
            data = {f"velocity_{c}": fr["velocity"][p, k] for k, c in enumerate("xyz")}
        meshio.write(str(folder / f"frame_{f:04d}.ply"), meshio.Mesh(fr["position"][p], [], point_data=data))
        truth[f] = fr["id"][p]
    return truth


def matched_fraction(truth, back, frames):
    """Per frame after the first: the share of particles whose imported id is the one they had the frame before."""
    out = {}
    prev = None
    for f in frames:
        now = dict(zip(truth[f].tolist(), back[f]["id"].tolist()))
        if prev is not None:
            same = [now[t] == prev[t] for t in now if t in prev]
            out[f] = float(np.mean(same))
        prev = now
    return out


@pytest.mark.parametrize("with_velocity", [True, False], ids=["velocities", "positions-only"])
def test_ply_sequence_without_ids_matches_99_percent(dam_break, tmp_path, capsys, with_velocity):
    orig = cache_io.open(dam_break)
    truth = write_shuffled_ply(orig, tmp_path / "ply", with_velocity)
    code, err = cli(capsys, "import", tmp_path / "ply" / "frame_####.ply", "--out", tmp_path / "shot",
                    "--fps", orig.fps, "--quiet")
    assert (code, err) == (0, "")
    back = cache_io.open(tmp_path / "shot")
    rates = matched_fraction(truth, back, orig.frames)
    overall = float(np.mean(list(rates.values())))
    print(f"ids matched ({'with' if with_velocity else 'without'} velocities): {overall:.5f}, per frame {rates}")
    assert overall >= 0.99
    assert min(rates.values()) >= 0.98
    m = back.manifest["import"]
    assert m["id_matching"]["frames_matched"] == len(orig.frames) - 1
    assert 0.0 <= m["id_matching"]["unmatched_fraction"] < 0.01
    # every frame's ids are unique, and positions come back in the file's order
    for f in orig.frames:
        assert np.unique(back[f]["id"]).size == back[f].count
    assert back.manifest["dx"] == pytest.approx(orig.dx, rel=0.05)


# -- units and axes -------------------------------------------------------------------------------


def author_points_stage(path, positions, velocities=None, ids=None, meters_per_unit=1.0, up="Y", fps=24.0,
                        prim="/sim/fluid", instancer=False):
    """A stage with one UsdGeomPoints (or PointInstancer) time-sampled at frames 1, 2, ... (lists of arrays)."""
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    stage.SetTimeCodesPerSecond(fps)
    UsdGeom.Xform.Define(stage, prim.rsplit("/", 1)[0])
    geom = UsdGeom.PointInstancer.Define(stage, prim) if instancer else UsdGeom.Points.Define(stage, prim)
    pts = geom.CreatePositionsAttr() if instancer else geom.CreatePointsAttr()
    for k, x in enumerate(positions):
        t = k + 1
        pts.Set(Vt.Vec3fArray.FromNumpy(np.asarray(x, dtype=np.float32)), t)
        if velocities is not None:
            geom.CreateVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(velocities[k], dtype=np.float32)), t)
        if ids is not None:
            geom.CreateIdsAttr().Set(Vt.Int64Array.FromNumpy(np.asarray(ids[k], dtype=np.int64)), t)
    stage.GetRootLayer().Save()
    return path


def lattice(n, spacing, origin=(0.0, 0.0, 0.0)):
    g = np.arange(n) * spacing
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + np.asarray(origin)


FALL_FPS = 24.0


def falling_block_cm(frames=4, with_velocity=True):
    """A 6^3 block, 2 cm apart, falling along -z from rest at g (in cm): (positions, velocities) per frame."""
    x0 = lattice(6, 2.0, origin=(10.0, -5.0, 50.0))
    g_cm = np.array([0.0, 0.0, -981.0])
    xs, vs = [], []
    for k in range(frames):
        t = k / FALL_FPS
        xs.append(x0 + 0.5 * g_cm * t * t)
        vs.append(np.broadcast_to(g_cm * t, x0.shape))
    return xs, (vs if with_velocity else None)


def test_usd_in_centimetres_with_z_up_imports_in_metres_with_y_up(tmp_path, capsys):
    xs, vs = falling_block_cm()
    ids = [np.arange(216) + 1000] * len(xs)
    src = author_points_stage(tmp_path / "fall.usda", xs, vs, ids, meters_per_unit=0.01, up="Z", fps=FALL_FPS)
    code, err = cli(capsys, "import", src, "--out", tmp_path / "shot", "--quiet")
    assert (code, err) == (0, "")
    back = cache_io.open(tmp_path / "shot")
    assert back.frames == [1, 2, 3, 4] and back.fps == FALL_FPS
    for k, f in enumerate(back.frames):
        fr = back[f]
        np.testing.assert_array_equal(fr["id"], ids[k])
        want = (xs[k] * 0.01) @ Z_UP_TO_Y_UP.T
        np.testing.assert_allclose(fr["position"], want, rtol=1e-6, atol=1e-6)
        # falling along the source's -z is falling along foamfx's -y, in m/s
        np.testing.assert_allclose(fr["velocity"], np.broadcast_to([0.0, -9.81 * k / FALL_FPS, 0.0], (216, 3)),
                                   atol=1e-5)
        if k:
            np.testing.assert_allclose(fr["acceleration"], 9.81, rtol=1e-4)
    assert back[1]["position"][:, 1].min() == pytest.approx(0.5, abs=1e-6)  # z = 50 cm is y = 0.5 m
    m = back.manifest
    assert m["up_axis"] == "Y" and m["meters_per_unit"] == 1.0
    assert m["import"]["source"]["meters_per_unit"] == 0.01 and m["import"]["source"]["up_axis"] == "Z"
    assert m["import"]["particles"]["spacing"] == pytest.approx(0.02, rel=0.1)
    lo, size = np.array(m["domain"]["origin"]), np.array(m["domain"]["size"])
    data = np.concatenate([back[f]["position"] for f in back.frames])
    assert (lo <= data.min(axis=0)).all() and (data.max(axis=0) <= lo + size).all()
    # a rigid fall has no rotation: both omega methods give ~0
    assert np.abs(back[4]["omega"]).max() < 1e-3


def test_missing_velocities_are_central_differences_by_id(tmp_path, capsys):
    xs, _ = falling_block_cm(frames=5, with_velocity=False)
    rng = np.random.default_rng(3)
    perms = [rng.permutation(216) for _ in xs]  # rows in a different order every frame
    ids = [p + 7 for p in perms]
    src = author_points_stage(tmp_path / "fall.usda", [x[p] for x, p in zip(xs, perms)], None, ids,
                              meters_per_unit=0.01, up="Z", fps=FALL_FPS)
    code, err = cli(capsys, "import", src, "--out", tmp_path / "shot", "--quiet")
    assert (code, err) == (0, "")
    back = cache_io.open(tmp_path / "shot")
    dt = 1.0 / FALL_FPS
    for k, f in enumerate(back.frames):
        v = back[f]["velocity"]
        # exact for the quadratic fall inside the sequence, one-sided (off by g dt / 2) at its ends
        expect = -9.81 * k * dt + (-0.5 * 9.81 * dt if k == 0 else 0.5 * 9.81 * dt if k == 4 else 0.0)
        np.testing.assert_allclose(v[:, 1], expect, atol=1e-4, err_msg=f"frame {f}")
        np.testing.assert_allclose(v[:, [0, 2]], 0.0, atol=1e-5)


def test_point_instancer_and_per_frame_layers(tmp_path, capsys):
    xs, vs = falling_block_cm(frames=3)
    for k in range(3):
        author_points_stage(tmp_path / f"fluid.{k + 1:04d}.usdc", [xs[k]], [vs[k]], [np.arange(216)],
                            meters_per_unit=0.01, up="Z", instancer=True)
    code, err = cli(capsys, "import", tmp_path / "fluid.####.usdc", "--out", tmp_path / "shot", "--quiet",
                    "--fps", FALL_FPS)
    assert (code, err) == (0, "")
    back = cache_io.open(tmp_path / "shot")
    assert back.frames == [1, 2, 3]
    np.testing.assert_allclose(back[3]["position"], (xs[2] * 0.01) @ Z_UP_TO_Y_UP.T, atol=1e-6)
    assert back.manifest["import"]["source"]["layers"] == "one per frame"


#: A 20 cm cube centred at (20, 0, 20) cm in a z-up stage, and its quads (outward).
CUBE_CM = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64) * 20.0 \
    + [10.0, -10.0, 10.0]
CUBE_QUADS = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def test_usd_mesh_and_mesh_file_colliders_keep_foam_out(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    from foamfx.foam.context import water_grid, water_scene
    from foamfx.world.geometry import build_colliders

    xs, vs = falling_block_cm(frames=2)
    src = author_points_stage(tmp_path / "fall.usda", xs, vs, [np.arange(216)] * 2, meters_per_unit=0.01, up="Z")
    stage = Usd.Stage.Open(str(src))
    cube = UsdGeom.Mesh.Define(stage, "/sim/rock")
    cube.CreatePointsAttr([tuple(c) for c in CUBE_CM])
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr([i for q in CUBE_QUADS for i in q])
    stage.GetRootLayer().Save()
    # an OBJ of the same cube, in the source's centimetres and z up
    obj = tmp_path / "rock.obj"
    obj.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in CUBE_CM)
                   + "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in CUBE_QUADS))
    for collider in ("/sim/rock", obj):
        out = tmp_path / f"shot_{Path(str(collider)).suffix or 'usd'}"
        code, err = cli(capsys, "import", src, "--out", out, "--collider", collider, "--quiet")
        assert (code, err) == (0, "")
        water = cache_io.open(out)
        where = "manifest"
        colliders = build_colliders(water_scene(water.manifest, where), water_grid(water.manifest, where))
        centre_m = (np.array([[20.0, 0.0, 20.0]]) * 0.01) @ Z_UP_TO_Y_UP.T
        outside = centre_m + [[0.0, 0.25, 0.0]]
        phi = colliders.phi(np.concatenate([centre_m, outside]), 0.0)
        assert phi[0] < -0.05 and phi[1] > 0.1, collider  # the centre 10 cm inside, 15 cm clear above it


def test_vtu_sequence_with_ids_and_velocities(dam_break, tmp_path, capsys):
    orig = cache_io.open(dam_break)
    (tmp_path / "vtu").mkdir()
    for f in orig.frames:
        fr = orig[f]
        cells = [("vertex", np.arange(fr.count).reshape(-1, 1))]
        meshio.write(str(tmp_path / "vtu" / f"water_{f:04d}.vtu"),
                     meshio.Mesh(fr["position"], cells, point_data={"id": fr["id"], "velocity": fr["velocity"]}))
    code, err = cli(capsys, "import", tmp_path / "vtu" / "water_####.vtu", "--out", tmp_path / "shot", "--fps",
                    orig.fps, "--quiet")
    assert (code, err) == (0, "")
    back = cache_io.open(tmp_path / "shot")
    for f in orig.frames:
        for name in ("id", "position", "velocity"):
            np.testing.assert_array_equal(back[f][name], orig[f][name])
    np.testing.assert_allclose(back[5]["acceleration"], orig[5]["acceleration"], rtol=0.01, atol=1e-3)


# -- refusals -------------------------------------------------------------------------------------


def bad_sources(tmp_path):
    from pxr import Usd, UsdGeom, Vt

    out = {}
    s = Usd.Stage.CreateNew(str(tmp_path / "no_points.usda"))
    UsdGeom.Xform.Define(s, "/world")
    s.GetRootLayer().Save()
    out["no points prim"] = (tmp_path / "no_points.usda", "no UsdGeomPoints")
    x = lattice(3, 1.0)
    out["mismatched lengths"] = (author_points_stage(tmp_path / "lengths.usda", [x], [x[:-1]]), "velocity: 26 values")
    nan = x.copy()
    nan[4, 1] = np.nan
    out["NaN"] = (author_points_stage(tmp_path / "nan.usda", [nan]), "NaN")
    seq = tmp_path / "seq"
    seq.mkdir()
    for f in (1, 2, 4):
        meshio.write(str(seq / f"frame_{f:04d}.ply"), meshio.Mesh(x, []))
    out["missing frame"] = (seq / "frame_####.ply", "frame 3 missing")
    (tmp_path / "garbage.usda").write_text("this is not USD\n")
    out["unreadable USD"] = (tmp_path / "garbage.usda", "not a readable USD file")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "frame_0001.ply").write_text("ply\nthis is no header\n")
    (junk / "frame_0002.ply").write_text("nothing\n")
    out["unreadable PLY"] = (junk / "frame_####.ply", "unreadable point file")
    out["no such file"] = (tmp_path / "absent.usd", "no such file")
    s = Usd.Stage.CreateNew(str(tmp_path / "two.usda"))
    for name in ("a", "b"):
        UsdGeom.Points.Define(s, f"/{name}").CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(x.astype(np.float32)), 1)
    s.GetRootLayer().Save()
    out["two points prims"] = (tmp_path / "two.usda", "choose one with --prim")
    return out


def test_bad_sources_exit_2_with_one_line(tmp_path, capsys):
    for what, (src, message) in bad_sources(tmp_path).items():
        code, err = cli(capsys, "import", src, "--out", tmp_path / "out", "--quiet")
        lines = err.strip().splitlines()
        assert code == 2, what
        assert len(lines) == 1 and message in lines[0] and str(src.name).split("#")[0] in lines[0], (what, err)
        assert not list((tmp_path / "out").glob("water/frame_*.npz")), what


def test_bad_options_exit_2(tmp_path, capsys):
    xs, vs = falling_block_cm(frames=2)
    src = author_points_stage(tmp_path / "fall.usda", xs, vs, meters_per_unit=0.01, up="Z")
    for args, message in [(["--frames", "5:9"], "outside"), (["--map", "colour=Cd"], "--map"),
                          (["--prim", "/nothing"], "--prim /nothing"), (["--preset", "tiny"], "needs --scene"),
                          (["--collider", tmp_path / "none.obj"], "no such mesh")]:
        code, err = cli(capsys, "import", src, "--out", tmp_path / "out", "--quiet", *args)
        assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, (args, err)


# -- resume -----------------------------------------------------------------------------------------


def frames_of(cache):
    return {f: {k: np.array(cache[f][k]) for k in cache.attributes} for f in cache.frames}


def test_rerun_skips_finished_frames_resumes_and_force_redoes(tmp_path, capsys):
    xs, _ = falling_block_cm(frames=6, with_velocity=False)
    spin = [x + np.stack([np.sin(0.3 * k + x[:, 1]), np.zeros(len(x)), np.cos(0.2 * k * x[:, 0])], 1)
            for k, x in enumerate(xs)]
    src = author_points_stage(tmp_path / "s.usda", spin, meters_per_unit=0.01, up="Z", fps=FALL_FPS)
    out = tmp_path / "shot"
    args = ["import", src, "--out", out]
    assert cli(capsys, *args, "--quiet") == (0, "")
    water = out / "water"
    first = frames_of(cache_io.open(out))
    stamp = {f: (water / cache_io.frame_filename(f)).stat().st_mtime_ns for f in first}
    code, err = cli(capsys, *args)
    assert code == 0 and "0 written, 6 already done" in err
    assert all((water / cache_io.frame_filename(f)).stat().st_mtime_ns == stamp[f] for f in first)
    # an interrupted run: frame 6 lost; the saved state of the last frame is gone too
    (water / cache_io.frame_filename(6)).unlink()
    (water / import_run.STATE).unlink()
    assert cli(capsys, *args, "--quiet") == (0, "")
    assert frames_of(cache_io.open(out)).keys() == first.keys()
    again = frames_of(cache_io.open(out))
    for f in first:
        for k in first[f]:
            np.testing.assert_array_equal(again[f][k], first[f][k], err_msg=f"frame {f} {k}")
    code, err = cli(capsys, *args, "--omega", "vorticity", "--quiet")
    assert code == 2 and "--force" in err
    assert cli(capsys, *args, "--omega", "vorticity", "--force", "--quiet") == (0, "")
    assert json.loads((water / "manifest.json").read_text())["import"]["omega_method"] == "vorticity"


# -- the rest of foamfx on an import ----------------------------------------------------------------


@pytest.mark.slow
def test_foam_births_and_every_command_work_on_the_import(dam_break, imported, tmp_path, capsys):
    scene = DAM_BREAK
    births = {}
    for name, shot in (("orig", dam_break), ("import", imported[import_run.DEFAULT_OMEGA])):
        code, err = cli(capsys, "foam", scene, "--preset", "tiny", "--water", shot, "--out", tmp_path / name,
                        "--quiet")
        assert (code, err) == (0, "")
        foam = cache_io.open(tmp_path / name / "foam")
        births[name] = {f: int(foam[f].meta["born"]) for f in foam.frames}
    print(f"foam births per frame: {births}")
    assert births["orig"].keys() == births["import"].keys()
    assert sum(births["orig"].values()) > 100
    for f, n in births["orig"].items():
        assert abs(births["import"][f] - n) <= 0.2 * max(n, 5), f
    shot = imported[import_run.DEFAULT_OMEGA]
    # foam written into the imported shot, then export, render and inspect read it all
    assert cli(capsys, "foam", scene, "--preset", "tiny", "--water", shot, "--out", shot, "--quiet")[0] == 0
    assert cli(capsys, "export", shot, "--usd", "--quiet")[0] == 0
    assert (shot / "usd" / "foamfx.usda").is_file()
    assert cli(capsys, "render", shot, "--frames", "7", "--size", "64x48", "--no-video", "--quiet")[0] == 0
    assert list((shot / "render").rglob("*.png"))
    code = main(["inspect", str(shot), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and "water" in json.dumps(report)
    # the pipeline's downstream stages over the imported water, then a wedge of two foam looks
    job = tmp_path / "job"
    shutil.copytree(shot / "water", job / "water")
    code, err = cli(capsys, "run", scene, "--preset", "tiny", "--out", job, "--stages", "foam,export,render",
                    "--quiet")
    assert (code, err) == (0, "")
    assert cache_io.open(job / "foam").frames == cache_io.open(job / "water").frames
    assert (job / "usd" / "foamfx.usda").is_file() and list((job / "render").glob("frame_*.png"))
    code, err = cli(capsys, "wedge", scene, "--preset", "tiny", "--water", job, "--out", tmp_path / "wedge",
                    "--set", "foam.motion.alpha=0,10", "--quiet")
    assert (code, err) == (0, "")
    rows = json.loads((tmp_path / "wedge" / "wedges.json").read_text())
    assert len(rows if isinstance(rows, list) else rows["wedges"]) == 2


# -- the omega methods on analytic flows --------------------------------------------------------------


def test_both_omega_methods_read_a_rigid_spin_as_its_angular_velocity():
    """A block spun up from rest to v = Omega x r in one frame: omega = Omega inside it (Eq. 13, scaled I)."""
    from foamfx.importer import derive

    spacing = 0.05
    dx = 2 * spacing
    h = 2 * dx
    mass = 1000.0 * spacing ** 3
    inertia = mass * h * h / 6.0
    x = lattice(20, spacing) + np.random.default_rng(0).uniform(-0.1, 0.1, (8000, 3)) * spacing
    centre = x.mean(axis=0)
    omega = np.array([0.3, -1.2, 2.0])
    v = np.cross(omega, x - centre)
    inside = (np.abs(x - centre) < 0.5 * 20 * spacing - h).all(axis=1)
    _, om_v = derive.vorticity_omega(x, v, h, inertia)
    np.testing.assert_allclose(om_v[inside], np.broadcast_to(omega, om_v[inside].shape), rtol=1e-4, atol=1e-5)
    # the torque method is the solver's angular stage given the frame as one substep: the same L
    from foamfx.solver.angular import AngularMomentumStage

    dt = 1.0 / 24.0
    stage = AngularMomentumStage(dx, mass)
    assert stage.inertia == pytest.approx(inertia, rel=1e-12)
    L_solver = np.zeros_like(x)
    stage.step(x, np.zeros_like(v), v, GRAVITY * dt, dt, L_solver)
    L, om_t = derive.torque_step(x, v, np.zeros_like(v), np.zeros_like(v), GRAVITY, mass, dt, h,
                                 (0.0, 0.0, 0.0), inertia, {})
    np.testing.assert_allclose(L, L_solver, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(L, om_t * inertia)
    # and reads the spin about its axis, at the solver's calibration (within 25 % for this lattice)
    mean = om_t[inside].mean(axis=0)
    assert np.dot(mean, omega) / (np.linalg.norm(mean) * np.linalg.norm(omega)) > 0.999
    assert 0.75 < np.linalg.norm(mean) / np.linalg.norm(omega) < 1.1
    # gravity alone (a uniform force) adds no spin
    _, still = derive.torque_step(x, v, v - GRAVITY * dt, np.zeros_like(v), GRAVITY, mass, dt, h,
                                  (0.0, 0.0, 0.0), inertia, {})
    assert np.abs(still).max() < 1e-9


def test_vorticity_of_a_shear_flow_is_half_its_shear_rate():
    from foamfx.importer import derive

    x = lattice(12, 0.05)
    v = np.stack([3.0 * x[:, 1], np.zeros(len(x)), np.zeros(len(x))], axis=1)  # u = 3 y: curl_z = -3
    _, om = derive.vorticity_omega(x, v, 0.2, 1.0)
    np.testing.assert_allclose(om, np.broadcast_to([0.0, 0.0, -1.5], om.shape), atol=1e-5)
