"""Emission (docs/methods.md §1.2): Weber clamp, stochastic rounding, sampling, and the births of known sheets."""

import time

import numpy as np
import pytest

from foamfx.io.cache import BIRTH_CRITERIA, FOAM_TYPES
from foamfx.world.camera import Camera
from foamfx.foam import emission
from foamfx.foam.birth import Birth
from foamfx.foam.context import FoamContext
from foamfx.scene.foam import FoamSection
from foamfx.foam.water import WaterFrame
from foamfx.kernels import hashgrid

CAM = Camera("c", (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, near=0.05, far=50.0)


def context(radius=0.005, fps=24.0, **birth):
    params = FoamSection.model_validate({"nodes": [200, 150], "birth": birth})
    return FoamContext(params=params, camera=CAM, width=400, height=300, fps=fps, dx=4.0 * radius,
                       particle_radius=radius, particle_mass=1.0, gravity=np.array([0.0, -9.81, 0.0]),
                       lower=-np.ones(3), upper=np.ones(3))


def sheet(half_w, half_h, spacing, speed=2.0, d=8.0, z=0.0):
    """A water sheet facing the camera: particles on a square lattice at depth z, moving along +x."""
    u, v = np.meshgrid(np.arange(-half_w, half_w + 1e-9, spacing), np.arange(-half_h, half_h + 1e-9, spacing))
    x = np.stack([u.reshape(-1), v.reshape(-1), np.full(u.size, z)], -1)
    n = len(x)
    vel = np.tile([speed, 0.0, 0.0], (n, 1))
    return WaterFrame(frame=5, time=0.2, id=np.arange(n, dtype=np.int64) + 100, x=x, v=vel,
                      omega=np.tile([0.0, 0.0, 3.0], (n, 1)), acceleration=np.full(n, d))


def test_weber_clamp_and_number():
    assert emission.weber_number(1.0, 1000.0, 0.01, 0.0728) == pytest.approx(137.3626, rel=1e-6)
    phi = emission.clamp_potential([0.0, 12.0, 306.0, 600.0, 5000.0], 12.0, 600.0)
    np.testing.assert_allclose(phi, [0.0, 0.0, 0.5, 1.0, 1.0])


def test_stochastic_rounding_keeps_the_expected_count():
    rng = np.random.default_rng(0)
    expected = np.full(200000, 0.3)
    counts = emission.stochastic_round(expected, rng)
    assert set(np.unique(counts)) == {0, 1}
    # binomial: mean 0.3, sd of the mean 0.001
    assert 0.295 < counts.mean() < 0.305
    assert np.all(emission.stochastic_round(np.array([2.0, 5.0]), rng) == [2, 5])


def test_samples_are_uniform_inside_the_3d_triangle():
    tri = np.array([[[0.0, 0.0, 1.0], [2.0, 0.0, 1.5], [0.0, 1.0, 0.5]]])
    which, bary = emission.sample_triangles(tri, np.array([40000]), np.random.default_rng(1))
    assert np.all(which == 0) and np.all(bary >= 0.0) and np.allclose(bary.sum(1), 1.0)
    pts = emission.interpolate(bary, which, tri)
    np.testing.assert_allclose(pts.mean(axis=0), tri[0].mean(axis=0), atol=0.01)
    # uniform: the sub-triangle at vertex 0 spanned by the edge midpoints holds a quarter of the points
    assert 0.24 < np.mean(bary[:, 0] > 0.5) < 0.26


@pytest.mark.parametrize("fps", [30.0, 60.0])
def test_a_fast_sheet_births_rate_times_area_times_dt_of_surface_foam(fps):
    rate = 2.0e5 * fps / 24.0  # ~3700 births a frame at either fps: a 1.7 % sd
    ctx = context(fps=fps, rate=rate)
    water = sheet(0.4, 0.3, 0.005)
    born, stats = Birth(ctx).emit(water, ctx, np.random.default_rng(3), 1000, 5)
    # We at 2 m/s and L = 1 cm: 549 -> Phi = (549 - 12) / (600 - 12)
    phi = (emission.weber_number(4.0, 1000.0, 0.01, 0.0728) - 12.0) / 588.0
    area = 0.8 * 0.6  # m^2; the sheet faces the camera
    expected = rate * phi * area / fps  # per frame: rate * Phi * A * dt
    assert abs(len(born) - expected) < 0.03 * expected  # edges: the splats widen the sheet by ~r
    assert stats["born"] == len(born) and stats["C_nodes"] > 0.9 * stats["water_nodes"]
    np.testing.assert_array_equal(born.id, np.arange(1000, 1000 + len(born)))
    assert np.all(born.birth_frame == 5)
    assert np.all(born.birth_criterion == BIRTH_CRITERIA["acceleration"])  # a flat sheet: f = 0 < beta
    assert np.all(born.foam_type == FOAM_TYPES["fast_surface"])  # its motion type: 2 m/s >= fast_speed
    # on the sheet (its particles' fronts, within one radius toward the camera), moving with it
    assert np.all((born.x[:, 2] >= -1e-9) & (born.x[:, 2] <= 0.005 + 1e-9))
    assert np.all(np.abs(born.x[:, 0]) < 0.4 + 0.011) and np.all(np.abs(born.x[:, 1]) < 0.3 + 0.011)
    np.testing.assert_allclose(born.v, np.tile([2.0, 0.0, 0.0], (len(born), 1)))
    np.testing.assert_allclose(born.omega[:, 2], 3.0)
    # lifespan = min + Phi U (max - min), U in [0, 1)
    lo, hi = ctx.params.dissolution.lifespan_min, ctx.params.dissolution.lifespan_max
    assert born.lifespan.min() >= lo and born.lifespan.max() <= lo + phi * (hi - lo)
    assert np.all(born.age == 0.0) and np.all(born.opacity == 0.0)


def test_slow_or_unaccelerated_water_births_nothing():
    ctx = context()
    for water in (sheet(0.4, 0.3, 0.005, speed=0.2), sheet(0.4, 0.3, 0.005, d=1.0)):
        born, stats = Birth(ctx).emit(water, ctx, np.random.default_rng(0), 0, 5)
        assert len(born) == 0
    assert stats["C_nodes"] == 0  # d = 1 < gamma


def test_the_mask_scales_emission_per_pixel():
    ctx = context(rate=2.0e5)
    water = sheet(0.4, 0.3, 0.005)
    mask = np.ones((150, 200))
    mask[:, :100] = 0.0  # the left half of the picture (x < 0 for this camera) is black
    free, _ = Birth(ctx).emit(water, ctx, np.random.default_rng(3), 0, 5)
    masked, _ = Birth(ctx, mask=mask).emit(water, ctx, np.random.default_rng(3), 0, 5)
    assert np.all(masked.x[:, 0] > -0.01)
    assert abs(len(masked) - 0.5 * len(free)) < 0.05 * len(free)


def test_a_convex_cap_births_wave_foam():
    # a ball of radius 0.3 m (f = 3.3 1/m) with beta = 1.5 1/m: its front is the wave region C*
    rng = np.random.default_rng(2)
    n = 120000
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = u * (0.3 - 0.005 - 0.01 * rng.random((n, 1)))
    water = WaterFrame(frame=3, time=0.1, id=np.arange(n, dtype=np.int64), x=x, v=np.tile([0.0, 3.0, 0.0], (n, 1)),
                       omega=np.zeros((n, 3)), acceleration=np.full(n, 20.0))
    ctx = context(beta=1.5, rate=1e5)
    born, stats = Birth(ctx).emit(water, ctx, rng, 0, 3)
    assert stats["C_star_nodes"] > 0.8 * stats["C_nodes"]
    wave = born.birth_criterion == BIRTH_CRITERIA["wave"]
    assert wave.mean() > 0.8
    # the motion type is the motion stage's for foam on the surface: 3 m/s water is fast surface
    assert np.all(born.foam_type == FOAM_TYPES["fast_surface"])
    assert np.all(np.abs(np.linalg.norm(born.x, axis=1) - 0.3) < 0.01)  # on the ball's visible surface
    assert np.all(born.x[:, 2] > 0.0)  # the half that faces the camera


def test_births_lie_near_water_where_one_sheet_hides_part_of_another():
    # a sheet 0.6 m in front of another, their edges overlapping on screen: the marching-squares
    # cells along the near sheet's silhouette join nodes 0.6 m apart in depth. Foam there would be
    # born in the air between the sheets; the triangles across that depth jump birth nothing
    near = sheet(0.3, 0.3, 0.005, z=0.3)
    far = sheet(0.4, 0.3, 0.005, z=-0.3)
    far.x[:, 0] += 0.35
    x = np.concatenate([near.x, far.x])
    n = len(x)
    water = WaterFrame(frame=5, time=0.2, id=np.arange(n, dtype=np.int64), x=x, v=np.tile([2.0, 0.0, 0.0], (n, 1)),
                       omega=np.zeros((n, 3)), acceleration=np.full(n, 8.0))
    ctx = context(rate=1e5)
    born, _ = Birth(ctx).emit(water, ctx, np.random.default_rng(4), 0, 5)
    assert len(born) > 1000
    h = ctx.dx  # the foam-water kernel radius (support 1)
    grid = hashgrid.build(x, h)
    near_water = hashgrid.count_neighbours(grid, born.x, h) > 0
    assert near_water.all(), f"{(~near_water).sum()} of {len(born)} births have no water within h"
    # both sheets birth foam: the near one in front, the far one where it is seen
    assert (born.x[:, 2] > 0.25).sum() > 100 and (born.x[:, 2] < -0.25).sum() > 100


def test_the_birth_stage_timings_are_durations_within_the_call():
    ctx = context(rate=2.0e5)
    water = sheet(0.4, 0.3, 0.005)
    Birth(ctx).emit(water, ctx, np.random.default_rng(0), 0, 5)  # compiled
    t0 = time.perf_counter()
    _, stats = Birth(ctx).emit(water, ctx, np.random.default_rng(3), 0, 5)
    wall = time.perf_counter() - t0
    seconds = stats["seconds"]
    assert set(seconds) == {"depth", "merge", "gather", "curvature", "triangulate", "emission"}
    assert all(0.0 <= s <= wall for s in seconds.values()), (seconds, wall)
    assert sum(seconds.values()) <= wall
