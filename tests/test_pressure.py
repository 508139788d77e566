"""Pressure projection: divergence-free results, ghost-fluid hydrostatics, warm start, errors."""

import numba
import numpy as np
import pytest

from helpers import needs_threads

from foamfx.core.errors import NumericalError
from foamfx.core.grid import AIR, FLUID, SOLID, MacGrid
from foamfx.solver.pressure import PressureSolver

PRECONDITIONERS = ["mg", "mic0", "jacobi"]
GRAVITY = 9.81
DENSITY = 1000.0


def divergence(u, v, w, dx):
    """Cell-centred discrete divergence (1/s)."""
    return (np.diff(u, axis=0) + np.diff(v, axis=1) + np.diff(w, axis=2)) / dx


def random_faces(grid, rng, two_d=False):
    """Random face velocities with zero normal velocity on the domain walls."""
    u = rng.normal(size=grid.u_shape)
    v = rng.normal(size=grid.v_shape)
    w = np.zeros(grid.w_shape) if two_d else rng.normal(size=grid.w_shape)
    u[0], u[-1] = 0.0, 0.0
    v[:, 0], v[:, -1] = 0.0, 0.0
    w[:, :, 0], w[:, :, -1] = 0.0, 0.0
    return u, v, w


def zero_solid_faces(u, v, w, cell_type):
    """Give faces touching a SOLID cell the (zero) solid velocity, as the solver does."""
    solid = cell_type == SOLID
    u[:-1][solid] = 0.0
    u[1:][solid] = 0.0
    v[:, :-1][solid] = 0.0
    v[:, 1:][solid] = 0.0
    w[:, :, :-1][solid] = 0.0
    w[:, :, 1:][solid] = 0.0


def pool(grid, depth_x=None, depth_y=0.5):
    """Level set and cell types of water below y = depth_y (and left of x = depth_x)."""
    c = grid.cell_centers()
    phi = c[..., 1] - depth_y
    if depth_x is not None:
        phi = np.maximum(phi, c[..., 0] - depth_x)
    phi = np.ascontiguousarray(phi)
    cell_type = np.where(phi < 0.0, FLUID, AIR).astype(np.int8)
    return phi, cell_type


@pytest.mark.parametrize("preconditioner", PRECONDITIONERS)
@pytest.mark.parametrize("shape", [(16, 16, 16), (32, 24, 1)])
def test_closed_box_full_of_fluid_is_divergence_free(preconditioner, shape):
    grid = MacGrid(shape, 1.0 / shape[0])
    two_d = grid.is_2d
    u, v, w = random_faces(grid, np.random.default_rng(1), two_d)
    before = [a.copy() for a in (u, v, w)]
    cell_type = np.full(grid.shape, FLUID, dtype=np.int8)
    phi = np.full(grid.shape, -grid.dx)
    solver = PressureSolver(grid, tolerance=1e-6, preconditioner=preconditioner)
    stats = solver.project(u, v, w, cell_type, phi, dt=0.01)

    assert stats.converged and stats.singular_regions == 1
    scale = max(np.abs(a).max() for a in (u, v, w)) / grid.dx
    assert np.abs(divergence(u, v, w, grid.dx)).max() <= 1e-4 * scale
    # the constant null space was projected out: zero-mean pressure
    assert abs(stats.pressure.mean()) <= 1e-9 * np.abs(stats.pressure).max()
    # walls (Neumann) untouched; the field really changed inside
    assert np.array_equal(u[[0, -1]], before[0][[0, -1]])
    assert np.array_equal(v[:, [0, -1]], before[1][:, [0, -1]])
    if two_d:
        assert np.array_equal(w, before[2])
    else:
        assert np.array_equal(w[:, :, [0, -1]], before[2][:, :, [0, -1]])
    assert np.abs(u - before[0]).max() > 0.1


@pytest.mark.parametrize("preconditioner", PRECONDITIONERS)
def test_half_full_box_free_surface_is_divergence_free(preconditioner):
    grid = MacGrid((16, 16, 12), 1.0 / 16)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.47)
    cell_type[6:9, 0:3, 4:8] = SOLID  # an obstacle inside the water
    u, v, w = random_faces(grid, np.random.default_rng(2))
    before = [a.copy() for a in (u, v, w)]
    stats = PressureSolver(grid, preconditioner=preconditioner).project(
        u, v, w, cell_type, phi, dt=0.005, density=DENSITY)

    assert stats.converged and stats.singular_regions == 0
    fluid = cell_type == FLUID
    scale = max(np.abs(a).max() for a in (u, v, w)) / grid.dx
    assert np.abs(divergence(u, v, w, grid.dx)[fluid]).max() <= 1e-4 * scale
    assert np.all(stats.pressure[~fluid] == 0.0)
    # faces between two AIR cells and faces touching a SOLID cell keep their velocity
    air = cell_type == AIR
    solid = cell_type == SOLID
    untouched_u = (air[:-1] & air[1:]) | solid[:-1] | solid[1:]
    assert np.array_equal(u[1:-1][untouched_u], before[0][1:-1][untouched_u])
    untouched_v = (air[:, :-1] & air[:, 1:]) | solid[:, :-1] | solid[:, 1:]
    assert np.array_equal(v[:, 1:-1][untouched_v], before[1][:, 1:-1][untouched_v])


@pytest.mark.parametrize("preconditioner", PRECONDITIONERS)
def test_still_pool_is_hydrostatic(preconditioner):
    grid = MacGrid((12, 24, 6), 1.0 / 24)
    depth = 0.43  # not on a cell centre or face: exercises the ghost-fluid fraction
    phi, cell_type = pool(grid, depth_y=depth)
    dt = 0.004
    u, v, w = np.zeros(grid.u_shape), np.zeros(grid.v_shape), np.zeros(grid.w_shape)
    v[:, 1:-1] -= GRAVITY * dt  # gravity on every interior face, walls stay 0
    stats = PressureSolver(grid, tolerance=1e-8, preconditioner=preconditioner).project(
        u, v, w, cell_type, phi, dt, density=DENSITY)

    fluid = cell_type == FLUID
    y = grid.cell_centers()[..., 1]
    expected = DENSITY * GRAVITY * (depth - y)
    # ghost-fluid pressure is exact for a flat surface: only the solver tolerance remains
    np.testing.assert_allclose(stats.pressure[fluid], expected[fluid], rtol=1e-6)
    # faces touching water are at rest again (to 0.1 % of one gravity step)
    water_v = np.zeros(grid.v_shape, dtype=bool)
    water_v[:, :-1] |= fluid
    water_v[:, 1:] |= fluid
    assert np.abs(v[water_v]).max() <= 1e-3 * GRAVITY * dt
    assert np.abs(u).max() <= 1e-3 * GRAVITY * dt and np.abs(w).max() <= 1e-3 * GRAVITY * dt


def test_two_preconditioners_agree_and_closed_regions_are_separate():
    """A solid wall splits the box: one sealed full region, one region with a surface."""
    grid = MacGrid((16, 16, 4), 1.0 / 16)
    phi, cell_type = pool(grid, depth_y=2.0)  # all fluid ...
    phi[9:, 10:] = 0.5 * grid.dx  # ... except air on top of the right-hand part
    cell_type[9:, 10:] = AIR
    cell_type[8, :, :] = SOLID
    cell_type[:8, 12, :] = SOLID  # lid on the left part: sealed region below it
    pressures = []
    for preconditioner in PRECONDITIONERS:
        u, v, w = random_faces(grid, np.random.default_rng(3))
        zero_solid_faces(u, v, w, cell_type)
        stats = PressureSolver(grid, tolerance=1e-8, preconditioner=preconditioner).project(
            u, v, w, cell_type, phi, dt=0.01)
        fluid = cell_type == FLUID
        scale = max(np.abs(a).max() for a in (u, v, w)) / grid.dx
        assert np.abs(divergence(u, v, w, grid.dx)[fluid]).max() <= 1e-4 * scale
        assert stats.singular_regions == 2  # sealed bottom-left, and the cells above the lid
        pressures.append(stats.pressure.copy())
    for other in pressures[1:]:
        assert np.allclose(pressures[0], other, atol=1e-5 * np.abs(pressures[0]).max())


def test_warm_start_reduces_iterations():
    grid = MacGrid((24, 24, 24), 1.0 / 24)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.5)
    rng = np.random.default_rng(4)
    fields = random_faces(grid, rng)
    nudge = [0.01 * rng.normal(size=a.shape) for a in fields]
    solver = PressureSolver(grid)
    first = solver.project(*[a.copy() for a in fields], cell_type, phi, 0.01)
    perturbed = [a + b for a, b in zip(fields, nudge)]
    warm = solver.project(*[a.copy() for a in perturbed], cell_type, phi, 0.01)
    solver.reset()
    cold = solver.project(*[a.copy() for a in perturbed], cell_type, phi, 0.01)
    assert first.converged and warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    assert np.allclose(warm.pressure, cold.pressure, atol=1e-4 * np.abs(cold.pressure).max())


def test_iteration_cap_reports_not_converged():
    grid = MacGrid((16, 16, 16), 1.0 / 16)
    phi, cell_type = pool(grid)
    u, v, w = random_faces(grid, np.random.default_rng(5))
    stats = PressureSolver(grid, tolerance=1e-12, max_iterations=3).project(u, v, w, cell_type, phi, 0.01)
    assert not stats.converged and stats.iterations == 3 and stats.residual > 1e-12


@needs_threads
def test_result_does_not_depend_on_thread_count():
    grid = MacGrid((20, 20, 20), 1.0 / 20)
    phi, cell_type = pool(grid, depth_x=0.6, depth_y=0.55)
    results = []
    previous = numba.get_num_threads()
    try:
        for threads in sorted({1, previous}):
            numba.set_num_threads(threads)
            for preconditioner in PRECONDITIONERS:
                u, v, w = random_faces(grid, np.random.default_rng(6))
                stats = PressureSolver(grid, preconditioner=preconditioner).project(
                    u, v, w, cell_type, phi, 0.01)
                results.append((preconditioner, stats.iterations, stats.pressure.copy(), u))
    finally:
        numba.set_num_threads(previous)
    by_name = {}
    for name, iterations, pressure, u in results:
        if name in by_name:
            assert by_name[name][0] == iterations
            assert np.array_equal(by_name[name][1], pressure) and np.array_equal(by_name[name][2], u)
        by_name[name] = (iterations, pressure, u)


def test_nan_velocity_raises_numerical_error():
    grid = MacGrid((8, 8, 8), 1.0 / 8)
    phi, cell_type = pool(grid)
    u, v, w = random_faces(grid, np.random.default_rng(7))
    v[3, 4, 2] = np.nan
    with pytest.raises(NumericalError, match="NaN/Inf in velocity before projection"):
        PressureSolver(grid).project(u, v, w, cell_type, phi, 0.01)
    v[3, 4, 2] = np.inf
    with pytest.raises(NumericalError):
        PressureSolver(grid, preconditioner="jacobi").project(u, v, w, cell_type, phi, 0.01)


def test_pool_from_particles_is_hydrostatic():
    """The whole chain: particles -> level set (radius 0.7 dx) -> cell types -> projection."""
    from foamfx.kernels.levelset import classify_cells, particle_levelset

    grid = MacGrid((8, 32, 4), 1.0 / 32)
    depth = 0.75  # particles fill y < depth, 2 x 2 x 2 jittered per cell
    rng = np.random.default_rng(8)
    sub = np.stack(np.meshgrid(*[np.arange(2 * s) for s in (8, 24, 4)], indexing="ij"), -1).reshape(-1, 3)
    x = (sub + 0.5 + 0.5 * (rng.random(sub.shape) - 0.5)) * grid.dx / 2
    phi = np.empty(grid.shape)
    particle_levelset(x, 0.7 * grid.dx, grid.origin_array, grid.dx, phi)
    cell_type = np.empty(grid.shape, dtype=np.int8)
    classify_cells(phi, np.ones(grid.shape), cell_type)
    assert np.all(cell_type[:, :24] == FLUID) and np.all(cell_type[:, 25:] == AIR)

    dt = 0.002
    u, v, w = np.zeros(grid.u_shape), np.zeros(grid.v_shape), np.zeros(grid.w_shape)
    v[:, 1:-1] -= GRAVITY * dt
    stats = PressureSolver(grid, tolerance=1e-8).project(u, v, w, cell_type, phi, dt)
    y = grid.cell_centers()[..., 1]
    deep = y < 0.5
    expected = DENSITY * GRAVITY * (depth - y[deep])
    # within a few % at depth; the level set puts the surface < 0.5 dx above the particles
    assert np.allclose(stats.pressure[deep], expected, rtol=0.05)
    assert np.all(np.abs(stats.pressure[deep] - expected) <= DENSITY * GRAVITY * 0.5 * grid.dx)
    slope = np.diff(stats.pressure[:, :16].mean(axis=(0, 2))) / grid.dx
    assert np.allclose(slope, -DENSITY * GRAVITY, rtol=1e-3)
    assert np.abs(v[:, 1:17]).max() <= 1e-3 * GRAVITY * dt  # deep water at rest


def net_outflow(u, v, w):
    """Sum over each cell's six faces of (out - in), in the faces' units."""
    return np.diff(u, axis=0) + np.diff(v, axis=1) + np.diff(w, axis=2)


@pytest.mark.parametrize("preconditioner", PRECONDITIONERS)
def test_outflow_source_gives_each_fluid_cell_that_net_outflow(preconditioner):
    grid = MacGrid((16, 16, 12), 1.0 / 16)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.47)
    cell_type[6:9, 0:3, 4:8] = SOLID
    u, v, w = random_faces(grid, np.random.default_rng(3))
    zero_solid_faces(u, v, w, cell_type)
    outflow = np.random.default_rng(4).normal(0.0, 0.1, grid.shape)  # m/s
    stats = PressureSolver(grid, tolerance=1e-8, preconditioner=preconditioner).project(
        u, v, w, cell_type, phi, dt=0.005, density=DENSITY, outflow=outflow)
    assert stats.converged
    fluid = cell_type == FLUID
    np.testing.assert_allclose(net_outflow(u, v, w)[fluid], outflow[fluid], atol=1e-6)


@pytest.mark.parametrize("preconditioner", ["mg", "mic0"])
@pytest.mark.parametrize("shape", [(16, 16, 12), (24, 16, 1)])
def test_potential_solve_reuses_the_system_and_its_gradient_has_the_rhs_as_outflow(shape, preconditioner):
    grid = MacGrid(shape, 1.0 / 16)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.47)
    if not grid.is_2d:
        cell_type[6:9, 0:3, 4:8] = SOLID
    u, v, w = random_faces(grid, np.random.default_rng(5), grid.is_2d)
    zero_solid_faces(u, v, w, cell_type)
    solver = PressureSolver(grid, tolerance=1e-8, preconditioner=preconditioner)
    projected = solver.project(u, v, w, cell_type, phi, dt=0.01)
    pressure = projected.pressure.copy()
    rhs = np.random.default_rng(6).normal(0.0, 0.05, grid.shape)  # a density deviation
    stats = solver.solve_potential(rhs, tolerance=1e-8, max_iterations=500)
    assert stats.converged and stats.fluid_cells == projected.fluid_cells
    np.testing.assert_array_equal(solver.warm_start, pressure)  # the pressure is left alone
    du, dv, dw = np.empty(grid.u_shape), np.empty(grid.v_shape), np.empty(grid.w_shape)
    solver.potential_gradient(grid.dx, du, dv, dw)
    fluid = cell_type == FLUID
    # the displacement moves (rhs * dx) of each cell's depth out of it: (rho - 1) dx^3 of volume
    np.testing.assert_allclose(net_outflow(du, dv, dw)[fluid], grid.dx * rhs[fluid], atol=1e-8)
    # nothing moves through the walls or the solid
    assert np.all(du[[0, -1]] == 0.0) and np.all(dv[:, [0, -1]] == 0.0) and np.all(dw[:, :, [0, -1]] == 0.0)
    solid = cell_type == SOLID
    assert np.all(du[:-1][solid] == 0.0) and np.all(du[1:][solid] == 0.0)


def dam_break_cells(n):
    """The benchmark's dam-break layout at n^3 with a solid block in the water: phi, cell types."""
    grid = MacGrid((n, n, n), 1.0 / n)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.5)
    cell_type[n // 8:n // 4, :n // 8, n // 3:n // 2] = SOLID
    return grid, phi, cell_type


def test_multigrid_iterations_stay_flat_as_the_grid_is_refined():
    """Multigrid-preconditioned CG: the same problem at 16^3, 32^3 and 48^3 (cold start,
    free surface, a solid block) takes nearly the same number of iterations (MIC(0)
    takes 16, 21 and 27: its count grows with n) and gives the same divergence-free result."""
    iterations = []
    for n in (16, 32, 48):
        grid, phi, cell_type = dam_break_cells(n)
        u, v, w = random_faces(grid, np.random.default_rng(11))
        zero_solid_faces(u, v, w, cell_type)
        scale = max(np.abs(a).max() for a in (u, v, w)) / grid.dx
        stats = PressureSolver(grid, preconditioner="mg").project(u, v, w, cell_type, phi, dt=0.01)
        assert stats.converged
        assert np.abs(divergence(u, v, w, grid.dx)[cell_type == FLUID]).max() <= 1e-5 * scale
        iterations.append(stats.iterations)
    assert max(iterations) <= 1.5 * min(iterations), iterations
    assert max(iterations) <= 16, iterations


def test_multigrid_and_mic0_give_the_same_pressure_with_surface_and_solids():
    grid, phi, cell_type = dam_break_cells(24)
    cell_type[2:5, 6:9, 10:14] = SOLID  # a second block, away from the walls
    results = {}
    for preconditioner in ("mg", "mic0"):
        u, v, w = random_faces(grid, np.random.default_rng(12))
        zero_solid_faces(u, v, w, cell_type)
        stats = PressureSolver(grid, tolerance=1e-8, preconditioner=preconditioner).project(
            u, v, w, cell_type, phi, dt=0.01)
        assert stats.converged
        results[preconditioner] = (stats.pressure.copy(), u)
    (p_mg, u_mg), (p_mic, u_mic) = results["mg"], results["mic0"]
    assert np.abs(p_mg - p_mic).max() <= 1e-6 * np.abs(p_mic).max()
    assert np.abs(u_mg - u_mic).max() <= 1e-6 * np.abs(u_mic).max()


def test_potential_solve_respects_its_iteration_cap():
    grid = MacGrid((16, 16, 16), 1.0 / 16)
    phi, cell_type = pool(grid, depth_y=0.8)
    u, v, w = random_faces(grid, np.random.default_rng(7))
    solver = PressureSolver(grid)
    solver.project(u, v, w, cell_type, phi, dt=0.01)
    rhs = np.random.default_rng(8).normal(0.0, 0.05, grid.shape)
    stats = solver.solve_potential(rhs, tolerance=1e-12, max_iterations=2)
    assert not stats.converged and stats.iterations == 2


# -- face density from the particles (solver.pressure.face_density = "particles") --------------

def _grid_momenta(u, v, den_u, den_v, grid):
    """(x momentum, y momentum, z angular momentum about the origin) of faces carrying mass den."""
    yu = (np.arange(u.shape[1]) + 0.5) * grid.dx
    xv = (np.arange(v.shape[0]) + 0.5) * grid.dx
    return np.array([(den_u * u).sum(), (den_v * v).sum(),
                     (den_v * v * xv[:, None, None]).sum() - (den_u * u * yu[None, :, None]).sum()])


@pytest.mark.parametrize("weighted", [False, True])
def test_face_weighted_projection_moves_no_momentum_where_the_density_varies(weighted):
    # a free 2D block of fluid in air whose faces carry uneven particle mass (0.5 to 20 per
    # face, the range of the Fig. 5 cloud): pressure is internal, so the mass's momentum and
    # angular momentum must not change. Only the weighted projection keeps them; both are
    # divergence-free. (The surface sits on the air cells' centres, theta = 1: the ghost-fluid
    # fraction's own surface force is left out.)
    grid = MacGrid((24, 20, 1), 1.0 / 24)
    rng = np.random.default_rng(7)
    u, v, w = random_faces(grid, rng, two_d=True)
    dens = [rng.uniform(0.5, 20.0, size=s) for s in (grid.u_shape, grid.v_shape, grid.w_shape)]
    cell_type = np.full(grid.shape, AIR, dtype=np.int8)
    cell_type[4:19, 3:16] = FLUID
    phi = np.where(cell_type == FLUID, -grid.dx, 0.0)
    before = _grid_momenta(u, v, dens[0], dens[1], grid)
    stats = PressureSolver(grid, tolerance=1e-10).project(u, v, w, cell_type, phi, dt=0.01,
                                                          face_weights=dens if weighted else None)
    assert stats.converged
    scale = max(np.abs(a).max() for a in (u, v)) / grid.dx
    assert np.abs(divergence(u, v, w, grid.dx)[cell_type == FLUID]).max() <= 1e-6 * scale
    change = np.abs(_grid_momenta(u, v, dens[0], dens[1], grid) - before)
    size = np.array([(dens[0] * np.abs(u)).sum(), (dens[1] * np.abs(v)).sum(),
                     (dens[0] * np.abs(u)).sum() + (dens[1] * np.abs(v)).sum()])
    if weighted:
        assert np.all(change <= 1e-8 * size)
    else:  # uniform density: the pressure force on the uneven mass is not balanced
        assert np.all(change[:2] > 1e-3 * size[:2])


@pytest.mark.parametrize("preconditioner", PRECONDITIONERS)
def test_face_weights_at_rest_density_are_the_uniform_projection(preconditioner):
    # 8 particles' weight on every face is water at rest density: the same solution (Jacobi)
    grid = MacGrid((16, 16, 12), 1.0 / 16)
    phi, cell_type = pool(grid, depth_x=0.5, depth_y=0.47)
    faces = random_faces(grid, np.random.default_rng(2))
    plain = [a.copy() for a in faces]
    weighted = [a.copy() for a in faces]
    PressureSolver(grid, tolerance=1e-10, preconditioner=preconditioner).project(
        *plain, cell_type, phi, dt=0.005, density=DENSITY)
    rest = [np.full(a.shape, 8.0) for a in faces]
    solver = PressureSolver(grid, tolerance=1e-10, preconditioner=preconditioner)
    stats = solver.project(*weighted, cell_type, phi, dt=0.005, density=DENSITY, face_weights=rest)
    assert stats.converged
    for a, b in zip(plain, weighted):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-7 * np.abs(a).max())
    # the density projection reuses the uniform system: refused after a weighted solve
    with pytest.raises(ValueError, match="face weights"):
        solver.solve_potential(np.zeros(grid.shape), 1e-4, 5)
