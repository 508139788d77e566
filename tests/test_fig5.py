"""Paper Fig. 5, the spinning blob: the solver keeps its angular momentum, the feedback moves it.

The stated assumptions are checked by the experiment itself: no particle
reaches a wall (WallContact), no energy source (EnergySource: no body force,
and the kinetic energy with the spin's never rises above its start); both are
tested to fire below. The blob is free, so the solver must keep orbital + APIC
sub-cell + spin angular momentum: bounded from both sides at every frame
(docs/angular_momentum.md, "Fig. 5: where the solver's angular momentum went").
"""

import json

import numpy as np
import pytest

from foamfx.scene.model import MIN_INERTIA_FACTOR
from foamfx.solver.flip import FlipSolver
from foamfx.experiments import fig5
from foamfx.experiments.common import scene_from_dict

#: The fast tier's grid: dx = 5 cm, 2.4 cells per sigma. APIC's sub-cell term
#: (D = f (1 - f) dx^2 following the particle) is then +2 % over 2 s; from
#: dx = 3.3 cm (the experiment's RESOLUTION) on it is below 1 % (slow tier).
COARSE = 400
COARSE_TOTAL = 0.025


@pytest.fixture(scope="module")
def metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig5")
    result = fig5.run(out, quiet=True, resolution=COARSE)
    assert json.loads((out / "fig5.json").read_text())["final"] == result["final"]
    assert (out / "fig5.png").stat().st_size > 10_000
    return result


def test_the_solver_alone_keeps_the_blobs_angular_momentum(metrics):
    t = np.array(metrics["time_s"])
    assert t[0] == 0.0 and t[-1] == pytest.approx(fig5.DURATION) and len(t) == fig5.DURATION * fig5.FPS + 1
    without = {k: np.array(v) for k, v in metrics["without_feedback"].items()}
    assert without["total"][0] == 1.0
    assert np.all(np.abs(without["total"] - 1.0) <= COARSE_TOTAL)
    # the sub-cell part (3 % of L at dx = 5 cm) passes to the orbital as the blob spreads
    assert 0.02 < without["affine"][0] < 0.04 and without["affine"][-1] < 0.5 * without["affine"][0]
    assert np.all(without["retained"] >= 1.0 - 1e-3) and np.all(without["retained"] <= 1.0 + 0.05)
    # the projection removes energy, nothing adds it
    assert np.all(without["energy"] <= 1.0 + 1e-12) and without["energy"][-1] > 0.6


def _exchange_accounted(w, without, spin0):
    """What the flow gained over the run without feedback is what the exchange moved off the spins."""
    assert np.abs(w["exchanged_orbital"] + w["exchanged_spin"]).max() < 1e-9
    assert 0.0 < w["exchanged_orbital"][-1] < spin0  # spin -> flow, never more than the spins held
    assert np.all(w["retained"] >= without - 0.005)
    gain = w["retained"][-1] - without[-1]
    assert 0.5 * w["exchanged_orbital"][-1] < gain < 1.5 * w["exchanged_orbital"][-1]
    assert np.all(w["exchange_work"][1:] < 0.0)


def test_feedback_moves_spin_to_the_flow_and_keeps_the_total(metrics):
    w = {k: np.array(v) for k, v in metrics["with_feedback"].items()}
    without = np.array(metrics["without_feedback"]["retained"])
    spin0 = metrics["spin0_over_orbital0"]["with"]
    assert w["retained"][0] == 1.0 and w["total"][0] == 1.0
    # orbital + sub-cell + spin: kept from both sides at every frame
    assert np.all(np.abs(w["total"] - 1.0) <= COARSE_TOTAL)
    # the default inertia's spin holds a few % of L0; the exchange hands the flow about half of it
    assert 0.03 < spin0 < 0.1 and 0.3 * spin0 < w["exchanged_orbital"][-1] < 0.9 * spin0
    _exchange_accounted(w, without, spin0)
    assert np.all(w["retained"] >= 0.9) and np.all(w["retained"] <= without.max() + spin0)
    # no energy source: the water's energy is checked by the experiment, and the spin's energy
    # added to it stays below the start too
    assert np.all(w["energy"] <= 1.0 + fig5.ENERGY_ROUNDOFF)
    assert np.all(w["energy_with_spin"] <= 1.0 + fig5.ENERGY_ROUNDOFF) and w["energy_with_spin"][-1] > 0.6


def test_at_the_papers_inertia_the_spin_is_larger_than_the_flow_and_still_only_exchanged(metrics):
    w = {k: np.array(v) for k, v in metrics["with_feedback_paper_inertia"].items()}
    without = np.array(metrics["without_feedback"]["retained"])
    spin0 = metrics["spin0_over_orbital0"]["with_paper_inertia"]
    assert 1.1 < spin0 < 1.3  # I = m / 30: each particle with the inertia of a 0.29 m ball
    assert np.all(np.abs(w["total"] - 1.0) <= COARSE_TOTAL)
    _exchange_accounted(w, without, spin0)
    assert 0.05 < w["exchanged_orbital"][-1] < 0.2  # 10 % of L0 at dx = 5 cm: a small share of 1.2 L0
    assert np.all(w["energy"] <= 1.0 + fig5.ENERGY_ROUNDOFF)
    assert np.all(w["energy_with_spin"] <= 1.0 + fig5.ENERGY_ROUNDOFF)


def test_no_particle_reaches_a_wall(metrics):
    margin = fig5.WALL_MARGIN_CELLS * fig5.DOMAIN / COARSE
    for run in ("with", "with_paper_inertia", "without"):
        assert margin < metrics["closest_wall_m"][run] < 0.5 * fig5.DOMAIN


def test_wall_contact_stops_the_experiment():
    # the same dx in a 4 m box: the fastest particles (4 m/s) reach its walls after about 0.5 s
    with pytest.raises(fig5.WallContact, match=r"domain wall at t = 0\.[3-6]"):
        fig5.run_one(True, resolution=80, domain=4.0, frames=60)


def test_a_body_force_stops_the_experiment():
    data = fig5.scene(True, resolution=40)
    data["solver"]["gravity"] = [0.0, -9.81, 0.0]
    solver = FlipSolver(scene_from_dict(data, "fig5"))
    with pytest.raises(fig5.EnergySource, match="body force"):
        fig5._check_no_body_force(solver)
    fig5._check_no_body_force(FlipSolver(scene_from_dict(fig5.scene(True, resolution=40), "fig5")))


def _bounded(run):
    # at the smallest k the torque stage's spin holds 1e-5 of L0 but |L|^2 / 2I up to
    # 1e4 times the start (docs/angular_momentum.md, "Fig. 5"): finite, and the water's
    # own energy, the angular momentum and the exchange's net work stay bounded
    for key in ("retained", "total", "energy", "energy_with_spin", "spin"):
        assert np.isfinite(run[key]).all()
    assert np.all(run["energy"] <= 1.0 + fig5.ENERGY_ROUNDOFF) and run["energy"][-1] > 0.5
    assert np.all(run["retained"] > 0.9) and np.all(run["retained"] <= 1.25)
    assert np.all(np.abs(run["total"] - 1.0) <= COARSE_TOTAL)
    assert np.abs(run["spin"]).max() < 1e-3
    assert np.abs(run["exchanged_orbital"] + run["exchanged_spin"]).max() < 1e-9
    assert np.all(run["exchange_work"] <= 1e-12)


def test_smallest_accepted_inertia_stays_bounded_for_half_a_second():
    _bounded(fig5.run_one(True, resolution=COARSE, frames=30, inertia="scaled",
                          inertia_factor=MIN_INERTIA_FACTOR["scaled"]))


@pytest.mark.slow
@pytest.mark.parametrize("inertia", ["scaled", "paper"])
def test_smallest_accepted_inertia_stays_bounded_for_two_seconds(inertia):
    _bounded(fig5.run_one(True, resolution=COARSE, inertia=inertia, inertia_factor=MIN_INERTIA_FACTOR[inertia]))


@pytest.mark.slow
@pytest.mark.parametrize("resolution", [fig5.RESOLUTION, 800])
@pytest.mark.parametrize("feedback", [False, True])
def test_total_angular_momentum_within_one_percent_at_three_resolutions(resolution, feedback):
    """dx = 3.3 and 2.5 cm here, 5 cm in the fast tier: the flow keeps its angular momentum
    (0.9 <= retained <= 1.02), with the spins the total within 1 %, no energy source, no wall."""
    run = fig5.run_one(feedback, resolution=resolution)
    assert run["total"][0] == 1.0 and run["retained"][0] == 1.0
    assert np.all(np.abs(run["total"] - 1.0) <= 0.01)
    assert np.all(run["retained"] >= 0.9) and np.all(run["retained"] <= 1.02)
    assert np.all(run["energy"] <= 1.0 + fig5.ENERGY_ROUNDOFF) and run["energy"][-1] > 0.8
    assert run["closest_wall_m"] > fig5.WALL_MARGIN_CELLS * fig5.DOMAIN / resolution
    if feedback:
        assert np.all(run["energy_with_spin"] <= 1.0 + fig5.ENERGY_ROUNDOFF)
        assert np.all(run["exchange_work"][1:] < 0.0)


@pytest.mark.slow
def test_at_the_papers_inertia_the_total_is_kept_within_one_percent():
    run = fig5.run_one(True, inertia="paper")
    without = fig5.run_one(False)["retained"]
    assert np.all(np.abs(run["total"] - 1.0) <= 0.01)
    _exchange_accounted(run, without, run["spin0_over_orbital0"])
    assert np.all(run["energy"] <= 1.0 + fig5.ENERGY_ROUNDOFF)
    assert run["closest_wall_m"] > fig5.WALL_MARGIN_CELLS * fig5.DOMAIN / fig5.RESOLUTION
