"""Foam birth on simulated shots: the rest tank, the dam break's front, two water resolutions.

The water caches are simulated here (small presets) and their ``acceleration``
rewritten as the frame acceleration by id (tests/foam_helpers.py), the d the
foam pass is designed for.
"""

import time

import numpy as np
import pytest

from foamfx.io import cache as cache_io

from foam_helpers import births_per_frame, foam_pass, shot_water
from helpers import SCENES

#: the dam break before its front reaches the far wall (x = 1 m at ~0.27 s, frame 9 at 30 fps)
RUN_OUT = {"domain.resolution": "24", "scene.frames": "[1, 9]"}


def test_the_rest_tank_births_no_foam(tmp_path_factory, tmp_path):
    scene, water_dir = shot_water(tmp_path_factory, "water_box_rest.toml", "tiny")
    water = cache_io.open(water_dir)
    # the stated assumption: the water is still (its d is far below gamma and the auto floor)
    assert max(float(water[f]["acceleration"].max()) for f in water.frames) < 0.5
    for name, kwargs in (("fixed", {}), ("auto", {"auto": True})):
        foam = foam_pass(scene, water_dir, tmp_path / name, **kwargs)
        assert foam.frames == water.frames
        assert all(n == 0 for n in births_per_frame(foam.folder).values())
        assert all(len(foam[f]["id"]) == 0 for f in foam.frames)
    assert foam.manifest["auto"]["gamma"] == pytest.approx(1.0)  # the floor auto_gamma_min
    # the control: the same still water with every threshold at zero does birth foam (so "no foam"
    # above is the thresholds' doing, not a birth stage that births nothing)
    control = foam_pass(scene, water_dir, tmp_path / "control", gamma=0.0,
                        sets=("foam.birth.weber_min=0.0", "foam.birth.weber_max=1e-9"))
    assert sum(births_per_frame(control.folder).values()) > 100


def test_dam_break_births_concentrate_at_the_front_not_in_the_reservoir(tmp_path_factory, tmp_path):
    scene, water_dir = shot_water(tmp_path_factory, "dam_break.toml", "run_out", run_out=RUN_OUT)
    foam = foam_pass(scene, water_dir, tmp_path / "foam")
    water = cache_io.open(water_dir)
    band = 0.15  # m behind the front
    births = front = reservoir = 0
    water_all = water_front = water_reservoir = 0
    for f in foam.frames:
        x = foam[f]["position"][foam[f]["birth_frame"] == f]
        wx = water[f]["position"][:, 0]
        x_front = np.quantile(wx, 0.999)
        births += len(x)
        front += int((x[:, 0] > x_front - band).sum())
        reservoir += int((x[:, 0] < 0.25).sum())  # the back half of the initial column
        if len(x):
            water_all += len(wx)
            water_front += int((wx > x_front - band).sum())
            water_reservoir += int((wx < 0.25).sum())
    assert births > 1000
    front_share, water_share = front / births, water_front / water_all
    print(f"front share {front_share:.3f} (water there {water_share:.3f}), "
          f"reservoir share {reservoir / births:.4f} (water there {water_reservoir / water_all:.3f})")
    assert front_share > 0.4 and front_share > 3.0 * water_share
    assert water_reservoir / water_all > 0.3 and reservoir / births < 0.01


@pytest.mark.slow  # ~35 s: simulates the dam break at 64^3
def test_birth_counts_do_not_depend_on_the_water_resolution(tmp_path_factory, tmp_path):
    t0 = time.perf_counter()
    # the collapse and run-out until the front meets the far wall (frame 9) and starts up it; later
    # the water itself differs: at 64^3 the run-up sheet climbs higher (0.74 m against 0.51 m at
    # frame 13) and, seen by the camera, covers up to twice the area
    frames = "[1, 11]"
    counts, fast = {}, {}
    for res in (32, 64):
        scene, water_dir = shot_water(tmp_path_factory, "dam_break.toml", f"r{res}",
                                      **{f"r{res}": {"domain.resolution": str(res), "scene.frames": frames}})
        foam = foam_pass(scene, water_dir, tmp_path / f"r{res}")
        counts[res] = births_per_frame(foam.folder)
        water = cache_io.open(water_dir)
        gamma = foam.manifest["parameters"]["birth"]["gamma"]
        fast[res] = {f: float(((water[f]["acceleration"] > gamma)
                               & (np.linalg.norm(water[f]["velocity"], axis=1) > 0.5)).mean())
                     for f in water.frames}
    n_water = {res: len(cache_io.open(tmp_path_factory.getbasetemp() / "foam_shots" / f"dam_break_r{res}_d"
                                      / "water")[1]["id"]) for res in (32, 64)}
    assert n_water[64] > 7 * n_water[32]  # eight times the particles
    ratios = []
    for f in counts[32]:
        # the stated assumption: the two waters agree (fast, accelerated share within 20 %)
        if fast[32][f] > 0.02:
            assert fast[64][f] == pytest.approx(fast[32][f], rel=0.20)
        if min(counts[32][f], counts[64][f]) >= 100:
            ratios.append(counts[64][f] / counts[32][f])
    print(f"births per frame 32^3 {list(counts[32].values())}, 64^3 {list(counts[64].values())}; "
          f"ratios {np.round(ratios, 2).tolist()}; {time.perf_counter() - t0:.1f} s")
    assert len(ratios) >= 7
    assert all(0.75 <= r <= 1.25 for r in ratios)
    total = sum(counts[64].values()) / sum(counts[32].values())
    assert 0.8 < total < 1.25
