"""Water-particle angular momentum and angular velocity (paper §3.2.1, Eqs. 11-13)."""

import math

import numba
import numpy as np
import pytest

from helpers import needs_threads

from foamfx.core.errors import NumericalError, SceneError
from foamfx.kernels import angular as ak
from foamfx.kernels import angular_grid as ag
from foamfx.solver.angular import AngularMomentumStage

DX = 0.02
H = 2.0 * DX
MASS = 8e-6  # kg
TORQUES = {"exact": ak.torque_exact, "grid": ag.torque_grid}


def skew_matrix(w):
    """[w]_x for (n, 3) w: [w]_x r = w x r."""
    m = np.zeros(w.shape[:-1] + (3, 3))
    m[..., 0, 1], m[..., 0, 2] = -w[..., 2], w[..., 1]
    m[..., 1, 0], m[..., 1, 2] = w[..., 2], -w[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -w[..., 1], w[..., 0]
    return m


def lattice(half_steps, spacing, centre=(0.0, 0.0, 0.0)):
    axis = np.arange(-half_steps, half_steps + 1) * spacing
    pts = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    return pts + np.asarray(centre)


def product_kernel_torque(x, f, h, origin=(0.0, 0.0, 0.0)):
    """Brute-force Eq. (11) with W(p, n) = sum_i N_i(x_p) N_i(x_n) / normalisation.

    The tent lattice has spacing h/2 and a node at ``origin``.
    """
    s = 0.5 * h
    x = x - np.asarray(origin)  # lever arms and tents only see differences
    lo = np.floor(x.min(0) / s) - 1
    hi = np.floor(x.max(0) / s) + 2
    axes = [np.arange(lo[a], hi[a] + 1) * s for a in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    tent = np.prod(np.clip(1.0 - np.abs(x[:, None, :] - nodes[None]) / s, 0.0, None), axis=-1)
    k = tent @ tent.T
    w = k / k.sum(1, keepdims=True)
    r = x[None, :, :] - x[:, None, :]  # r[p, n] = x_n - x_p
    rbar = (r * w[:, :, None]).sum(1)
    return (np.cross(r, f[None, :, :]) * w[:, :, None]).sum(1) - np.cross(rbar, w @ f)


# -- Eq. (11) -----------------------------------------------------------------


@pytest.mark.parametrize("method", ["exact", "grid"])
def test_uniform_force_gives_no_torque_even_on_one_sided_neighbourhoods(method):
    # lattice spacing DX/2 with a node of the grid method's lattice (spacing H/2) at the
    # centre: the 125 interior particles see a mirror-symmetric neighbourhood, the rest
    # a one-sided one (the block's surface)
    x = lattice(6, 0.5 * DX, centre=(0.4, 0.2, 0.6))
    force = np.tile([[0.3, -2.0, 0.7]], (x.shape[0], 1))
    tau = TORQUES[method](x, force, H)
    interior = np.all(np.abs(x - [0.4, 0.2, 0.6]) <= 2 * 0.5 * DX + 1e-12, axis=1)
    assert interior.sum() == 125
    assert np.abs(tau).max() < 1e-14
    # Eq. (11) alone (no mean-force term) would spin the surface: check the block is one-sided
    r = x[None, :, :] - x[:, None, :]
    r2 = (r ** 2).sum(-1)
    w = np.where(r2 < H * H, (1 - r2 / H ** 2) ** 3, 0.0)
    w /= w.sum(1, keepdims=True)
    plain = (np.cross(r, force[None]) * w[:, :, None]).sum(1)
    assert np.abs(plain[~interior]).max() > 1e-4


def test_uniform_force_on_random_point_symmetric_neighbourhood_exact():
    rng = np.random.default_rng(4)
    offsets = rng.normal(size=(7, 3))
    offsets *= (rng.random((7, 1)) * 0.9 * H) / np.linalg.norm(offsets, axis=1, keepdims=True)
    x = np.vstack([[0.0, 0.0, 0.0], offsets, -offsets]) + [1.0, 2.0, 3.0]
    force = np.tile(rng.normal(size=(1, 3)), (x.shape[0], 1))
    tau = ak.torque_exact(x, force, H)
    assert np.abs(tau[0]).max() < 1e-15


def test_body_forces_are_excluded_through_dv_ext():
    rng = np.random.default_rng(1)
    x = rng.random((300, 3)) * 0.2
    v_before = rng.normal(size=(300, 3))
    dt = 0.004
    # a swirling body force (varies in space, so it would produce torque if counted)
    field_dv = dt * np.stack([-(x[:, 1] - 0.1), x[:, 0] - 0.1, np.zeros(300)], axis=1) * 40.0
    for method in ("exact", "grid"):
        stage = AngularMomentumStage(DX, MASS, method=method)
        L = np.zeros((300, 3))
        stage.step(x, v_before, v_before + field_dv, field_dv, dt, L)
        counted = np.zeros((300, 3))  # the same field, not declared as a body force
        stage.step(x, v_before, v_before + field_dv, np.zeros(3), dt, counted)
        # a spin-up at 40 rad/s^2 gives torques of order m * 40 * h^2 (times dt in L)
        assert np.abs(counted).max() > 0.01 * MASS * 40.0 * H ** 2 * dt
        assert np.abs(L).max() < 1e-6 * np.abs(counted).max()  # round-off of v1 - v0 - dv


def by_hand(weights, levers, forces):
    """sum W r x f - (sum W r) x (sum W f) for one particle, W = weights / sum(weights)."""
    W = np.asarray(weights, dtype=float) / np.sum(weights)
    r, f = np.asarray(levers, dtype=float), np.asarray(forces, dtype=float)
    return (W[:, None] * np.cross(r, f)).sum(0) - np.cross(W @ r, W @ f)


def test_two_particles_by_hand():
    r = 0.5 * H
    x = np.array([[0.1, 0.2, 0.3], [0.1 + r, 0.2, 0.3]])
    force = np.array([[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]])  # N, on the neighbour only
    w = (1.0 - 0.25) ** 3  # kernel weight at r = h/2; the particle itself weighs 1
    tau = ak.torque_exact(x, force, H)
    # particle 0: W r x f = w/(1+w) (r,0,0) x (0,3,0) = 3 r w/(1+w) z, minus
    # rbar x fbar = (w/(1+w))^2 3 r z: 3 r w / (1+w)^2, counter-clockwise about +z
    np.testing.assert_allclose(tau[0], [0.0, 0.0, 3.0 * r * w / (1.0 + w) ** 2], rtol=1e-13)
    # particle 1 carries the force itself: rbar = -r w/(1+w) x, fbar = 3/(1+w) y, the
    # same torque: the force on one end spins the pair as a whole
    np.testing.assert_allclose(tau[1], [0.0, 0.0, 3.0 * r * w / (1.0 + w) ** 2], rtol=1e-13)


def test_three_particles_by_hand():
    a, b = 0.6 * H, 0.7 * H
    p = np.array([0.5, 0.5, 0.5])
    x = np.array([p, p + [a, 0, 0], p + [0, b, 0]])
    f1 = np.array([0.0, 2.0, 1.0])
    f2 = np.array([-1.5, 0.0, 0.5])
    zero = np.zeros(3)
    force = np.array([zero, f1, f2])
    w_a = (1 - 0.36) ** 3
    w_b = (1 - 0.49) ** 3
    w_ab = (1 - (0.36 + 0.49)) ** 3  # |x1 - x2|^2 = a^2 + b^2 = 0.85 h^2
    A, B = np.array([a, 0, 0]), np.array([0, b, 0])
    # each particle: itself (weight 1, lever 0) and its neighbours, levers x_n - x_p
    tau0 = by_hand([1, w_a, w_b], [zero, A, B], [zero, f1, f2])
    tau1 = by_hand([1, w_a, w_ab], [zero, -A, B - A], [f1, zero, f2])
    tau2 = by_hand([1, w_b, w_ab], [zero, -B, A - B], [f2, zero, f1])
    # particle 0 written out: W r x f = (w_a (0, -a, 2a) + w_b (0.5b, 0, 1.5b)) / S
    S = 1 + w_a + w_b
    rbar, fbar = (w_a * A + w_b * B) / S, (w_a * f1 + w_b * f2) / S
    first = (w_a * np.array([0.0, -a, 2 * a]) + w_b * np.array([0.5 * b, 0.0, 1.5 * b])) / S
    np.testing.assert_allclose(tau0, first - np.cross(rbar, fbar), rtol=1e-14)
    tau = ak.torque_exact(x, force, H)
    np.testing.assert_allclose(tau, np.array([tau0, tau1, tau2]), rtol=1e-12, atol=1e-16)


def test_exact_method_matches_brute_force_sum():
    rng = np.random.default_rng(8)
    x = rng.random((250, 3)) * [0.15, 0.1, 0.12]
    force = rng.normal(size=(250, 3))
    r = x[None, :, :] - x[:, None, :]  # r[p, n] = x_n - x_p
    r2 = (r ** 2).sum(-1)
    w = np.where(r2 < H * H, (1 - r2 / H ** 2) ** 3, 0.0)
    w /= w.sum(1, keepdims=True)
    rbar = (r * w[:, :, None]).sum(1)
    fbar = w @ force
    expected = (np.cross(r, force[None]) * w[:, :, None]).sum(1) - np.cross(rbar, fbar)
    np.testing.assert_allclose(ak.torque_exact(x, force, H), expected, rtol=1e-10,
                               atol=1e-14 * np.abs(expected).max())


@pytest.mark.parametrize("offset", [0.0, 250.0])
def test_grid_method_equals_brute_force_product_kernel(offset):
    rng = np.random.default_rng(9)
    x = rng.random((300, 3)) * [0.16, 0.1, 0.12] + offset
    force = rng.normal(size=(300, 3))
    expected = product_kernel_torque(x, force, H)
    tau = ag.torque_grid(x, force, H)
    np.testing.assert_allclose(tau, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def sorted_by_grid(x, origin, dx, dims):
    """x in the FLIP solver's cell order, and that order as a CellSort."""
    from foamfx.kernels.hashgrid import counting_sort
    from foamfx.kernels.particles import cell_index

    keys = np.empty(len(x), dtype=np.int64)
    cell_index(x, np.asarray(origin, dtype=np.float64), dx, *dims, keys)
    start = np.empty(int(np.prod(dims)) + 1, dtype=np.int64)
    order = np.empty(len(x), dtype=np.int64)
    counting_sort(keys, int(np.prod(dims)), start, order)
    return x[order], ag.CellSort(start, origin, dx, dims)


def test_grid_method_reuses_the_solver_cell_sort_bit_identically():
    # a grid whose origin is not a node of the world-anchored lattice, particles
    # in part of it: the box the kernels walk is a sub-box of the grid
    origin, dims = (0.013, -0.2, 0.3), (12, 9, 10)
    rng = np.random.default_rng(14)
    x = origin + rng.random((800, 3)) * [4 * DX, 3 * DX, 5 * DX] + [2 * DX, 3 * DX, DX]
    x, cells = sorted_by_grid(x, origin, DX, dims)
    force = rng.normal(size=x.shape)
    via_sort = ag.torque_grid(x, force, H, cells=cells)
    assert np.array_equal(via_sort, ag.torque_grid(x, force, H, origin=origin))
    expected = product_kernel_torque(x, force, H, origin)
    np.testing.assert_allclose(via_sort, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())
    # another support is another lattice: the cell sort is not used
    assert np.array_equal(ag.torque_grid(x, force, 1.5 * H, cells=cells),
                          ag.torque_grid(x, force, 1.5 * H))


@pytest.mark.parametrize("cells_x", [1, 2, 3, 4, 5, 6, 7])
def test_grid_method_covers_every_cell_for_any_box_width(cells_x):
    # the node pass works in two-cell slabs of two colours: odd and even widths,
    # one slab or several, must each cover every cell once and sum from zero
    rng = np.random.default_rng(20 + cells_x)
    x = (rng.random((120, 3)) * [cells_x, 2, 2] + 0.01) * 0.5 * H
    force = rng.normal(size=x.shape)
    work = {"nodes": np.full(10_000, np.nan)}  # stale scratch must not leak into the sums
    expected = product_kernel_torque(x, force, H)
    tau = ag.torque_grid(x, force, H, work=work)
    np.testing.assert_allclose(tau, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_cell_sort_path_keeps_uniform_force_torque_free_for_clamped_particles():
    # particles a little outside the grid are counted in its edge cells, so their
    # positions in the cell leave [0, 1]; the factorisation must still be exact
    origin, dims = (0.0, 0.0, 0.0), (6, 6, 6)
    rng = np.random.default_rng(15)
    x = rng.random((2000, 3)) * 6 * DX
    x[:50, 1] = -0.3 * DX * rng.random(50)
    x[50:100, 0] = 6 * DX * (1.0 + 0.2 * rng.random(50))
    x, cells = sorted_by_grid(x, origin, DX, dims)
    force = np.tile([[1.0, -3.0, 0.5]], (len(x), 1))
    tau = ag.torque_grid(x, force, H, cells=cells)
    assert np.isfinite(tau).all()
    assert np.abs(tau).max() < 1e-12 * 3.0 * H


@needs_threads
def test_grid_method_is_deterministic_across_thread_counts():
    rng = np.random.default_rng(10)
    x = rng.random((20000, 3)) * 0.3
    force = rng.normal(size=(20000, 3))
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = ag.torque_grid(x, force, H)
    finally:
        numba.set_num_threads(threads)
    parallel = ag.torque_grid(x, force, H, work={})
    assert np.array_equal(serial, parallel)


def test_2d_slab_gives_out_of_plane_torque_only():
    rng = np.random.default_rng(12)
    x = np.column_stack([rng.random(400) * 0.3, rng.random(400) * 0.3, np.full(400, 0.5 * DX)])
    force = np.column_stack([rng.normal(size=(400, 2)), np.zeros(400)])
    for method in ("exact", "grid"):
        tau = TORQUES[method](x, force, H)
        scale = np.abs(tau[:, 2]).max()
        assert scale > 0 and np.abs(tau[:, :2]).max() < 1e-12 * scale


# -- Eqs. (12)-(13) -------------------------------------------------------------


def test_angular_momentum_grows_linearly_under_constant_torque():
    r = 0.5 * H
    x = np.array([[0.1, 0.2, 0.3], [0.1 + r, 0.2, 0.3]])
    dt = 0.002
    accel = np.array([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]])  # m/s^2 on the neighbour
    stage = AngularMomentumStage(DX, MASS, method="exact")
    L = np.zeros((2, 3))
    w = (1.0 - 0.25) ** 3
    tau_z = r * MASS * 5.0 * w / (1 + w) ** 2
    v = np.zeros((2, 3))
    for k in range(1, 6):
        stage.step(x, v, v + accel * dt, np.zeros(3), dt, L)
        v = v + accel * dt
        np.testing.assert_allclose(L[0], [0.0, 0.0, k * tau_z * dt], rtol=1e-12)
    omega = stage.omega(L)
    # Eq. (13) with the default scaled inertia of the exact kernel, I = (2/11) m h^2 (3D)
    np.testing.assert_allclose(omega, L / (2.0 / 11.0 * MASS * H * H), rtol=1e-14)
    assert stage.inertia == pytest.approx(2.0 / 11.0 * MASS * H * H, rel=1e-14)
    assert set(stage.timings) >= {"force", "torque", "integrate", "total"}


def test_integrate_kernel_and_damping_half_life():
    L = np.array([[1.0, -2.0, 0.5]])
    tau = np.array([[0.2, 0.0, -1.0]])
    assert ak.integrate(L, tau, 0.5, 0.0) == 0
    np.testing.assert_allclose(L, [[1.1, -2.0, 0.0]], rtol=1e-15, atol=1e-15)
    damping = 3.0  # 1/s
    steps = 40
    dt = math.log(2.0) / damping / steps
    L0 = L.copy()
    for _ in range(steps):
        ak.integrate(L, np.zeros_like(L), dt, damping)
    np.testing.assert_allclose(L, 0.5 * L0, rtol=1e-12)


def test_stage_damping_halves_L_after_ln2_over_damping():
    stage = AngularMomentumStage(DX, MASS, damping=2.0)
    x = np.random.default_rng(0).random((50, 3)) * 0.1
    v = np.zeros((50, 3))
    L = np.tile([[1e-9, 2e-9, -3e-9]], (50, 1))
    steps = 25
    dt = math.log(2.0) / 2.0 / steps
    for _ in range(steps):
        stage.step(x, v, v, np.zeros(3), dt, L)  # no force: only damping acts
    np.testing.assert_allclose(L, 0.5 * np.tile([[1e-9, 2e-9, -3e-9]], (50, 1)), rtol=1e-12)


# -- APIC source and feedback ---------------------------------------------------


def test_rigid_rotation_affine_matrix_gives_its_angular_velocity():
    rng = np.random.default_rng(6)
    omega_rigid = np.array([0.7, -1.3, 2.1])  # rad/s
    x = rng.random((64, 3)) * 2.0 - 1.0
    velocity = lambda p: np.cross(omega_rigid, p)  # noqa: E731
    C = np.empty((64, 3, 3))
    step = 1e-3
    for b in range(3):  # C[a, b] = d v_a / d x_b by central differences of the field
        e = np.zeros(3)
        e[b] = step
        C[:, :, b] = (velocity(x + e) - velocity(x - e)) / (2 * step)
    np.testing.assert_allclose(C, np.broadcast_to(skew_matrix(omega_rigid), C.shape), atol=1e-9)
    strain = rng.normal(size=(64, 3, 3))
    C_strained = C + strain + strain.transpose(0, 2, 1)  # a strain rate changes no spin
    for mat in (C, C_strained):
        omega = np.empty((64, 3))
        ak.omega_from_affine(mat, omega)
        np.testing.assert_allclose(omega, np.broadcast_to(omega_rigid, omega.shape), rtol=1e-5)
    stage = AngularMomentumStage(DX, MASS, source="apic")
    for mat in (C_strained, C_strained.astype(np.float32)):  # the solver stores C as float32
        L = np.zeros((64, 3))
        stage.step(x, None, None, None, 0.01, L, mat)
        np.testing.assert_allclose(L, np.broadcast_to(stage.inertia * omega_rigid, L.shape),
                                   rtol=1e-5)
        np.testing.assert_allclose(stage.omega(L, mat), np.broadcast_to(omega_rigid, L.shape),
                                   rtol=1e-5)


def test_feedback_off_leaves_water_untouched():
    rng = np.random.default_rng(14)
    n = 200
    x = rng.random((n, 3)) * 0.1
    v0 = rng.normal(size=(n, 3))
    v1 = v0 + rng.normal(size=(n, 3)) * 0.1
    C = rng.normal(size=(n, 3, 3))
    copies = [a.copy() for a in (x, v0, v1, C)]
    off = AngularMomentumStage(DX, MASS)
    L = np.zeros((n, 3))
    off.step(x, v0, v1, np.zeros(3), 0.01, L, C)
    L_after_step = L.copy()
    off.exchange(x, v1, L, 0.01)
    assert np.array_equal(L, L_after_step)
    for a, b in zip((x, v0, v1, C), copies):
        assert np.array_equal(a, b)


# -- errors ----------------------------------------------------------------------


@pytest.mark.parametrize("method", ["exact", "grid"])
def test_nan_force_raises_numerical_error(method):
    rng = np.random.default_rng(15)
    x = rng.random((100, 3)) * 0.1
    v0 = np.zeros((100, 3))
    v1 = rng.normal(size=(100, 3))
    v1[17, 1] = np.nan
    stage = AngularMomentumStage(DX, MASS, method=method)
    with pytest.raises(NumericalError, match="angular momentum"):
        stage.step(x, v0, v1, np.zeros(3), 0.01, np.zeros((100, 3)))


@pytest.mark.parametrize("method", ["exact", "grid"])
def test_nan_or_runaway_position_raises_numerical_error(method):
    x = np.random.default_rng(16).random((50, 3)) * 0.1
    v = np.zeros((50, 3))
    stage = AngularMomentumStage(DX, MASS, method=method)
    x[3, 2] = np.inf
    with pytest.raises(NumericalError, match="angular momentum: 1 of 50 particle positions"):
        stage.step(x, v, v, np.zeros(3), 0.01, np.zeros((50, 3)))
    if method == "grid":
        x[3, 2] = 1e7  # a particle thrown 10,000 km away
        with pytest.raises(NumericalError, match="too large for the grid method"):
            stage.step(x, v, v, np.zeros(3), 0.01, np.zeros((50, 3)))


@pytest.mark.parametrize("name, value", [
    ("support", 0.0), ("support", -1.0), ("inertia_factor", 0.0), ("inertia_factor", 1e-7),
    ("damping", -0.5), ("source", "vorticity"), ("method", "fft"), ("dx", 0.0),
    ("particle_mass", -1.0), ("support", "two"), ("feedback", "yes"), ("inertia", "sphere"),
])
def test_invalid_parameters_raise_scene_error_naming_them(name, value):
    kwargs = {"dx": DX, "particle_mass": MASS, name: value}
    with pytest.raises(SceneError, match=name):
        AngularMomentumStage(**kwargs)


def test_feedback_needs_the_torque_source():
    with pytest.raises(SceneError, match="feedback: needs source"):
        AngularMomentumStage(DX, MASS, source="apic", feedback=True)
