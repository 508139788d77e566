"""Solids: analytic and mesh SDFs, rigid motion, collider sets, particle push-out."""

import math
from pathlib import Path

import meshio
import numpy as np
import pytest

from foamfx.core.errors import SceneError
from foamfx.core.grid import MacGrid
from foamfx.world.colliders import (Box, Collider, ColliderSet, Cylinder, Mesh, Motion, Sphere,
                                     euler_xyz_matrix)

ROOT = Path(__file__).resolve().parent.parent
U_CORRIDOR = ROOT / "houdini_style_scenes" / "meshes" / "u_corridor.obj"


def cube_mesh(side=1.0):
    """meshio cube [-side/2, side/2]^3, 12 outward triangles."""
    h = 0.5 * side
    pts = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    tris = [[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads]
    return pts, np.array(tris)


def analytic_box(p, half):
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


# ------------------------------------------------------------------ analytic shapes


def test_box_sdf_hand_values():
    box = Collider(Box((1.0, 0.0, 0.0), (2.0, 1.0, 1.0)))
    pts = np.array([[1.0, 0.0, 0.0], [1.0, 0.4, 0.0], [3.0, 0.0, 0.0], [3.0, 1.5, 0.0], [2.5, 1.5, 1.5]])
    expected = [-0.5, -0.1, 1.0, math.sqrt(2.0), 1.5]
    np.testing.assert_allclose(box.phi(pts, 0.0), expected, atol=1e-12)


def test_rotated_box_sdf_hand_values():
    # 90 deg about z: the long local x axis (size 2) now lies along world y.
    box = Collider(Box((0.0, 0.0, 0.0), (2.0, 1.0, 1.0), rotation_deg=(0.0, 0.0, 90.0)))
    pts = np.array([[0.0, 1.5, 0.0], [1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.9, 0.0]])
    np.testing.assert_allclose(box.phi(pts, 0.0), [0.5, 1.0, -0.5, -0.1], atol=1e-12)
    # 45 deg about y: a corner direction of the x-z square is now along world x.
    box45 = Collider(Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), rotation_deg=(0.0, 45.0, 0.0)))
    np.testing.assert_allclose(box45.phi([[1.0, 0.0, 0.0]], 0.0), [1.0 - math.sqrt(0.5)], atol=1e-12)


def test_euler_order_is_x_then_y_then_z():
    r = euler_xyz_matrix((90.0, 90.0, 0.0))
    # X first takes +y to +z, then Y takes +z to +x.
    np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], atol=1e-12)


def test_sphere_and_cylinder_sdf_hand_values():
    sphere = Collider(Sphere((0.0, 1.0, 0.0), 0.5))
    np.testing.assert_allclose(sphere.phi([[0.0, 1.0, 0.0], [0.0, 1.0, 2.0], [0.3, 1.0, 0.0]], 0.0),
                               [-0.5, 1.5, -0.2], atol=1e-12)
    cyl = Collider(Cylinder((0.0, 0.0, 0.0), radius=1.0, height=2.0))  # along y
    pts = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.8, 0.5]]
    np.testing.assert_allclose(cyl.phi(pts, 0.0), [-1.0, 1.0, 2.0, math.sqrt(2.0), -0.2], atol=1e-12)
    cyl_x = Collider(Cylinder((0.0, 0.0, 0.0), radius=1.0, height=2.0, axis=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(cyl_x.phi([[3.0, 0.0, 0.0], [0.0, 2.0, 0.0]], 0.0), [2.0, 1.0], atol=1e-12)


def test_invert_makes_a_container():
    tank = Collider(Box((0.0, 0.0, 0.0), (2.0, 2.0, 2.0)), invert=True)
    np.testing.assert_allclose(tank.phi([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]], 0.0), [1.0, -0.5], atol=1e-12)


# ------------------------------------------------------------------ meshes


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_mesh_cube_matches_analytic_box(tmp_path, suffix):
    pts, tris = cube_mesh()
    path = tmp_path / f"cube{suffix}"
    meshio.write(str(path), meshio.Mesh(pts, [("triangle", tris)]))
    res = 0.1
    mesh = Mesh(path, resolution=res)
    rng = np.random.default_rng(1)
    samples = rng.uniform(-1.2, 1.2, size=(4000, 3))  # the grid box is [-1.1, 1.1]^3
    err = np.abs(mesh.sdf_local(samples) - analytic_box(samples, 0.5))
    assert err.max() < 0.5 * res
    # Placement: world = R @ (scale * p) + translate.
    placed = Collider(Mesh(path, translate=(2.0, 0.0, 0.0), scale=2.0, resolution=0.2))
    np.testing.assert_allclose(placed.phi([[2.0, 0.0, 0.0], [4.0, 0.0, 0.0]], 0.0), [-1.0, 1.0], atol=0.05)


def test_mesh_with_a_hole_keeps_its_inside(tmp_path):
    pts, tris = cube_mesh()
    path = tmp_path / "open_cube.obj"
    meshio.write(str(path), meshio.Mesh(pts, [("triangle", tris[1:])]))  # one triangle missing
    mesh = Mesh(path, resolution=0.1)
    # the missing triangle is the z > y half of the x = -0.5 face
    inside = [[0.0, 0.0, 0.0], [0.3, 0.2, -0.1], [-0.3, -0.1, 0.2]]
    outside = [[0.9, 0.0, 0.0], [0.0, -0.9, 0.0], [-0.7, -0.1, 0.2]]
    assert (mesh.sdf_local(np.array(inside)) < -0.1).all()
    assert (mesh.sdf_local(np.array(outside)) > 0.1).all()


def test_u_corridor_floor_is_solid_and_channel_is_open():
    assert U_CORRIDOR.stat().st_size < 200_000
    read = meshio.read(str(U_CORRIDOR))
    lo, hi = read.points.min(axis=0), read.points.max(axis=0)
    assert (lo >= 0.0).all() and (hi <= [2.0, 1.0, 2.0]).all()
    corridor = Collider(Mesh(U_CORRIDOR, resolution=0.025))
    leg_x = 0.5  # centre line of the first leg
    floor = [[leg_x, 0.025, 1.5], [1.0, 0.025, 0.3]]      # inside the floor slab (straight and bend)
    wall = [[leg_x - 0.275, 0.3, 1.5]]                     # inside the outer wall
    channel = [[leg_x, 0.25, 1.5], [1.0, 0.25, 0.3]]      # in the channel: leg and bend
    between_legs = [[1.0, 0.25, 1.5]]
    assert (corridor.phi(floor + wall, 0.0) < 0.0).all()
    phi_channel = corridor.phi(channel, 0.0)
    assert (phi_channel > 0.0).all() and corridor.phi(between_legs, 0.0)[0] > 0.0
    np.testing.assert_allclose(phi_channel[0], 0.2, atol=0.0125)  # 0.25 above floor top at 0.05


def test_missing_and_non_mesh_files_raise_scene_error(tmp_path):
    missing = tmp_path / "nope.obj"
    with pytest.raises(SceneError, match="nope.obj"):
        Mesh(missing, resolution=0.1)
    text = tmp_path / "notes.txt"
    text.write_text("not a mesh\n")
    with pytest.raises(SceneError, match="notes.txt") as info:
        Mesh(text, resolution=0.1)
    assert "\n" not in str(info.value)
    points_only = tmp_path / "points.obj"
    points_only.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(SceneError, match="points.obj.*no triangles"):
        Mesh(points_only, resolution=0.1)


# ------------------------------------------------------------------ motion


def test_rotating_box_transform_and_velocity():
    w = np.array([0.0, 0.5 * math.pi, 0.0])  # 90 deg about +y after 1 s
    box = Collider(Box((1.0, 0.0, 0.0), (2.0, 1.0, 1.0)), Motion(angular_velocity=w, pivot=(0.0, 0.0, 0.0)))
    assert box.is_kinematic
    r, tr = box.transform(1.0)
    corner_local = np.array([1.0, 0.5, 0.5])          # the (+x, +y, +z) corner
    np.testing.assert_allclose(r @ corner_local + tr, [0.5, 0.5, -2.0], atol=1e-12)
    np.testing.assert_allclose(r @ [0.0, 0.0, 0.0] + tr, [0.0, 0.0, -1.0], atol=1e-12)  # centre
    np.testing.assert_allclose(box.phi([[0.5, 0.5, -2.0], [0.0, 0.0, -1.0]], 1.0), [0.0, -0.5], atol=1e-12)
    pts = np.array([[0.3, 0.2, -1.5], [2.0, -1.0, 0.5]])
    np.testing.assert_allclose(box.velocity(pts, 1.0), np.cross(w, pts), atol=1e-12)


def test_ramped_rotation_angle_is_the_integral_of_the_rate():
    rate, ramp, start, end = 2.0, 0.5, 0.25, 3.0
    motion = Motion(angular_velocity=(0.0, 0.0, rate), ramp_time=ramp, start_time=start, end_time=end)
    for t in (0.1, 0.4, 0.75, 1.5, 3.0, 5.0):
        step = t / 100000
        midpoints = (np.arange(100000) + 0.5) * step
        integral = step * sum(rate * motion.speed_factor(s) for s in midpoints)
        assert motion.angle(t) == pytest.approx(integral, abs=1e-6)
    assert motion.speed_factor(start + 0.5 * ramp) == pytest.approx(0.5)
    assert motion.speed_factor(end + 1.0) == 0.0
    np.testing.assert_allclose(motion.rotation_at(5.0), motion.rotation_at(end), atol=1e-15)  # frozen


def test_linear_motion_moves_pivot_and_body():
    ball = Collider(Sphere((0.0, 0.0, 0.0), 0.5), Motion(linear_velocity=(1.0, 0.0, 0.0),
                                                          angular_velocity=(0.0, 1.0, 0.0)))
    assert ball.phi([[2.0, 0.0, 0.0]], 2.0)[0] == pytest.approx(-0.5)  # centre travelled 2 m
    # Rotation is about the moving centre: the centre point moves with v only.
    np.testing.assert_allclose(ball.velocity([[2.0, 0.0, 0.0]], 2.0), [[1.0, 0.0, 0.0]], atol=1e-12)


# ------------------------------------------------------------------ collider sets


def test_cell_phi_is_the_min_over_colliders_and_caches_static():
    grid = MacGrid((12, 10, 8), 0.1)
    static = Collider(Sphere((0.3, 0.3, 0.4), 0.25))
    mover = Collider(Box((0.8, 0.5, 0.4), (0.3, 0.3, 0.3)), Motion(linear_velocity=(-0.2, 0.0, 0.0)))
    cset = ColliderSet([static, mover], grid)
    assert len(cset) == 2 and not cset.is_empty and list(cset) == [static, mover]
    centres = grid.cell_centers().reshape(-1, 3)
    for t in (0.0, 1.0):
        expected = np.minimum(static.phi(centres, t), mover.phi(centres, t)).reshape(grid.shape)
        np.testing.assert_allclose(cset.cell_phi(t), expected, atol=1e-12)
    empty = ColliderSet([], grid)
    assert empty.is_empty and (empty.cell_phi(0.0) > 0.0).all()


def test_face_velocities_use_the_rotating_box_inside_it():
    grid = MacGrid((16, 8, 16), 0.125)
    w = np.array([0.0, 1.5, 0.0])
    pivot = np.array([1.0, 0.5, 1.0])
    stirrer = Collider(Box((1.4, 0.5, 1.0), (0.5, 0.6, 0.3)), Motion(angular_velocity=w, pivot=pivot))
    wall = Collider(Box((0.2, 0.5, 1.0), (0.3, 1.0, 2.0)))  # a static solid too
    cset = ColliderSet([wall, stirrer], grid)
    t = 0.4
    phi = cset.cell_phi(t)
    faces = [np.full(s, np.nan) for s in (grid.u_shape, grid.v_shape, grid.w_shape)]
    cset.face_velocities(t, phi, *faces)
    for axis, face in enumerate(faces):
        pos = grid.face_positions(axis)
        inside = stirrer.phi(pos.reshape(-1, 3), t).reshape(face.shape) < -0.05
        assert inside.sum() > 0
        expected = np.cross(w, pos - pivot)[..., axis]
        np.testing.assert_allclose(face[inside], expected[inside], atol=1e-12)
        in_wall = wall.phi(pos.reshape(-1, 3), t).reshape(face.shape) < -0.05
        np.testing.assert_array_equal(face[in_wall], 0.0)
        far = np.ones(face.shape, bool)  # faces with no solid cell on either side stay untouched
        solid = phi < 0.0
        lo = [slice(None)] * 3
        lo[axis] = slice(0, -1)
        hi = [slice(None)] * 3
        hi[axis] = slice(1, None)
        far[tuple(lo)] &= ~solid
        far[tuple(hi)] &= ~solid
        assert np.isnan(face[far]).all() and np.isfinite(face[~far]).all()


def test_push_out_moves_particle_to_surface_and_removes_inward_velocity():
    grid = MacGrid((8, 8, 8), 0.25)
    cset = ColliderSet([Collider(Sphere((1.0, 1.0, 1.0), 0.5))], grid)
    radius = 0.05
    x = np.array([[1.3, 1.0, 1.0], [1.0, 1.7, 1.0], [1.0, 1.0, 1.52]])
    v = np.array([[-2.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.5, 0.0, 1.0]])
    cset.push_out(x, v, radius, 0.0, dim=3)
    np.testing.assert_allclose(x[0], [1.55, 1.0, 1.0], atol=1e-6)       # out along the normal
    np.testing.assert_allclose(v[0], [0.0, 1.0, 0.0], atol=1e-6)        # inward part removed
    np.testing.assert_array_equal(x[1], [1.0, 1.7, 1.0])                # far: untouched
    np.testing.assert_array_equal(v[1], [0.0, -1.0, 0.0])
    np.testing.assert_allclose(x[2], [1.0, 1.0, 1.55], atol=1e-6)
    np.testing.assert_allclose(v[2], [0.5, 0.0, 1.0], atol=1e-12)       # already leaving: kept


def test_push_out_friction_and_moving_solid():
    grid = MacGrid((8, 8, 8), 0.25)
    floor = Collider(Box((1.0, 0.0, 1.0), (4.0, 1.0, 4.0)), Motion(linear_velocity=(0.5, 0.0, 0.0)),
                     friction=0.5)
    cset = ColliderSet([floor], grid)
    x = np.array([[1.0, 0.48, 1.0], [1.0, 0.48, 1.0]])
    v = np.array([[2.5, -1.0, 0.0], [2.5, -1.0, 0.0]])
    cset.push_out(x[:1], v[:1], 0.05, 1.0, dim=3)
    np.testing.assert_allclose(x[0], [1.0, 0.55, 1.0], atol=1e-6)
    # relative tangential speed 2.0 loses friction * |normal speed| = 0.5
    np.testing.assert_allclose(v[0], [0.5 + 1.5, 0.0, 0.0], atol=1e-6)
    cset.push_out(x[1:], v[1:], 0.05, 1.0, dim=3, friction=0.0)  # override: free slip
    np.testing.assert_allclose(v[1], [2.5, 0.0, 0.0], atol=1e-6)


def test_push_out_in_2d_never_changes_z():
    grid = MacGrid((16, 16, 1), 0.1)
    z_mid = grid.mid_plane_z()
    spinner = Collider(Box((0.8, 0.8, 0.0), (0.6, 0.2, 1.0), rotation_deg=(30.0, 20.0, 10.0)),
                       Motion(angular_velocity=(1.0, 2.0, 3.0), linear_velocity=(0.0, 0.0, 0.7)))
    cset = ColliderSet([spinner, Collider(Sphere((0.3, 0.3, z_mid), 0.2))], grid)
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(0.0, 1.6, (500, 2)), np.full(500, z_mid)])
    v = rng.normal(size=(500, 3))
    z_before, vz_before = x[:, 2].copy(), v[:, 2].copy()
    inside_before = (cset.phi(x, 0.5) < 0.02).sum()
    cset.push_out(x, v, 0.02, 0.5, dim=2)
    assert inside_before > 20
    np.testing.assert_array_equal(x[:, 2], z_before)
    np.testing.assert_array_equal(v[:, 2], vz_before)
    assert (cset.phi(x, 0.5) > 0.02 - 1e-6).all()
