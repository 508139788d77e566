"""USD mesh prims as colliders (static, moved by xform samples, deforming) and as emitter volumes.

Every USD file is written here with pxr. The physics runs on small grids
(16^3, a few frames); each test compares against a path foamfx already had
(a mesh file, a TOML motion, a built-in emitter box) or checks a
conservation law.
"""

import numpy as np
import pytest

from foamfx.solver.flip import FlipSolver
from foamfx.experiments.common import scene_from_dict
from helpers import assert_one_line
from pxr import Gf, Usd, UsdGeom, Vt  # a hard dependency: missing is a failure, not a skip


def box_mesh(lo, hi):
    """(points (8, 3), triangles (12, 3)) of the box [lo, hi], outward faces."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return pts, np.array(tris)


def tank_mesh(inner_lo, inner_hi, wall):
    """An open-top tank: floor and four walls as one closed solid, 10 boxes' worth of faces merged.

    Returns a list of (points, triangles) boxes (floor, 4 walls); each box is closed.
    """
    (x0, y0, z0), (x1, y1, z1) = inner_lo, inner_hi
    w = wall
    boxes = [((x0 - w, y0 - w, z0 - w), (x1 + w, y0, z1 + w)),  # floor
             ((x0 - w, y0, z0 - w), (x0, y1, z1 + w)), ((x1, y0, z0 - w), (x1 + w, y1, z1 + w)),
             ((x0, y0, z0 - w), (x1, y1, z0)), ((x0, y0, z1), (x1, y1, z1 + w))]
    pts, tris = [], []
    for lo, hi in boxes:
        p, t = box_mesh(lo, hi)
        tris.append(t + sum(len(q) for q in pts))
        pts.append(p)
    return np.concatenate(pts), np.concatenate(tris)


def write_obj(path, pts, tris):
    lines = [f"v {a!r} {b!r} {c!r}" for a, b, c in pts] + [f"f {a} {b} {c}" for a, b, c in tris + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def new_stage(path, meters_per_unit=1.0, up="Y", fps=24.0):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, up)
    stage.SetTimeCodesPerSecond(fps)
    return stage


def define_mesh(stage, prim_path, pts, tris, counts=None):
    mesh = UsdGeom.Mesh.Define(stage, prim_path)
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in pts]))
    mesh.CreateFaceVertexCountsAttr().Set([3] * len(tris) if counts is None else counts)
    mesh.CreateFaceVertexIndicesAttr().Set([int(i) for i in np.asarray(tris).reshape(-1)])
    return mesh


def scene(tmp_path, **sections):
    data = {"scene": {"name": "usd", "fps": 24.0, "frames": [1, 25], "seed": 3},
            "domain": {"size": [1.0, 1.0, 1.0], "resolution": 16},
            "angular": {"enabled": False}}
    data.update(sections)
    s = scene_from_dict(data, "usd")
    s.path = tmp_path / "scene.toml"  # relative files resolve from here
    return s


def run(s, frames):
    solver = FlipSolver(s)
    solver.initialize()
    for _ in range(frames):
        solver.advance_frame()
    return solver


# -- static: a tank --------------------------------------------------------------------------------

@pytest.mark.parametrize("units", ["m_y_up", "cm_z_up"])
def test_a_usd_tank_holds_the_same_water_as_the_tank_as_a_mesh_file(tmp_path, units):
    """The tank as a USD mesh = the tank as an OBJ in metres.

    In metres, y up, with float32-exact corners: bit for bit. In centimetres,
    z up, under a translated parent: the same to round-off.
    """
    pts_m, tris = tank_mesh((0.1875, 0.125, 0.1875), (0.8125, 0.875, 0.8125), 0.125)
    write_obj(tmp_path / "tank.obj", pts_m, tris)
    if units == "m_y_up":
        stage = new_stage(tmp_path / "set.usda")
        define_mesh(stage, "/set/tank", pts_m, tris)
    else:  # foamfx (x, y, z) is USD z-up (x, -z, y); in cm, and the parent moves it by (10, -20, 5) cm
        offset_cm = np.array([10.0, -20.0, 5.0])
        pts_cm = np.stack([pts_m[:, 0], -pts_m[:, 2], pts_m[:, 1]], axis=1) * 100.0 - offset_cm
        stage = new_stage(tmp_path / "set.usda", meters_per_unit=0.01, up="Z")
        UsdGeom.Xform.Define(stage, "/set").AddTranslateOp().Set(Gf.Vec3d(*offset_cm))
        define_mesh(stage, "/set/tank", pts_cm, tris)
    stage.Save()
    water = {"volume": {"shape": "box", "center": [0.5, 0.35, 0.5], "size": [0.5, 0.4, 0.5]}}
    results = []
    for solid in ({"shape": "mesh", "file": "tank.obj"}, {"shape": "usd", "file": "set.usda", "prim": "/set/tank"}):
        solver = run(scene(tmp_path, fluids=[water], colliders=[{"solid": solid}]), 3)
        cells = solver.colliders.cell_phi(0.0).copy()
        results.append((cells, solver.particles.x.copy(), solver.particles.v.copy()))
    (phi_a, x_a, v_a), (phi_b, x_b, v_b) = results
    assert (phi_a < 0).sum() > 100 and x_a.shape == x_b.shape  # the tank is there, so is the water
    assert np.abs(v_a[:, 1]).max() > 0.1  # and it has moved
    if units == "m_y_up":
        assert np.array_equal(phi_b, phi_a) and np.array_equal(x_b, x_a) and np.array_equal(v_b, v_a)
    else:
        np.testing.assert_allclose(phi_b, phi_a, rtol=0, atol=1e-9)
        np.testing.assert_allclose(x_b, x_a, rtol=0, atol=1e-7)
        np.testing.assert_allclose(v_b, v_a, rtol=0, atol=1e-6)


# -- rigid: xform time samples ---------------------------------------------------------------------

PADDLE_CENTER = np.array([0.35, 0.3, 0.5])
PADDLE_HALF = np.array([0.0625, 0.1875, 0.125])  # exact in float32 (USD points) and float64 (OBJ)
V_PADDLE = np.array([0.4, 0.0, 0.0])  # m/s
W_PADDLE = 2.0  # rad/s about +y


def test_a_paddle_moved_by_usd_xform_samples_moves_like_the_same_motion_keyed_in_toml(tmp_path):
    """translate and rotateY sampled once a frame = linear_velocity and angular_velocity in the scene."""
    pts, tris = box_mesh(-PADDLE_HALF, PADDLE_HALF)
    write_obj(tmp_path / "paddle.obj", pts + PADDLE_CENTER, tris)
    stage = new_stage(tmp_path / "rig.usda")
    rig = UsdGeom.Xform.Define(stage, "/rig")
    move, turn = rig.AddTranslateOp(), rig.AddRotateYOp(precision=UsdGeom.XformOp.PrecisionDouble)
    for frame in range(1, 30):
        t = (frame - 1) / 24.0
        move.Set(Gf.Vec3d(*(PADDLE_CENTER + V_PADDLE * t)), frame)
        turn.Set(float(np.degrees(W_PADDLE * t)), frame)
    define_mesh(stage, "/rig/paddle", pts, tris)
    stage.Save()
    water = {"volume": {"shape": "box", "center": [0.5, 0.2, 0.5], "size": [1.0, 0.4, 1.0]}}
    toml = {"solid": {"shape": "mesh", "file": "paddle.obj"},
            "motion": {"linear_velocity": V_PADDLE.tolist(), "angular_velocity": [0.0, W_PADDLE, 0.0]}}
    usd = {"solid": {"shape": "usd", "file": "rig.usda", "prim": "/rig/paddle"}}
    solvers = [run(scene(tmp_path, fluids=[water], colliders=[c]), 3) for c in (toml, usd)]
    a, b = (s.colliders.colliders[0] for s in solvers)
    probe = np.random.default_rng(1).uniform(0.1, 0.9, (200, 3))
    for t in (0.0, 0.013, 1 / 24, 0.1):  # at frames and between them
        ra, ta = a.transform(t)
        rb, tb = b.transform(t)
        np.testing.assert_allclose(rb, ra, atol=1e-12)
        np.testing.assert_allclose(tb, ta, atol=1e-12)
        np.testing.assert_allclose(b.velocity(probe, t), a.velocity(probe, t), atol=1e-9)
        np.testing.assert_allclose(b.phi(probe, t), a.phi(probe, t), atol=1e-12)
    (xa, va), (xb, vb) = ((s.particles.x, s.particles.v) for s in solvers)
    assert xa.shape == xb.shape
    np.testing.assert_allclose(xb, xa, atol=1e-7)
    np.testing.assert_allclose(vb, va, atol=1e-6)
    assert np.abs(va).max() > 0.3  # the paddle stirs the water


# -- deforming: time-sampled points ----------------------------------------------------------------

def test_a_plate_whose_points_move_pushes_water_and_keeps_it_out(tmp_path):
    """A plate, its points sampled per frame sliding along +x: momentum in +x, volume kept, none inside."""
    speed = 0.6  # m/s
    lo, hi = np.array([0.05, -0.1, -0.1]), np.array([0.2, 0.6, 1.1])  # 2.4 cells thick, wall to wall
    pts, tris = box_mesh(lo, hi)
    stage = new_stage(tmp_path / "plate.usda")
    mesh = define_mesh(stage, "/plate", pts, tris)
    for frame in range(1, 30):
        shift = np.array([speed * (frame - 1) / 24.0, 0.0, 0.0])
        mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p + shift)) for p in pts]), frame)
    stage.Save()
    water = {"volume": {"shape": "box", "center": [0.6, 0.15, 0.5], "size": [0.7, 0.3, 1.0]}}
    s = scene(tmp_path, fluids=[water], colliders=[{"solid": {"shape": "usd", "file": "plate.usda",
                                                              "prim": "/plate"}}],
              solver={"gravity": [0.0, -9.81, 0.0]})
    solver = FlipSolver(s)
    solver.initialize()
    plate = solver.colliders.colliders[0]
    # the solid's velocity is the points' velocity, its SDF the moved plate's
    probe = np.array([[0.125 + speed * 0.1, 0.2, 0.5], [0.24 + speed * 0.1, 0.2, 0.5]])
    np.testing.assert_allclose(plate.velocity(probe, 0.1), [[speed, 0, 0]] * 2, atol=1e-6)
    from foamfx.world.colliders import Collider, TriangleMesh

    moved = Collider(TriangleMesh(pts + [speed * 0.1, 0.0, 0.0], tris, solver.grid.dx, plate.shape.band_cells))
    grid_points = np.random.default_rng(2).uniform(0.0, 1.0, (500, 3))
    np.testing.assert_allclose(plate.phi(grid_points, 0.1), moved.phi(grid_points, 0.0), atol=1e-6)
    assert plate.phi(probe, 0.1)[0] < -0.04 and plate.phi(probe, 0.1)[1] == pytest.approx(0.04, abs=1e-6)
    n0 = len(solver.particles)
    p0 = solver.particle_mass * solver.particles.v[:, 0].sum()
    momentum, inside, contact = [], [], []
    for _ in range(6):
        solver.advance_frame()
        p = solver.particles
        momentum.append(solver.particle_mass * p.v[:, 0].sum())
        phi = plate.phi(p.x, solver.time)
        inside.append(int((phi < 0.0).sum()))
        touching = phi < solver.grid.dx  # the water against the plate's face moves with it
        contact.append(float(p.v[touching, 0].mean()))
    assert p0 == 0.0
    assert min(momentum) > 0.0 and momentum[-1] > 0.5 * solver.particle_mass * n0 * speed * 0.05
    assert len(solver.particles) == n0  # no water lost or made
    assert max(inside) == 0, inside  # none inside the plate at any frame's end
    assert min(contact) > 0.8 * speed, contact
    front = solver.particles.x[:, 0].min()
    assert front > lo[0] + speed * solver.time + 0.5 * (hi[0] - lo[0])  # the water ahead of the plate
    shape = plate.shape
    assert shape.builds <= 6 * solver.params.max_substeps + 2  # one rebuild per substep, not three
    # after its last sample (frame 29) the plate rests: built once more, then never again
    builds = shape.builds
    for t in (1.2, 1.25, 2.0, 7.5):
        shape.at(t)
    assert shape.builds == builds + 1
    np.testing.assert_array_equal(plate.velocity(probe, 2.0), np.zeros((2, 3)))
    # the collider set repacks when the plate was moved to a new time by someone else
    later = solver.time + 0.02
    alone = plate.phi(grid_points, later)  # first: the plate is at `later` before the set asks
    np.testing.assert_array_equal(solver.colliders.phi(grid_points, later), alone)


# -- emitters --------------------------------------------------------------------------------------

def test_a_usd_box_emitter_emits_the_same_water_as_the_built_in_box(tmp_path):
    """A box mesh prim as an emitter volume (in cm, z up) = the same box as a built-in emitter."""
    lo, hi = np.array([0.25, 0.5, 0.375]), np.array([0.5, 0.75, 0.625])  # faces on cell faces (dx = 1/16)
    pts, tris = box_mesh(lo, hi)
    stage = new_stage(tmp_path / "nozzle.usda", meters_per_unit=0.01, up="Z")
    define_mesh(stage, "/fx/nozzle", np.stack([pts[:, 0], -pts[:, 2], pts[:, 1]], axis=1) * 100.0, tris)
    stage.Save()
    box = {"shape": "box", "center": (0.5 * (lo + hi)).tolist(), "size": (hi - lo).tolist()}
    usd = {"shape": "usd", "file": "nozzle.usda", "prim": "/fx/nozzle"}
    out = []
    for volume in (box, usd):
        solver = run(scene(tmp_path, emitters=[{"volume": volume, "velocity": [1.0, 0.0, 0.0], "frames": [1, 3]}]), 4)
        out.append((solver.particles.x.copy(), solver.particles.v.copy()))
    (xa, va), (xb, vb) = out
    assert xa.shape[0] > 500 and xa.shape == xb.shape
    np.testing.assert_allclose(xb, xa, atol=1e-9)
    np.testing.assert_allclose(vb, va, atol=1e-9)


# -- bad input -------------------------------------------------------------------------------------

def test_bad_usd_input_exits_2_with_one_line_naming_file_and_key(tmp_path, capsys):
    from foamfx.cli.main import main

    pts, tris = box_mesh([0.4, 0.1, 0.4], [0.6, 0.3, 0.6])
    stage = new_stage(tmp_path / "set.usda")
    define_mesh(stage, "/set/rock", pts, tris)
    UsdGeom.Camera.Define(stage, "/set/cam")
    bad = define_mesh(stage, "/set/broken", pts, tris)
    bad.GetFaceVertexIndicesAttr().Set([int(i) for i in tris.reshape(-1)][:-1] + [8])
    stage.Save()
    base = ('[scene]\nname = "bad"\nframes = [1, 2]\n[domain]\nresolution = 8\n[[fluids]]\n'
            'volume = { shape = "box", center = [0.5, 0.6, 0.5], size = [0.5, 0.2, 0.5] }\n')
    cases = {
        "missing file": ('file = "nothere.usda", prim = "/set/rock"', "colliders.0.solid.file", "nothere.usda"),
        "missing prim": ('file = "set.usda", prim = "/set/stone"', "colliders.0.solid.prim", "/set/stone"),
        "not a mesh": ('file = "set.usda", prim = "/set/cam"', "colliders.0.solid.prim", "Camera"),
        "bad index": ('file = "set.usda", prim = "/set/broken"', "colliders.0.solid.prim", "faceVertexIndices"),
    }
    for what, (entry, key, needle) in cases.items():
        path = tmp_path / "scene.toml"
        path.write_text(base + f"[[colliders]]\nsolid = {{ shape = \"usd\", {entry} }}\n")
        code = main(["sim", str(path), "--out", str(tmp_path / "out"), "--quiet"])
        err = capsys.readouterr().err
        assert_one_line(code, err, str(path), key, needle)
        if what != "missing file":
            assert "set.usda" in err, err
    # an emitter volume says its own key
    path.write_text(base + '[[emitters]]\nvolume = { shape = "usd", file = "set.usda", prim = "/set/cam" }\n')
    code = main(["sim", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert_one_line(code, capsys.readouterr().err, "emitters.0.volume.prim", "Camera", "set.usda")


# -- the cache knows the file ----------------------------------------------------------------------

def test_the_manifest_records_the_usd_file_and_a_changed_file_is_not_resumed(tmp_path, capsys):
    import json

    from foamfx.cli.main import main

    pts, tris = box_mesh([0.375, 0.0, 0.375], [0.625, 0.25, 0.625])
    stage = new_stage(tmp_path / "rock.usda")
    define_mesh(stage, "/rock", pts, tris)
    define_mesh(stage, "/nozzle", *box_mesh([0.125, 0.625, 0.125], [0.375, 0.875, 0.375]))  # 2 cells wide
    stage.Save()
    path = tmp_path / "scene.toml"
    path.write_text('[scene]\nname = "rock"\nframes = [1, 2]\n[domain]\nresolution = 8\n'
                    '[angular]\nenabled = false\n[[fluids]]\n'
                    'volume = { shape = "box", center = [0.5, 0.6, 0.5], size = [0.5, 0.2, 0.5] }\n'
                    '[[colliders]]\nsolid = { shape = "usd", file = "rock.usda", prim = "/rock" }\n'
                    '[[emitters]]\nvolume = { shape = "usd", file = "rock.usda", prim = "/nozzle" }\n')
    out = tmp_path / "out"
    assert main(["sim", str(path), "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    manifest = json.loads((out / "water" / "manifest.json").read_text())
    entry = manifest["usd_files"]["colliders.0.solid"]
    assert entry["path"] == str((tmp_path / "rock.usda").resolve()) and entry["prim"] == "/rock"
    assert len(entry["sha256"]) == 16 and manifest["usd_files"]["emitters.0.volume"]["prim"] == "/nozzle"
    from foamfx.io.cache import open as open_cache
    from foamfx.scene.model import LoadedScene, load
    from foamfx.solver.preflight import estimate

    water = open_cache(out / "water")
    assert water[2]["position"].shape[0] > water[1]["position"].shape[0]  # the nozzle emitted
    # pre-flight counts the nozzle's volume: 0.25^3 m^3 more water than without it
    loaded = load(path)
    without = LoadedScene(loaded.model.model_copy(update={"emitters": []}), path, None, {})
    with_nozzle, without = estimate(loaded), estimate(without)
    assert with_nozzle.particles - without.particles == pytest.approx(0.25 ** 3 / (1 / 8) ** 3 * 8, rel=1e-6)
    # the same file again: the finished cache is kept; a moved point: the cache is of another scene
    assert main(["sim", str(path), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/rock"))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in pts + [0.0, 0.125, 0.0]]))
    stage.Save()
    code = main(["sim", str(path), "--out", str(out), "--quiet"])
    assert_one_line(code, capsys.readouterr().err, "different scene", "--force")
    # nor does the foam pass rebuild the solids from the changed file
    code = main(["foam", str(path), "--water", str(out / "water"), "--out", str(out), "--quiet"])
    assert_one_line(code, capsys.readouterr().err, "usd_files.colliders.0.solid", "rock.usda", "changed")


def test_a_usd_emitter_turned_by_its_xform_samples_emits_like_the_still_prim_turned_by_a_motion(tmp_path):
    """rotateY sampled per frame on the nozzle's parent = the unanimated nozzle with angular_velocity."""
    rate = np.pi  # rad/s about +y, through the nozzle's centre
    center = np.array([0.5, 0.625, 0.5])
    pts, tris = box_mesh([-0.125, -0.0625, -0.0625], [0.125, 0.0625, 0.0625])
    stage = new_stage(tmp_path / "fx.usda")
    still = UsdGeom.Xform.Define(stage, "/still")
    still.AddTranslateOp().Set(Gf.Vec3d(*center))
    define_mesh(stage, "/still/nozzle", pts, tris)
    spun = UsdGeom.Xform.Define(stage, "/spun")
    spun.AddTranslateOp().Set(Gf.Vec3d(*center))
    turn = spun.AddRotateYOp(precision=UsdGeom.XformOp.PrecisionDouble)
    for frame in range(1, 30):
        turn.Set(float(np.degrees(rate * (frame - 1) / 24.0)), frame)
    define_mesh(stage, "/spun/nozzle", pts, tris)
    stage.Save()
    emitters = [
        {"volume": {"shape": "usd", "file": "fx.usda", "prim": "/still/nozzle"}, "velocity": [1.0, 0.0, 0.0],
         "motion": {"angular_velocity": [0.0, rate, 0.0]}},
        {"volume": {"shape": "usd", "file": "fx.usda", "prim": "/spun/nozzle"}, "velocity": [1.0, 0.0, 0.0]}]
    out = []
    for e in emitters:
        solver = run(scene(tmp_path, emitters=[e], solver={"gravity": [0.0, 0.0, 0.0]}), 4)
        out.append((solver.particles.x.copy(), solver.particles.v.copy()))
    (xa, va), (xb, vb) = out
    assert xa.shape[0] > 150 and xa.shape == xb.shape
    np.testing.assert_allclose(xb, xa, atol=1e-7)
    np.testing.assert_allclose(vb, va, atol=1e-6)
    # the jet turned with the nozzle: after 4 frames (pi/6 rad) the newest water leaves along -z too
    assert va[:, 2].min() < -0.3
