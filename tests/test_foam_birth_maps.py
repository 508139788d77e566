"""Projection maps (Eqs. 1-5, 7-8) and the curvature flow (Eq. 9) against analytic answers."""

import numba
import numpy as np
import pytest

from foamfx.world.camera import Camera
from foamfx.foam import projection
from foamfx.foam.birth import Birth
from foamfx.foam.context import FoamContext
from foamfx.foam.curvature import curvature_flow, flow_schedule
from foamfx.scene.foam import FoamSection
from foamfx.foam.water import WaterFrame
from foamfx.foam.projection import ProjectiveSpace, depth_maps
from foamfx.foam.regions import unproject

from helpers import needs_threads

CAM = Camera("c", (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, near=0.05, far=50.0)
SPACE = ProjectiveSpace.from_camera(CAM, (200, 150), 2.0)


def node_rays(space):
    """(ny, nx, 3) world directions through every node, scaled so the view-axis component is 1."""
    sx, sy = space.node_slopes()
    view = CAM.view_matrix()
    eye_dirs = np.stack(np.broadcast_arrays(sx[None, :], sy[:, None], -1.0), -1)
    return eye_dirs @ view[:3, :3]  # rows of the view rotation: eye -> world is its transpose


def ball(centre, radius, r, seed=0):
    """Particles of radius r filling a ball: a jittered lattice of spacing 2r inside radius - r."""
    rng = np.random.default_rng(seed)
    axis = np.arange(-radius, radius + 1e-9, 2.0 * r)
    x = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    x += (rng.random(x.shape) - 0.5) * 0.2 * r
    return x[np.linalg.norm(x, axis=1) <= radius - r] + centre


def test_projection_round_trip_across_the_frustum():
    rng = np.random.default_rng(1)
    space = ProjectiveSpace.from_camera(CAM, (400, 300), 2.0)
    ndc = rng.uniform(-1.0, 1.0, (2000, 2))
    dist = np.geomspace(0.06, 45.0, 2000)
    eye = np.stack([ndc[:, 0] * dist / space.focal_x, ndc[:, 1] * dist / space.focal_y, -dist, np.ones(2000)], -1)
    world = (eye @ np.linalg.inv(CAM.view_matrix()).T)[:, :3]
    proj = projection.project(space, world, 0.01)
    assert np.all(proj[:, 3] > 0)  # all inside the picture
    back = unproject(space.Q, space.width, space.height, proj[:, 0], proj[:, 1], proj[:, 2])
    err = np.linalg.norm(back - world, axis=1) / dist
    assert err.max() < 1e-5
    assert np.allclose(space.distance(proj[:, 2]), dist, rtol=1e-9)


def splat_extent(r, normal, rays):
    """Depth extent, along each node's ray, of Eq. (3)-(5)'s splats on a surface of ``normal``.

    A splat is a disc 2r wide on screen (Eq. 3 with W: the projected diameter)
    and r deep in the depth w. Moving one metre across the screen along a node's
    ray ``q = (s_x, s_y, -1)`` (eye space, w-scaled) over a surface of normal n
    changes w by up to ``k = |n_xy| / |n . q|``, so the nearest splat front lies
    up to ``r sqrt(1 + 4 k^2)`` before the surface: one particle radius where the
    surface faces the camera (k = 0). CAM's eye axes are the world axes.
    """
    k = np.linalg.norm(normal[..., :2], axis=-1) / np.abs((normal * rays).sum(-1))
    return r * np.sqrt(1.0 + 4.0 * k * k)


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.3, 0.2, 1.0)])
def test_depth_map_of_a_particle_plane_is_within_the_splat_of_the_plane(normal):
    r = 0.01
    normal = np.asarray(normal) / np.linalg.norm(normal)
    e1 = np.cross(normal, [0.0, 1.0, 0.0]); e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    u, v = np.meshgrid(np.arange(-0.8, 0.8, 0.5 * r), np.arange(-0.6, 0.6, 0.5 * r))
    x = u.reshape(-1, 1) * e1 + v.reshape(-1, 1) * e2
    maps = depth_maps(SPACE, x, np.zeros(len(x)), r)
    rays = node_rays(SPACE)
    eye = np.asarray(CAM.position)
    analytic = -(eye @ normal) / (rays @ normal)  # distance where the ray meets the plane
    hit = eye + analytic[..., None] * rays
    inner = maps.water & (np.abs(hit @ e1) < 0.7) & (np.abs(hit @ e2) < 0.5)
    assert inner.sum() > 2000
    err = SPACE.distance(maps.Z[inner]) - analytic[inner]
    # the map is the particles' front: never behind the plane, never more than a splat before it
    assert err.max() <= 1e-9
    assert np.all(err >= -splat_extent(r, normal, rays[inner]) - 1e-9)
    if normal[2] == 1.0:
        assert err.min() >= -r - 1e-9  # facing the camera: within one particle radius


def test_depth_map_of_a_particle_sphere_is_within_one_radius_where_it_faces_the_camera():
    r, R, centre = 0.01, 0.2, np.array([0.1, -0.05, 0.0])
    rng = np.random.default_rng(3)
    n = 200000  # a dense shell: particle centres within 3 r inside R - r, so their union is the ball R
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = centre + u * (R - r - 3.0 * r * rng.random((n, 1)))
    space = ProjectiveSpace.from_camera(CAM, (400, 300), 2.0)
    maps = depth_maps(space, x, np.zeros(n), r)
    rays = node_rays(space)
    eye = np.asarray(CAM.position)
    oc = eye - centre
    a, b, c = (rays * rays).sum(-1), 2.0 * (rays @ oc), oc @ oc - R * R
    t = (-b - np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    closest = np.linalg.norm(eye + (-b / (2.0 * a))[..., None] * rays - centre, axis=-1)
    inner = closest < 0.7 * R  # off the silhouette
    assert inner.sum() > 500 and maps.water[inner].all()
    hit = eye + t[..., None] * rays
    err = space.distance(maps.Z[inner]) - t[inner]
    assert err.max() <= 0.5 * r  # behind the sphere only in the gaps between the outermost particles
    assert np.all(err >= -splat_extent(r, (hit[inner] - centre) / R, rays[inner]) - 1e-9)
    facing = inner & (closest < 0.2 * R)
    assert facing.sum() > 50
    assert np.abs(space.distance(maps.Z[facing]) - t[facing]).max() <= r


def test_depth_buffer_keeps_the_nearest_particle_and_its_d():
    rng = np.random.default_rng(4)
    space = ProjectiveSpace.from_camera(CAM, (40, 30), 2.0)
    x = rng.uniform([-0.8, -0.6, -0.3], [0.8, 0.6, 0.3], (3000, 3))
    d = rng.uniform(0.0, 10.0, 3000)
    r = 0.06
    maps = depth_maps(space, x, d, r)
    # brute force: every node against every particle, Eqs. (4)-(5)
    proj = projection.project(space, x, r)
    r_z = r * np.linalg.norm(space.P[2, :3])
    px, py = space.node_pixels(np.arange(space.nx), np.arange(space.ny))
    rho2 = (px[None, :, None] - proj[None, None, :, 0]) ** 2 + (py[:, None, None] - proj[None, None, :, 1]) ** 2
    s = 1.0 - rho2 / proj[None, None, :, 3] ** 2
    cand = np.where(s >= 0.0, proj[None, None, :, 2] - r_z * np.sqrt(np.maximum(s, 0.0)), np.inf)
    best = np.argmin(cand, axis=2)
    has = np.isfinite(cand.min(axis=2))
    assert has.sum() > 0.3 * has.size
    np.testing.assert_array_equal(maps.water, has)
    np.testing.assert_array_equal(maps.nearest[has], best[has])
    np.testing.assert_array_equal(maps.D[has], d[best[has]])
    assert np.all(maps.D[~has] == 0.0) and np.all(np.isinf(maps.Z[~has]))


@needs_threads
def test_depth_maps_do_not_depend_on_the_thread_count():
    x = ball(np.zeros(3), 0.3, 0.006, seed=2)
    d = np.arange(len(x), dtype=np.float64)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = depth_maps(SPACE, x, d, 0.006)
        numba.set_num_threads(2)
        two = depth_maps(SPACE, x, d, 0.006)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one.Z, two.Z)
    np.testing.assert_array_equal(one.nearest, two.nearest)


def interior(dist):
    """Nodes whose 3 x 3 neighbourhood is all surface (the edge nodes see one-sided derivatives)."""
    ok = np.isfinite(dist)
    inner = ok.copy()
    inner[1:-1, 1:-1] &= ok[:-2, 1:-1] & ok[2:, 1:-1] & ok[1:-1, :-2] & ok[1:-1, 2:] & ok[:-2, :-2] & ok[2:, 2:]
    inner[[0, -1], :] = inner[:, [0, -1]] = False
    return inner


def analytic_sphere_distance(space, centre, R):
    rays = node_rays(space)
    oc = np.asarray(CAM.position) - centre
    a, b, c = (rays * rays).sum(-1), 2.0 * (rays @ oc), oc @ oc - R * R
    disc = b * b - 4.0 * a * c
    return np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a), np.inf)


def test_curvature_of_planes_is_zero_and_of_a_sphere_is_one_over_r():
    space = ProjectiveSpace.from_camera(CAM, (400, 300), 2.0)
    rays = node_rays(space)
    eye = np.asarray(CAM.position)
    for normal in ([0.3, 0.8, 0.5], [0.0, 0.0, 1.0], [-0.6, 0.1, 0.4]):
        normal = np.asarray(normal) / np.linalg.norm(normal)
        plane = (np.array([0.0, 0.0, -0.5]) - eye) @ normal / (rays @ normal)
        plane = np.where((plane > 0) & (plane < 10.0), plane, np.inf)  # up to 10 m: not the horizon
        _, F = curvature_flow(plane, space, 0, 0.4, 1.0)
        grazing = np.abs(rays @ normal) / np.linalg.norm(rays, axis=-1) < 0.25  # seen at > 75 degrees
        inside = interior(plane) & ~grazing
        assert inside.sum() > 10000
        assert np.abs(F[inside]).max() < 1e-3  # 1/m: flat (a splash crest is ~10 1/m)
    for centre, R in (((0.0, 0.0, 0.0), 0.3), ((0.5, 0.3, -0.2), 0.1)):
        dist = analytic_sphere_distance(space, np.asarray(centre), R)
        _, F = curvature_flow(dist, space, 0, 0.4, 1.0)
        j, i = np.unravel_index(np.argmin(dist), dist.shape)
        assert F[j, i] == pytest.approx(1.0 / R, rel=0.01)  # convex toward the camera: positive
        # and everywhere off the silhouette, where the map is sloped both ways (mixed terms F, M != 0)
        rays = node_rays(space)
        rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        offset = np.asarray(centre) - np.asarray(CAM.position)
        closest = np.linalg.norm(np.cross(rays, offset), axis=-1)
        ring = interior(dist) & (closest > 0.3 * R) & (closest < 0.8 * R)
        assert ring.sum() > 200
        np.testing.assert_allclose(F[ring], 1.0 / R, rtol=0.05)


def _usable_interior(dist, jump):
    """Nodes whose 8 neighbours are all surface within ``jump`` of the node (the curvature's stencil)."""
    ok = np.zeros(dist.shape, dtype=bool)
    c = dist[1:-1, 1:-1]
    inner = np.isfinite(c)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            n = dist[1 + dj:dist.shape[0] - 1 + dj, 1 + di:dist.shape[1] - 1 + di]
            inner &= np.isfinite(n) & (np.abs(n - c) <= jump)
    ok[1:-1, 1:-1] = inner
    return ok


def test_curvature_holds_up_to_the_image_edge_and_on_both_sides_of_a_depth_jump():
    # a sphere of R = 2 m that every node sees (F = 1/R) with a tilted plane 1.5 m behind it showing
    # through a rectangle of the picture (F = 0): every node whose stencil lies on one surface, the
    # first and last rows and columns and the rows and columns on both sides of the jump included
    space = ProjectiveSpace.from_camera(CAM, (160, 120), 2.0)
    R = 2.0
    dist = analytic_sphere_distance(space, np.zeros(3), R)
    rays = node_rays(space)
    forward = rays[60, 80] / np.linalg.norm(rays[60, 80])
    normal = forward + np.array([0.3, -0.2, 0.0])
    wall = (2.5 * forward) @ normal / (rays @ normal)
    hole = (slice(40, 90), slice(50, 120))
    dist[hole] = wall[hole]
    jump = 0.2
    assert np.isfinite(dist).all()
    _, F = curvature_flow(dist, space, 0, 0.4, jump)
    inside = _usable_interior(dist, jump)
    sphere = {"edge rows": ([1, 2, -3, -2], slice(1, -1)), "edge columns": (slice(1, -1), [1, 2, -3, -2]),
              "above and below the hole": ([37, 38, 91, 92], slice(50, 120)),
              "left and right of the hole": (slice(40, 90), [47, 48, 121, 122])}
    for where, (rows, cols) in sphere.items():
        assert inside[rows, cols].all(), where
        np.testing.assert_allclose(F[rows, cols], 1.0 / R, rtol=0.05, err_msg=where)
    for rows, cols in (([41, 42, 87, 88], slice(51, 119)), (slice(41, 89), [51, 52, 117, 118])):
        assert inside[rows, cols].all()
        assert np.abs(F[rows, cols]).max() < 1e-3  # the wall, next to the jump


def test_curvature_flow_on_a_particle_sphere_recovers_its_mean_curvature():
    # 200 k particles of radius 4 mm fill a ball of 0.3 m, seen at the centre of 400 x 300 nodes
    r, R = 0.004, 0.3
    x = ball(np.zeros(3), R, r)
    space = ProjectiveSpace.from_camera(CAM, (400, 300), 2.0)
    maps = depth_maps(space, x, np.zeros(len(x)), r)
    dist = space.distance(maps.Z)
    _, raw = curvature_flow(dist, space, 0, 0.4, 5 * r)  # the raw map: particle bumps, not a sphere
    _, F = curvature_flow(dist, space, 40, 0.4, 5 * r)  # the defaults of [foam.birth]
    patch = (slice(140, 161), slice(190, 211))  # 21 x 21 nodes (~3 cm) about the pole
    assert maps.water[patch].all()
    assert F[patch].mean() == pytest.approx(1.0 / R, rel=0.10)
    assert abs(raw[patch].mean() * R - 1.0) > 0.2
    # the flow removes the particle-scale bumps: the spread of F near the centre shrinks a lot
    assert F[patch].std() < 0.2 * raw[patch].std()


def test_curvature_flow_keeps_depth_steps_and_background():
    space = ProjectiveSpace.from_camera(CAM, (100, 80), 2.0)
    dist = np.full((80, 100), 2.5)
    dist[:, 50:] = 3.0  # a 0.5 m step: another surface behind
    dist[:10] = np.inf  # background strip
    smoothed, F = curvature_flow(dist, space, 30, 0.4, 0.05)
    finite = np.isfinite(dist)
    # fronto-parallel planes are planes in eye space: they stay where they are, steps stay sharp
    np.testing.assert_allclose(smoothed[finite], dist[finite], atol=1e-12)
    assert np.all(np.isinf(smoothed[~finite])) and np.all(F[~finite] == 0.0)
    assert np.abs(F[finite]).max() < 1e-9


def test_flow_schedule_smooths_over_the_length_it_is_given():
    for length, tau_max in ((4.0, 0.4), (2.0, 0.4), (8.0, 0.4), (3.3, 0.5), (0.5, 0.4)):
        n, tau = flow_schedule(length, tau_max)
        assert n * tau == pytest.approx(length ** 2, rel=1e-12)  # variance n tau = length^2 nodes^2
        assert 0.0 < tau <= tau_max and (n - 1) * tau_max < length ** 2
    assert flow_schedule(0.0, 0.4) == (0, 0.4)


def ball_curvature_spread(nodes, spacing, x, r, R):
    """(mean, std) of F R over the nodes whose rays pass within 0.6 R of a ball's centre, via Birth.maps."""
    params = FoamSection.model_validate({"nodes": list(nodes), "spacing": spacing})
    ctx = FoamContext(params=params, camera=CAM, width=int(nodes[0] * spacing), height=int(nodes[1] * spacing),
                      fps=30.0, dx=4.0 * r, particle_radius=r, particle_mass=1.0,
                      gravity=np.array([0.0, -9.81, 0.0]), lower=-np.ones(3), upper=np.ones(3))
    n = len(x)
    water = WaterFrame(frame=1, time=0.0, id=np.arange(n, dtype=np.int64), x=x, v=np.zeros((n, 3)),
                       omega=np.zeros((n, 3)), acceleration=np.zeros(n))
    maps = Birth(ctx).maps(water, ctx)
    rays = node_rays(maps.space)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    closest = np.linalg.norm(np.cross(rays, np.asarray(CAM.position)), axis=-1)
    f = maps.F[closest < 0.6 * R] * R
    return f.mean(), f.std()


def test_curvature_flow_smooths_over_the_same_part_of_the_picture_at_any_node_count():
    # one 800 x 600 picture of a particle ball, sampled by 200 x 150 nodes 4 px apart and by
    # 400 x 300 nodes 2 px apart: the flow irons out the same particle bumps, so F's mean and its
    # spread over the ball agree. A flow of a fixed step count (4 nodes at either count) smooths
    # twice the picture length at 200 x 150 and leaves it 8x smoother there.
    r, R = 0.006, 0.3
    x = ball(np.zeros(3), R, r)
    coarse = ball_curvature_spread((200, 150), 4.0, x, r, R)
    fine = ball_curvature_spread((400, 300), 2.0, x, r, R)
    for mean, _ in (coarse, fine):
        assert mean == pytest.approx(1.0, rel=0.1)
    assert 0.7 < coarse[1] / fine[1] < 1.4


def test_old_caches_step_count_reads_as_the_smoothing_it_gave_on_300_rows():
    old = FoamSection.model_validate({"birth": {"curvature_iterations": 40, "curvature_step": 0.4}}).birth
    assert old.curvature_smoothing == pytest.approx(4.0 / 300.0, rel=1e-12)
    assert FoamSection.model_validate({"birth": {"curvature_iterations": 10}}).birth.curvature_smoothing == \
        pytest.approx(2.0 / 300.0, rel=1e-12)


def test_a_tilted_camera_projects_round_trip_and_splats_the_projected_diameter():
    # a camera looking down at an angle: x and y of the image depend on world z (not so for CAM)
    cam = Camera("t", (1.2, 1.5, 2.0), (0.1, -0.2, 0.0), (0.0, 1.0, 0.0), 50.0, near=0.05, far=50.0)
    space = ProjectiveSpace.from_camera(cam, (300, 200), 2.0)
    assert abs(space.P[0, 2]) > 0.1 and abs(space.P[1, 2]) > 0.1  # x and y both see depth
    rng = np.random.default_rng(5)
    world = rng.uniform(-0.5, 0.5, (3000, 3))
    radius = 0.01
    proj = projection.project(space, world, radius)
    inside = proj[:, 3] > 0
    assert inside.sum() > 2500
    back = unproject(space.Q, space.width, space.height, proj[inside, 0], proj[inside, 1], proj[inside, 2])
    np.testing.assert_allclose(back, world[inside], atol=1e-9)
    # Eq. (3): r_p = r W |P_1,1:3| / w, and |P_1,1:3| is the projection's focal_x for any orientation
    w = world[inside] @ space.P[3, :3] + space.P[3, 3]
    np.testing.assert_allclose(proj[inside, 3], radius * space.width * space.focal_x / w, rtol=1e-12)
