"""Feedback as an exchange: what the flow gains in orbital angular momentum the spins lose.

Conserved exactly: linear momentum sum m v, angular momentum sum (m x x v + L)
about any point. Never grows: kinetic energy sum (m |v|^2 + |L|^2 / I) / 2,
for every inertia the schema accepts and any dt.
"""

import numpy as np
import pytest

from foamfx.kernels import hashgrid
from foamfx.kernels.spin_feedback import spin_orbit_exchange, weight_sums
from foamfx.scene.model import MIN_INERTIA_FACTOR
from foamfx.solver.angular import AngularMomentumStage

DX = 0.02
H = 2.0 * DX
MASS = 1000.0 * DX ** 3 / 8.0


def cloud(n, planar, seed):
    """Random particles at about the solver's density, random velocities and spins."""
    rng = np.random.default_rng(seed)
    side = (n / 8.0) ** (1 / 2 if planar else 1 / 3) * DX
    x = rng.random((n, 3)) * [side, side, 0.0 if planar else side] + [0.3, -0.2, 0.5]
    v = rng.normal(size=(n, 3))
    L = rng.normal(size=(n, 3))
    if planar:
        v[:, 2] = 0.0
        L[:, :2] = 0.0
    return x, v, L


def totals(x, v, L, inertia):
    """(angular momentum about the origin (3,), momentum (3,), kinetic energy with spin)."""
    return (MASS * np.cross(x, v).sum(0) + L.sum(0), MASS * v.sum(0),
            0.5 * MASS * (v * v).sum() + 0.5 * (L * L).sum() / inertia)


def stage(inertia="scaled", inertia_factor=None, rate=10.0, method="grid"):
    return AngularMomentumStage(DX, MASS, method=method, inertia=inertia, inertia_factor=inertia_factor,
                                feedback=True, feedback_rate=rate)


SETTINGS = [("scaled", MIN_INERTIA_FACTOR["scaled"]), ("scaled", None), ("scaled", 50.0),
            ("paper", MIN_INERTIA_FACTOR["paper"]), ("paper", None)]


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("inertia, factor", SETTINGS)
def test_exchange_conserves_momentum_and_angular_momentum_and_loses_energy(planar, inertia, factor):
    x, v, L = cloud(600, planar, seed=3)
    st = stage(inertia, factor, rate=1e6)  # gain 1: the largest exchange there is
    L *= st.inertia * 20.0  # omega of order 20 rad/s, against relative rotations of order 1/DX
    before = totals(x, v, L, st.inertia)
    v1, L1 = v.copy(), L.copy()
    st.exchange(x, v1, L1, 0.01, planar)
    after = totals(x, v1, L1, st.inertia)
    scale = MASS * np.abs(np.cross(x, v)).sum() + np.abs(L).sum()
    assert np.abs(after[0] - before[0]).max() < 1e-14 * scale
    assert np.abs(after[1] - before[1]).max() < 1e-14 * MASS * np.abs(v).sum()
    assert after[2] < before[2]
    moved = st.exchanged
    assert np.abs(moved["orbital"] + moved["spin"]).max() < 1e-14 * scale
    # the exchange did act: on the spins where I is small, on the flow where it is large
    assert (np.abs(L1 - L).sum() > 0.01 * np.abs(L).sum()) or (np.abs(v1 - v).sum() > 0.01 * np.abs(v).sum())
    assert moved["translational_energy"] + moved["spin_energy"] == pytest.approx(after[2] - before[2],
                                                                                rel=1e-9)
    if planar:
        assert np.abs(v1[:, 2]).max() == 0.0 and np.abs(L1[:, :2]).max() == 0.0


@pytest.mark.parametrize("inertia, factor", SETTINGS)
def test_repeated_exchange_settles_without_gaining_energy(inertia, factor):
    # the solver's loop with no other forces: the exchange alone, every substep
    x, v, L = cloud(400, True, seed=4)
    st = stage(inertia, factor, rate=200.0)
    L *= st.inertia * 30.0
    energies = [totals(x, v, L, st.inertia)[2]]
    first = totals(x, v, L, st.inertia)[0]
    for _ in range(60):
        st.exchange(x, v, L, 0.005, True)
        energies.append(totals(x, v, L, st.inertia)[2])
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])
    np.testing.assert_allclose(totals(x, v, L, st.inertia)[0], first, rtol=0,
                               atol=1e-13 * (MASS * np.abs(np.cross(x, v)).sum() + np.abs(L).sum()))
    assert np.isfinite(v).all() and np.isfinite(L).all()


def test_flow_turning_with_its_spin_exchanges_nothing():
    x, _, _ = cloud(500, False, seed=5)
    axis = np.array([0.3, -0.5, 0.8])
    centre = x.mean(0)
    v = np.cross(axis, x - centre) + [0.2, 0.0, -0.1]  # rigid rotation plus a drift
    st = stage(rate=1e6)
    L = np.tile(st.inertia * axis, (len(x), 1))
    v1, L1 = v.copy(), L.copy()
    st.exchange(x, v1, L1, 0.01)
    assert np.abs(v1 - v).max() < 1e-12 * np.abs(v).max()
    assert np.abs(L1 - L).max() < 1e-12 * np.abs(L).max()


def test_spinning_ring_at_rest_is_set_turning_by_its_spin():
    # a ring of particles at rest with its centre, each spinning at 3 rad/s about z
    n = 24
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    centre = np.array([0.5, 0.5, 0.5])
    x = np.vstack([0.3 * H * np.stack([np.cos(angle), np.sin(angle), np.zeros(n)], 1) + centre, [centre]])
    v = np.zeros_like(x)
    st = stage(method="exact", rate=10.0)
    L = np.tile([0.0, 0.0, 3.0 * st.inertia], (n + 1, 1))
    spin_before = L[:, 2].sum()
    st.exchange(x, v, L, 0.01)
    tangential = (np.cross([0.0, 0.0, 1.0], x[:n] - centre) * v[:n]).sum(1)
    assert np.all(tangential > 0)  # pushed counter-clockwise, with the spin
    orbital = MASS * np.cross(x - centre, v)[:, 2].sum()
    assert orbital > 0
    assert orbital == pytest.approx(spin_before - L[:, 2].sum(), rel=1e-12)
    assert np.abs(MASS * v.sum(0)).max() < 1e-15  # the centre of mass stays put
    assert np.all(L[:, 2] < 3.0 * st.inertia)


def test_torque_never_sees_the_exchange():
    # the solver's order: torque from this substep's velocity change, then the
    # exchange. With no other forces v_after == v_before for the torque, so only
    # the exchange moves L, and orbital + spin stays what it was over many substeps.
    x, v, L = cloud(300, True, seed=6)
    st = stage(rate=50.0)
    L *= st.inertia * 10.0
    first = totals(x, v, L, st.inertia)
    for _ in range(40):
        v_before = v.copy()
        st.step(x, v_before, v, np.zeros(3), 0.005, L)
        st.exchange(x, v, L, 0.005, True)
    last = totals(x, v, L, st.inertia)
    np.testing.assert_allclose(last[0], first[0], rtol=0,
                               atol=1e-13 * (MASS * np.abs(np.cross(x, v)).sum() + np.abs(L).sum()))
    assert last[2] < first[2]
    # had the exchange's own velocity change been counted as force (the old order),
    # the torque would have added its rotation to L as well
    x2, v2, L2 = cloud(300, True, seed=6)
    L2 *= st.inertia * 10.0
    old = stage(rate=50.0)
    for _ in range(40):
        v_before = v2.copy()
        old.exchange(x2, v2, L2, 0.005, True)
        old.step(x2, v_before, v2, np.zeros(3), 0.005, L2)
    assert np.abs(totals(x2, v2, L2, st.inertia)[0] - first[0]).max() > 1e3 * np.abs(last[0] - first[0]).max()


def test_pair_terms_cancel_bit_for_bit():
    # each pair's impulse is formed from both ends with opposite signs, exactly
    x = np.array([[0.1, 0.2, 0.3], [0.1 + 0.4 * H, 0.2 + 0.1 * H, 0.3 - 0.2 * H]])
    v = np.array([[0.3, -0.2, 0.1], [-0.1, 0.4, 0.2]])
    L = np.array([[1e-7, -2e-7, 3e-7], [4e-7, 1e-7, -1e-7]])
    grid = hashgrid.build(x, H)
    offsets, neighbours = hashgrid.neighbour_pairs(grid, x, H)
    wsum = np.empty(2)
    weight_sums(x, offsets, neighbours, H, wsum)
    dv, dL = np.empty((2, 3)), np.empty((2, 3))
    spin_orbit_exchange(x, v, L, MASS, 1e-7, offsets, neighbours, H, 0.5, wsum, False, dv, dL)
    assert np.array_equal(dv[0], -dv[1]) and np.array_equal(dL[0], dL[1])
    r = x[0] - x[1]
    assert abs(np.dot(dv[0], r)) < 1e-15 * np.linalg.norm(dv[0]) * np.linalg.norm(r)  # across r only
    np.testing.assert_allclose(MASS * np.cross(r, dv[0]), -2.0 * dL[0], rtol=1e-12)
