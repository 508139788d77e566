"""Paper Fig. 9: foam on a wave (Eq. 17) with and without angular momentum."""

import json

import numpy as np
from PIL import Image

from foamfx.cli.main import build_parser
from foamfx.experiments import fig9


def test_angular_momentum_spreads_the_foam_along_the_wave_and_spins_it(tmp_path):
    metrics = fig9.run(tmp_path, quiet=True, frames=45)
    summary = metrics["summary"]
    c = summary["clumping"]
    assert abs(c["with"] - 1.0) < abs(c["without"] - 1.0)  # closer to a random pattern
    assert c["without"] < 0.85 < c["with"]
    e = summary["rotational_energy_J"]
    assert e["with"] > 1.5 * e["without"] > 0.0
    # the experiment's assumptions: same start, nothing lost, base advection keeps foam on the line
    assert metrics["with"]["clumping"][0] == metrics["without"]["clumping"][0]
    assert metrics["initial"]["clumping"] < 0.8  # the foam starts in clumps
    assert max(metrics["without"]["spread_m"]) < 0.05
    assert summary["spread_m"]["with"] > summary["spread_m"]["without"]
    assert metrics["water_particles"] == 100 and metrics["foam_particles"] == 5000
    assert len(metrics["time_s"]) == 46 and len(metrics["with"]["clumping"]) == 46
    data = json.loads((tmp_path / "fig9.json").read_text())
    assert data["summary"] == json.loads(json.dumps(summary))
    with Image.open(tmp_path / "fig9.png") as im:
        assert im.format == "PNG" and im.size[0] > 800 and np.asarray(im).std() > 10


def test_fig9_is_a_validate_experiment():
    args = build_parser().parse_args(["validate", "fig9", "--out", "somewhere"])
    assert args.experiment == "fig9"


def test_the_foam_count_is_conserved_and_the_wave_obeys_eq17():
    times, rows, foam, water = fig9.run_one(fig9.ALPHA, frames=6)
    assert len(foam) == fig9.FOAM and np.isfinite(foam.x).all()
    t = times[-1]
    x0 = np.arange(fig9.WATER) * fig9.SPACING
    x = x0 + fig9.V0X * t
    y = fig9.Y0 * np.sin(2 * np.pi * x / fig9.LAMBDA0) * np.cos(2 * np.pi * fig9.F0 * t)
    np.testing.assert_allclose(water.x[:, 0], x, atol=1e-12)
    np.testing.assert_allclose(water.x[:, 1], y, atol=1e-12)
    assert np.all(np.abs(water.omega[:, 2]) <= fig9.OMEGA_MAX) and np.ptp(water.omega[:, 2]) > fig9.OMEGA_MAX


def test_without_angular_momentum_the_foam_rides_the_wave_with_the_water():
    # alpha = 0: base advection only. Every water particle moves along x at V0X, so the Shepard
    # base velocity of foam with water near it is V0X along x, exactly; with Eq. (15) (alpha = 10)
    # the foam also turns with the water's omega and leaves that pure translation
    rng = np.random.default_rng(fig9.SEED)
    rng.uniform(-fig9.OMEGA_MAX, fig9.OMEGA_MAX, fig9.WATER)  # the spins, drawn first as run_one does
    start = fig9.initial_foam(np.arange(fig9.WATER) * fig9.SPACING, rng).x.copy()
    frames = 6
    moved = {}
    for alpha in (0.0, fig9.ALPHA):
        _, rows, foam, _ = fig9.run_one(alpha, frames=frames)
        moved[alpha] = foam.x[:, 0] - start[:, 0]
    carried = foam.foam_type != 0  # foam with water within h (spray has none)
    assert carried.mean() > 0.9
    np.testing.assert_allclose(np.median(moved[0.0]), fig9.V0X * frames / fig9.FPS, rtol=1e-9)
    assert np.abs(moved[fig9.ALPHA] - moved[0.0])[carried].mean() > 1e-3  # m: Eq. (15) moved it
    assert rows[-1]["rotational_energy_J"] > 0.0
