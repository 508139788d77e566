"""Pre-flight (issue 14 item 2): memory and disk estimated before anything is allocated.

The byte counts come from measurement (``python -m benchmarks preflight``);
these tests check that the estimates match what a real run stores, bounded
from both sides, and that a run that cannot fit is refused in one line
naming what it needs and what the machine has.
"""

import shutil
import time

import numpy as np
import pytest

from foamfx.io import cache
from foamfx.solver import preflight
from foamfx.cli.main import main
from foamfx.scene.model import load

SCENE = """\
[scene]
name = "preflight"
frames = [1, 2]

[domain]
resolution = {resolution}

[angular]
enabled = false

[[fluids]]
volume = {volume}
"""
BOX = '{ shape = "box", center = [0.5, 0.25, 0.5], size = [1.0, 0.5, 1.0] }'
SPHERE = '{ shape = "sphere", center = [0.5, 0.5, 0.5], radius = 0.3 }'


def scene_file(tmp_path, resolution=8, volume=BOX, extra="", name="scene.toml"):
    path = tmp_path / name
    path.write_text(SCENE.format(resolution=resolution, volume=volume) + extra)
    return path


def run_cli(capsys, *args):
    status = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, err.strip().splitlines()


def test_resolution_2048_is_refused_before_allocating(tmp_path, capsys):
    scene = scene_file(tmp_path, resolution=2048)
    started = time.perf_counter()
    status, lines = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert time.perf_counter() - started < 10.0  # refused, not a 64 GiB numpy allocation
    assert status == 2 and len(lines) == 1, lines
    line = lines[0]
    assert str(scene) in line and "domain.resolution" in line and "memory" in line
    need = preflight.estimate(load(scene))
    assert need.cells == 2048 ** 3
    available, total = preflight.available_memory()
    assert f"{need.memory / 2**30:.3g} GiB" in line and f"{available / 2**30:.3g} GiB" in line
    assert need.memory > total  # more than the whole machine, not only more than is free now
    assert not (tmp_path / "out").exists()
    # run refuses it the same way
    status, lines = run_cli(capsys, "run", scene, "--out", tmp_path / "out", "--quiet")
    assert status == 2 and len(lines) == 1 and "memory" in lines[0], lines


def test_force_skips_the_memory_and_disk_checks_but_not_the_scene_checks(tmp_path):
    huge = load(scene_file(tmp_path, resolution=2048))
    with pytest.raises(Exception, match="memory"):
        preflight.check(huge, tmp_path / "out")
    assert preflight.check(huge, tmp_path / "out", force=True) == []
    empty = tmp_path / "empty.toml"
    empty.write_text('[scene]\nname = "empty"\n')
    with pytest.raises(Exception, match="no water to simulate"):
        preflight.check(load(empty), tmp_path / "out", force=True)


def test_a_cache_larger_than_the_free_disk_is_refused(tmp_path, capsys):
    scene = scene_file(tmp_path, resolution=64, extra="", name="long.toml")
    scene.write_text(scene.read_text().replace("frames = [1, 2]", "frames = [0, 999999]"))
    need = preflight.estimate(load(scene))
    free = preflight.free_disk(tmp_path)
    assert need.disk > free and need.memory < preflight.available_memory()[0]
    status, lines = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert status == 2 and len(lines) == 1, lines
    assert "scene.frames" in lines[0] and "disk" in lines[0] and f"{free / 2**30:.3g} GiB free" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("volume, resolution", [(BOX, 8), (BOX, 16), (SPHERE, 16), (SPHERE, 24)])
def test_particle_and_disk_estimates_match_a_real_run(tmp_path, capsys, volume, resolution):
    scene = scene_file(tmp_path, resolution=resolution, volume=volume)
    need = preflight.estimate(load(scene))
    status, _ = run_cli(capsys, "sim", scene, "--out", tmp_path / "out", "--quiet")
    assert status == 0
    water = cache.open(tmp_path / "out" / "water")
    seeded = len(water[1]["id"])
    # a box on cell faces seeds exactly; a sphere to within its staircase
    assert 0.85 * seeded <= need.particles <= 1.15 * seeded, (need.particles, seeded)
    # frames are compressed (docs/cache_format.md): the uncompressed size is the estimate's upper bound
    for f in water.frames:
        frame_bytes = water.path(f).stat().st_size
        count = water[f].count
        assert 0.1 * count * preflight.DISK_BYTES_PER_PARTICLE < frame_bytes <= count * preflight.DISK_BYTES_PER_PARTICLE + 4096
    checkpoints = list((tmp_path / "out" / "water" / "checkpoints").glob("state_*.npz"))
    size = checkpoints[-1].stat().st_size
    assert need.checkpoint * 0.95 < size < need.checkpoint * 1.05 + 8192, (size, need.checkpoint)


_PEAK_AFTER_WARM_RUN = """
import sys
from foamfx.cli.main import main
warm, scene, out = sys.argv[1:]
assert main(["sim", warm, "--out", out + ".warm", "--quiet"]) == 0
with open("/proc/self/clear_refs", "w") as f:  # Linux: "5" resets the peak resident set (VmHWM)
    f.write("5")
status = main(["sim", scene, "--out", out, "--quiet"])
print(next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM:")))
sys.exit(status)
"""


def _peak_rss_of_sim(scene, out, warm):
    """Peak resident memory (bytes) of ``foamfx sim SCENE`` in a process of its own, measured after a
    first run of ``warm`` in the same process has loaded every kernel: the peak of loading them
    (LLVM's memory, which a fresh cache can make larger than a small run's data) is not counted."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _PEAK_AFTER_WARM_RUN, str(warm), str(scene), str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return int(done.stdout.split()[-1]) * 1024  # VmHWM is in KiB


def test_the_memory_estimate_follows_what_a_real_run_uses(tmp_path):
    """Measured, not restated: the estimate's growth from a small to a larger tank matches the
    growth of a real run's peak memory, and the estimate is never below what the run used."""
    small, large = scene_file(tmp_path, resolution=12, name="small.toml"), scene_file(tmp_path, resolution=32)
    rss = {s: _peak_rss_of_sim(s, tmp_path / s.stem, warm=small) for s in (small, large)}
    need = {s: preflight.estimate(load(s)).memory for s in (small, large)}
    grown_rss, grown_estimate = rss[large] - rss[small], need[large] - need[small]
    assert grown_rss > 20 << 20, rss  # 32^3 cells and 131 k particles: a difference the estimate must see
    assert 0.7 * grown_rss <= grown_estimate <= 2.5 * grown_rss, (grown_estimate, grown_rss)
    assert need[large] >= rss[large] * 0.8, (need[large], rss[large])


def test_machine_figures_are_real():
    available, total = preflight.available_memory()
    meminfo = dict(line.split(":", 1) for line in open("/proc/meminfo"))
    kib = {k: int(v.split()[0]) * 1024 for k, v in meminfo.items() if v.strip().endswith("kB")}
    assert 0 < available <= total
    assert total == pytest.approx(kib["MemTotal"], rel=0.05)  # another source than the one preflight reads
    touched = np.ones(1 << 27)  # 1 GiB written: the memory a run may still ask for drops with it
    assert preflight.available_memory()[0] < available - (512 << 20)
    del touched
    # a folder still to be made is on the file system of its nearest existing ancestor
    assert preflight.free_disk("/nonexistent/deeper/still") == pytest.approx(shutil.disk_usage("/").free, rel=0.01)


def test_force_starts_over_but_still_checks_and_no_preflight_skips_the_check(tmp_path, capsys):
    """--force means start over; only --no-preflight runs past the memory / disk estimate, and a
    run refused by the check leaves the cache already there alone."""
    small = scene_file(tmp_path, resolution=8, name="small.toml")
    status, lines = run_cli(capsys, "sim", small, "--out", tmp_path / "out", "--quiet", "--no-preflight",
                            "--frames", "1:2")
    assert status == 0 and (tmp_path / "out" / "water" / "frame_000002.npz").exists(), lines
    huge = scene_file(tmp_path, resolution=2048)
    for command in ("sim", "run"):
        status, lines = run_cli(capsys, command, huge, "--out", tmp_path / "out", "--quiet", "--force")
        assert status == 2 and len(lines) == 1, lines
        assert "domain.resolution" in lines[0] and "memory" in lines[0] and "--no-preflight" in lines[0]
        assert (tmp_path / "out" / "water" / "frame_000002.npz").exists()  # not discarded
    # the scene checks still apply with --no-preflight
    empty = tmp_path / "empty.toml"
    empty.write_text('[scene]\nname = "empty"\n')
    status, lines = run_cli(capsys, "sim", empty, "--out", tmp_path / "e", "--quiet", "--no-preflight")
    assert status == 2 and "no water to simulate" in lines[0], lines
