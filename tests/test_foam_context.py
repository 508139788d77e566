"""The foam pass's view of a shot, built from a real water cache's manifest alone."""

import json
import math

import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.world.camera import select_camera
from foamfx.core.errors import CacheError, NumericalError
from foamfx.foam.context import context_from_water
from foamfx.scene.foam import FoamSection
from foamfx.foam.water import WaterFrame
from foamfx.solver.simulate import simulate
from helpers import SCENES, write_old_layout


@pytest.fixture(scope="module")
def tornado_water(tmp_path_factory):
    """A 4-frame tiny dam break with a tornado field and a sphere collider added."""
    out = tmp_path_factory.mktemp("ctx")
    scene = out / "scene.toml"
    text = (SCENES / "dam_break.toml").read_text()
    text = text.replace("[[cameras]]", """[[forces]]
type = "tornado"
center = [0.5, 0.0, 0.5]
radius = 0.2
tangential = 2.0

[[forces]]
type = "uniform"
acceleration = [0.5, 0.0, 0.0]

[[colliders]]
solid = { shape = "sphere", center = [0.75, 0.2, 0.5], radius = 0.1 }

[[cameras]]""", 1)
    scene.write_text(text)
    simulate(scene, out, preset="tiny", frames=(1, 4), quiet=True)
    return cache_io.open(out)


def test_context_matches_the_scene_the_water_was_simulated_with(tornado_water):
    params = FoamSection(nodes=[200, 150], spacing=2.0)
    ctx = context_from_water(tornado_water, params, select_camera(tornado_water.manifest))
    assert (ctx.width, ctx.height) == (400, 300)
    assert ctx.camera.name == "main"
    np.testing.assert_allclose(ctx.gravity, [0.5, -9.81, 0.0])  # uniform fields add to gravity
    np.testing.assert_allclose(ctx.lower, [0, 0, 0])
    np.testing.assert_allclose(ctx.upper, [1, 1, 1])
    assert ctx.dx == pytest.approx(1 / 16) and ctx.dim == 3
    assert math.isclose(ctx.frame_dt, 1 / 30)
    m = tornado_water.manifest
    assert ctx.particle_radius == m["particle_radius"] and ctx.particle_mass == m["particle_mass"]
    # foam particles carry the water particle's moment of inertia (Eq. 13), unless k is given
    from foamfx.foam.motion import foam_inertia

    assert ctx.particle_inertia == m["particle_inertia"] > 0.0
    assert foam_inertia(ctx) == ctx.particle_inertia
    paper = context_from_water(tornado_water, FoamSection(motion={"inertia_factor": 0.05}), ctx.camera)
    assert foam_inertia(paper) == pytest.approx(0.05 * ctx.particle_mass)
    # the solids layer answers for the sphere: inside negative, outside positive
    phi = ctx.colliders.phi(np.array([[0.75, 0.2, 0.5], [0.2, 0.8, 0.2]]), 0.0)
    assert phi[0] == pytest.approx(-0.1, abs=0.02) and phi[1] > 0.3


def test_water_frame_reads_float64_by_id(tornado_water):
    frame = tornado_water[tornado_water.frames[-1]]
    water = WaterFrame.from_cache_frame(frame)
    assert water.x.dtype == np.float64 and water.x.shape == (len(water), 3)
    np.testing.assert_array_equal(water.id, frame["id"])
    np.testing.assert_array_equal(water.v.astype(np.float32), frame["velocity"])
    assert water.time == pytest.approx(3 / 30)


def test_a_manifest_without_a_domain_is_one_clear_error(tornado_water, tmp_path):
    bad = tmp_path / "water"
    bad.mkdir()
    m = dict(tornado_water.manifest)
    del m["domain"]
    (bad / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CacheError, match=r"manifest.json: domain/dx"):
        context_from_water(cache_io.open(bad), FoamSection(), select_camera(tornado_water.manifest))
    m = dict(tornado_water.manifest)
    m["parameters"] = {**m["parameters"], "solver": {"cfl": "fast"}}
    (bad / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CacheError, match=r"parameters\.solver\.cfl"):
        context_from_water(cache_io.open(bad), FoamSection(), select_camera(tornado_water.manifest))


def test_nan_in_the_water_cache_stops_at_the_stage_boundary(tmp_path):
    from conftest import write_synthetic_cache

    write_synthetic_cache(tmp_path / "water", "water", frames=(1,))
    write_old_layout(tmp_path / "water")  # a frame of .npy members, rewritten by hand below
    path = tmp_path / "water" / "frame_000001.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["velocity"][3, 1] = np.nan
    np.savez(path, **arrays)
    with pytest.raises(NumericalError, match=r"frame_000001.npz: velocity: NaN"):
        WaterFrame.from_cache_frame(cache_io.open(tmp_path / "water")[1])


def test_old_caches_wave_type_settings_read_as_the_fast_surface_type():
    # caches written before the rename hold wave_speed / wave_decay in their manifests; code 2 is kept
    from foamfx.io.cache import FOAM_TYPES
    from foamfx.scene.foam import FoamSection

    old = FoamSection.model_validate({"motion": {"wave_speed": 2.5}, "dissolution": {"wave_decay": 0.7}})
    assert old.motion.fast_speed == 2.5 and old.dissolution.fast_surface_decay == 0.7
    assert FOAM_TYPES["fast_surface"] == 2 and "wave" not in FOAM_TYPES
