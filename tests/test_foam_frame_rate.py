"""The foam pass does not depend on the frame rate: births per second and lifespans at 30 and 60 fps.

The same dam break simulated at 30 fps with 2 water substeps a frame and at 60
fps with 1, so both caches hold the same water motion (one substep of 1/60 s)
and differ only in how often a frame is written. The foam pass's rates are per
second (births: rate * Phi * A * frame_dt; lifespans: seconds), so the two
passes must agree within their noise.
"""

import numpy as np
import pytest

from foamfx.io import cache as cache_io
from foamfx.solver.simulate import simulate

from foam_helpers import foam_pass, scene_file

DURATION = 0.2  # s
#: the water at one 1/60 s substep either way; more foam than the tiny preset's for a small noise
COMMON = {"domain.resolution": "16", "solver.cfl": "50.0", "foam.birth.rate": "1.0e6",
          "foam.nodes": "[160, 120]", "foam.dissolution.lifespan_min": "0.3",
          "foam.dissolution.lifespan_max": "0.6", "foam.dissolution.momentum_gain": "0.5"}


def shot(root, fps):
    substeps = int(round(60 / fps))
    frames = int(round(DURATION * fps)) + 1
    scene = scene_file(root, "dam_break.toml", f"dam_{int(fps)}.toml", fps={
        **COMMON, "scene.fps": str(fps), "scene.frames": f"[1, {frames}]",
        "solver.min_substeps": str(substeps), "solver.max_substeps": str(substeps)})
    simulate(scene, root / f"w{int(fps)}", preset="fps", quiet=True)
    return scene, root / f"w{int(fps)}" / "water"


def test_births_per_second_and_lifespans_do_not_depend_on_the_frame_rate(tmp_path):
    # births are rate * Phi * A * frame_dt per frame, so born * fps is the birth rate at that
    # frame's time: compared at the times both frame rates sample. (Summed over the shot, the
    # counts differ by the right-endpoint rule on a rate that rises fast in the collapse: 28.9 k
    # against 26.2 k here, (dt / 2) (rate(T) - rate(0)) each, not a frame-rate dependence.)
    # Lifespans are seconds: the cohort born at t = 0.1 s, seen at 0.2 s, has lost the same.
    results = {}
    for fps in (30.0, 60.0):
        scene, water = shot(tmp_path, fps)
        w = cache_io.open(water)
        substeps = {w[f].meta.get("substeps") for f in w.frames[1:]}
        assert substeps == {int(round(60 / fps))}, substeps  # the same water substep in both
        foam = foam_pass(scene, water, tmp_path / f"f{int(fps)}", preset="fps")
        by_time = {round(foam[f].meta["time"] * 30.0): f for f in foam.frames
                   if abs(foam[f].meta["time"] * 30.0 - round(foam[f].meta["time"] * 30.0)) < 1e-6}
        rate = sum(int(foam[by_time[k]].meta["born"]) * fps for k in range(2, 7))
        last = foam[by_time[6]]
        cohort = last["birth_frame"] == by_time[3]  # born at t = 0.1 s
        born = int(foam[by_time[3]].meta["born"])
        results[fps] = {"rate": rate, "cohort_born": born, "survived": cohort.sum() / born,
                        "lifespan": float(last["lifespan"][cohort].mean())}
    print(results)
    a, b = results[30.0], results[60.0]
    assert a["rate"] > 5e5  # births per second summed over 5 times: ~30 k births at 30 fps
    assert b["rate"] == pytest.approx(a["rate"], rel=0.03)
    assert b["cohort_born"] > 1000 and a["survived"] > 0.5
    assert b["survived"] == pytest.approx(a["survived"], rel=0.03)
    assert b["lifespan"] == pytest.approx(a["lifespan"], rel=0.03)
