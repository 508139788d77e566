"""Paper Fig. 5, the spinning blob: spin feedback keeps the rotation without adding any.

The stated assumptions are checked: no particle reaches a wall (the run
raises WallContact otherwise, tested below), no energy source (the kinetic
energy never rises above its start), and the exchange between spin and flow
moves angular momentum without making any.
"""

import json

import numpy as np
import pytest

from foamfx.scene import MIN_INERTIA_FACTOR
from foamfx.validate import fig5


@pytest.fixture(scope="module")
def metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig5")
    result = fig5.run(out, quiet=True)
    assert json.loads((out / "fig5.json").read_text())["final"] == result["final"]
    assert (out / "fig5.png").stat().st_size > 10_000
    return result


def test_feedback_keeps_the_rotation_within_bounds_at_every_frame(metrics):
    t = np.array(metrics["time_s"])
    assert t[0] == 0.0 and t[-1] == pytest.approx(fig5.DURATION) and len(t) == fig5.DURATION * fig5.FPS + 1
    with_fb = metrics["with_feedback"]
    retained = np.array(with_fb["retained"])
    assert retained[0] == 1.0
    assert np.all(retained >= 0.9) and np.all(retained <= 1.02)
    without = np.array(metrics["normalised_angular_momentum"]["without"])
    # the plain particle fluid loses rotation (paper Fig. 5b); the spin gives some back
    assert without[-1] < 0.92
    assert retained[-1] > without[-1] + 0.01


def test_feedback_makes_no_angular_momentum_and_no_energy(metrics):
    w = {k: np.array(v) for k, v in metrics["with_feedback"].items()}
    # what the exchange gave the flow it took from the spins, at every frame
    assert np.abs(w["exchanged_orbital"] + w["exchanged_spin"]).max() < 1e-9
    assert w["exchanged_orbital"][-1] > 0.05  # and it did give: spin -> flow
    # orbital + spin never rises above its start: no source of rotation (the FLIP
    # solver itself loses some, see the run without feedback)
    assert np.all(w["total"] <= 1.0 + 1e-9) and w["total"][-1] > 0.85
    # the kinetic energy never rises above its start, with or without the spin's
    assert np.all(w["energy"] <= 1.0 + 1e-12) and np.all(w["energy_with_spin"] <= 1.0 + 1e-12)
    # the exchange's net work on flow + spin is negative at every frame
    assert np.all(w["exchange_work"][1:] < 0.0)


def test_no_particle_reaches_a_wall(metrics):
    margin = fig5.WALL_MARGIN_CELLS * fig5.DOMAIN / fig5.RESOLUTION
    for run in ("with", "without"):
        assert metrics["closest_wall_m"][run] > margin


def test_wall_contact_stops_the_experiment():
    # the same dx in a 4 m box: the fastest particles (4 m/s) reach its walls after about 0.5 s
    with pytest.raises(fig5.WallContact, match=r"domain wall at t = 0\.[3-6]"):
        fig5.run_one(True, resolution=80, domain=4.0, frames=60)


def _bounded(run):
    assert np.isfinite(run["retained"]).all()
    assert np.all(run["energy"] <= 1.0 + 1e-12)
    assert np.all(run["retained"] > 0.8) and np.all(run["retained"] <= 1.02)
    assert np.abs(run["exchanged_orbital"] + run["exchanged_spin"]).max() < 1e-9
    assert np.all(run["exchange_work_flow"] <= 1e-12)


def test_smallest_accepted_inertia_stays_bounded_for_half_a_second():
    _bounded(fig5.run_one(True, frames=30, inertia="scaled", inertia_factor=MIN_INERTIA_FACTOR["scaled"]))


@pytest.mark.slow
@pytest.mark.parametrize("inertia", ["scaled", "paper"])
def test_smallest_accepted_inertia_stays_bounded_for_two_seconds(inertia):
    _bounded(fig5.run_one(True, inertia=inertia, inertia_factor=MIN_INERTIA_FACTOR[inertia]))
