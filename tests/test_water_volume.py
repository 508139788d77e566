"""The water keeps its volume: both measures see gain and loss, and the dam break holds 1 % for 10 s."""

import numpy as np
import pytest

from helpers import SCENES, scene_with
from volume_measures import block_volume, pool_depth, surface_crossings, levelset, surface_offset

from foamfx.core.grid import FLUID
from foamfx.solver.flip import FlipSolver

VOLUME = 0.25  # m^3: the dam break's 0.5 x 0.5 x 1 m column, settling 0.25 m deep over the 1 m^2 floor


def pool(resolution, depth=0.25, **solver):
    scene = scene_with(SCENES / "dam_break.toml", None, domain={"resolution": resolution},
                       angular={"enabled": False}, solver=solver,
                       fluids=[{"volume": {"shape": "box", "center": [0.5, depth / 2, 0.5],
                                           "size": [1.0, depth, 1.0]}}])
    solver = FlipSolver(scene)
    solver.initialize()
    return solver


def dam_break(resolution, frames):
    scene = scene_with(SCENES / "dam_break.toml", None, domain={"resolution": resolution},
                       scene={"frames": [1, frames + 1]}, angular={"enabled": False})
    solver = FlipSolver(scene)
    solver.initialize()
    return solver


def test_measures_read_loss_and_gain():
    """Squeeze a seeded pool below its depth or stretch it above: both measures follow, both ways."""
    solver = pool(32)
    offset = 0.526 * solver.grid.dx  # the level set's reach past the water (measured below)
    assert block_volume(solver) == pytest.approx(VOLUME, rel=1e-12)
    assert pool_depth(solver, offset) == pytest.approx(0.25, rel=2e-3)
    for factor in (0.97, 1.03, 0.9, 1.1):
        squeezed = pool(32)
        squeezed.particles.x[:, 1] *= factor
        # a strained lattice changes the top layer's ball union a little: within 0.06 dx measured
        assert pool_depth(squeezed, offset) == pytest.approx(0.25 * factor, abs=0.07 * solver.grid.dx)
        # blocks see whole layers of particles cross their boundaries: 3 % of this lattice pool is
        # 0.2 of a particle layer (read as -0.4 % and 0), 10 % reads -6 % and +6 %
        if abs(factor - 1.0) > 0.05:
            change = block_volume(squeezed) / VOLUME - 1.0
            assert np.sign(change) == np.sign(factor - 1.0) and abs(change) > 0.5 * abs(factor - 1.0)


@pytest.mark.parametrize("factor", [1.0, 0.97, 1.03])
def test_density_deviation_reads_the_squeeze_and_nothing_at_walls_or_surface(factor):
    solver = pool(32, depth=0.375)  # 12 cells
    solver.particles.x[:, 1] *= factor
    solver.resort()
    solver.substep(1e-4)  # the deviation is measured on the positions the substep starts from
    dev = solver.density_deviation
    fluid = solver.cell_type == FLUID
    surface = fluid & (dev == 0.0)
    deep = fluid[:, :8] & ~surface[:, :8]  # 4+ cells below the water's top
    expected = 1.0 / factor - 1.0
    assert dev[:, :8][deep].mean() == pytest.approx(expected, abs=0.002)
    # the floor and side walls read like the middle (mirrored), within the seeding's noise
    assert dev[:, 0][deep[:, 0]].mean() == pytest.approx(expected, abs=0.005)
    assert dev[0, :8][deep[0]].mean() == pytest.approx(expected, abs=0.005)
    # the top two rows of FLUID cells are left to the pressure solve
    top = int(np.nonzero(fluid.any(axis=(0, 2)))[0].max())
    assert np.all(dev[:, top - 1:top + 1] == 0.0)


@pytest.mark.parametrize("resolution", [24, 32, 48])
def test_level_set_offset_is_the_same_on_every_face_and_resolution(resolution):
    solver = dam_break(resolution, 0)
    side = surface_offset(solver, 0, 0.5) / solver.grid.dx  # the column's free side at x = 0.5
    top = pool(resolution)
    g = top.grid
    crossings = surface_crossings(levelset(top), 1, g.origin_array[1], g.dx)
    assert crossings.size == g.nx * g.nz
    assert (np.median(crossings) - 0.25) / g.dx == pytest.approx(side, abs=0.01)
    assert side == pytest.approx(0.526, abs=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("resolution", [32, 48])
def test_dam_break_keeps_its_volume_for_ten_seconds(resolution):
    solver = dam_break(resolution, 300)
    n = len(solver.particles)
    offset = surface_offset(solver, 0, 0.5)
    blocks, depths = [], []
    for _ in range(300):  # 10 s at 30 fps
        solver.advance_frame()
        blocks.append(block_volume(solver) / VOLUME)
        if solver.time > 8.0 - 1e-9:
            depths.append(pool_depth(solver, offset) / 0.25)
    blocks, depths = np.array(blocks), np.array(depths)
    # assumptions of the measures: no water made or lost, and a pool under every column
    assert len(solver.particles) == n
    g = solver.grid
    assert surface_crossings(levelset(solver), 1, g.origin_array[1], g.dx).size == g.nx * g.nz
    assert np.all(np.abs(blocks - 1.0) <= 0.01), f"block volume {blocks.min():.4f}..{blocks.max():.4f}"
    assert np.all(np.abs(depths - 1.0) <= 0.01), f"pool depth over 8-10 s {depths.min():.4f}..{depths.max():.4f}"
