"""foamfx.farm on a real distributed.LocalCluster (2 process workers): same files as a serial run.

One tiny dam break (tests/scenes/farm_tiny.toml) is simulated and foamed once
per module; every test copies the shot it writes into.
"""

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import pyopenvdb as vdb  # noqa: E402
from pxr import Sdf, Usd  # noqa: E402

from foamfx.io.cache import open as open_cache  # noqa: E402
from foamfx.cli.main import main as foamfx_main  # noqa: E402
from exporters.layout import usd_frame_path, vdb_frame_path  # noqa: E402
from foamfx.farm import wedge as wedges  # noqa: E402
from foamfx.render import output  # noqa: E402
from foamfx.render.job import read_png  # noqa: E402

SCENE = Path(__file__).parent / "scenes" / "farm_tiny.toml"
FRAMES = list(range(1, 9))


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A simulated water cache and one foam pass over it (OUT/water, OUT/foam)."""
    out = tmp_path_factory.mktemp("farm") / "shot"
    assert foamfx_main(["sim", str(SCENE), "--out", str(out), "--quiet"]) == 0
    assert foamfx_main(["foam", str(SCENE), "--water", str(out), "--out", str(out), "--quiet"]) == 0
    foam = open_cache(out / "foam")
    assert foam.frames == FRAMES and len(foam[FRAMES[-1]]["id"]) > 100  # foam to draw and export
    return out


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  env={"NUMBA_NUM_THREADS": "1"}) as c:
        yield c


def _copy(shot, tmp_path, name):
    dest = tmp_path / name
    shutil.copytree(shot / "water", dest / "water")
    shutil.copytree(shot / "foam", dest / "foam")
    return dest


def _usd_values(out):
    """{(prim path, attribute, frame): value as an array} of every attribute of the root stage."""
    stage = Usd.Stage.Open(str(out / "usd" / "foamfx.usda"))
    assert stage
    values = {}
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            for t in FRAMES:
                v = attr.Get(t)
                if isinstance(v, Sdf.AssetPath):  # the resolved path names the shot folder
                    v = v.path
                if v is not None:
                    values[(str(prim.GetPath()), attr.GetName(), t)] = np.asarray(v)
    return values


def _vdb_grids(path):
    grids, meta = vdb.readAll(str(path))
    dense = {}
    for g in grids:
        if g.activeVoxelCount() == 0:  # e.g. the foam of frame 1, before any is born
            dense[g.name] = (None, np.zeros(0), 0, dict(g.metadata))
            continue
        lo, hi = g.evalActiveVoxelBoundingBox()
        shape = tuple(int(b - a + 1) for a, b in zip(lo, hi)) + ((3,) if g.valueTypeName == "vec3s" else ())
        values = np.zeros(shape, np.float32)
        g.copyToArray(values, ijk=lo)
        dense[g.name] = (tuple(lo), values, g.activeVoxelCount(), dict(g.metadata))
    return dense, dict(meta)


def _assert_exports_equal(serial, farm):
    a, b = _usd_values(serial), _usd_values(farm)
    assert a.keys() == b.keys()
    primvars = {k[1] for k in a if k[1].startswith("primvars:")}
    assert {"primvars:omega", "primvars:id", "primvars:lifespan"} <= primvars  # the default [export] attributes
    assert {k[2] for k in a} == set(FRAMES)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=str(key))
    for f in FRAMES:
        assert usd_frame_path(farm, f).exists()
        grids_a, meta_a = _vdb_grids(vdb_frame_path(serial, f))
        grids_b, meta_b = _vdb_grids(vdb_frame_path(farm, f))
        assert meta_a == meta_b and grids_a.keys() == grids_b.keys() and len(grids_a) >= 3
        for name in grids_a:
            lo_a, va, na, ma = grids_a[name]
            lo_b, vb, nb, mb = grids_b[name]
            assert (lo_a, na, ma) == (lo_b, nb, mb), name
            np.testing.assert_array_equal(va, vb, err_msg=f"frame {f} {name}")


@pytest.fixture(scope="module")
def serial_export(shot, tmp_path_factory):
    out = _copy(shot, tmp_path_factory.mktemp("serial"), "shot")
    assert foamfx_main(["export", str(out), "--quiet"]) == 0
    return out


def test_export_on_two_workers_equals_serial(shot, serial_export, cluster, tmp_path):
    farm = _copy(shot, tmp_path, "farm")
    assert foamfx_main(["export", str(farm), "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    _assert_exports_equal(serial_export, farm)


def test_worker_killed_mid_export_still_completes_with_the_serial_files(shot, serial_export, cluster, tmp_path):
    farm = _copy(shot, tmp_path, "farm")
    client = distributed.Client(cluster, set_as_default=False)
    pids = client.run(os.getpid)
    killed = {}

    def kill_a_busy_worker():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            busy = [w for w, keys in client.processing().items() if any("export" in str(k) for k in keys)]
            done = sum(usd_frame_path(farm, f).exists() for f in FRAMES)
            if busy and done >= 1:
                killed["frames_done"] = done
                killed["worker"] = busy[0]
                os.kill(pids[busy[0]], signal.SIGKILL)
                return
            time.sleep(0.005)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    try:
        code = foamfx_main(["export", str(farm), "--quiet", "--scheduler", cluster.scheduler_address])
    finally:
        killer.join()
    try:
        assert killed, "no worker was busy with an export task"
        assert killed["frames_done"] < len(FRAMES)  # the kill came before the export was done
        assert code == 0
        _assert_exports_equal(serial_export, farm)
        assert not list((farm / "usd" / "frames").glob(".*tmp*")) and not list((farm / "vdb").glob(".*tmp*"))
        client.wait_for_workers(2, timeout=60)  # the nanny brought the killed worker back
        assert pids[killed["worker"]] not in client.run(os.getpid).values()
    finally:
        client.close()


RENDER = ["--size", "96x64", "--quiet"]


def test_render_on_two_workers_is_byte_identical_to_serial(shot, cluster, tmp_path):
    serial, farm = tmp_path / "serial", tmp_path / "farm"
    assert foamfx_main(["render", str(shot), "--out", str(serial)] + RENDER) == 0
    assert foamfx_main(["render", str(shot), "--out", str(farm), "--scheduler", cluster.scheduler_address]
                       + RENDER) == 0
    names = sorted(p.name for p in serial.glob("*.png"))
    assert names == sorted(p.name for p in farm.glob("*.png"))
    assert len(names) == len(FRAMES) + 1  # frames and the contact sheet
    for name in names:
        assert (serial / name).read_bytes() == (farm / name).read_bytes(), name
    assert read_png(serial / "frame_000008.png").std() > 0  # something was drawn
    assert (farm / "preview.mp4").stat().st_size > 0
    # a second run keeps the PNGs (same settings); other settings re-render them
    before = (farm / "frame_000004.png").stat().st_mtime_ns
    assert foamfx_main(["render", str(shot), "--out", str(farm), "--workers", "1"] + RENDER) == 0
    assert (farm / "frame_000004.png").stat().st_mtime_ns == before
    assert foamfx_main(["render", str(shot), "--out", str(farm), "--size", "48x32", "--quiet", "--no-video"]) == 0
    assert read_png(farm / "frame_000004.png").shape == (32, 48, 3)


def test_a_failed_frame_is_named_on_one_line_and_the_others_stay_valid(shot, cluster, tmp_path, capsys):
    broken = _copy(shot, tmp_path, "broken")
    (broken / "water" / "frame_000005.npz").write_bytes(b"not a zip file")
    out = tmp_path / "r"
    code = foamfx_main(["render", str(broken), "--out", str(out), "--scheduler", cluster.scheduler_address]
                       + RENDER)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("foamfx: error: render frame 5: ") and "frame_000005" in err[0]
    assert sorted(int(p.stem[6:]) for p in out.glob("frame_*.png")) == [f for f in FRAMES if f != 5]
    for p in out.glob("frame_*.png"):
        assert read_png(p).shape == (64, 96, 3)


def test_unreachable_scheduler_exits_2_with_one_line(shot, tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "foamfx", "render", str(shot), "--out", str(tmp_path / "r"),
                        "--scheduler", f"tcp://127.0.0.1:{port}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"foamfx: error: --scheduler tcp://127.0.0.1:{port}: ")
    assert time.monotonic() - t0 < 60
    assert not (tmp_path / "r").exists()


WEDGE = ["--size", "96x64", "--quiet", "--set", "foam.alpha=0,10"]


@pytest.fixture(scope="module")
def cluster_wedge(shot, cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("wedge") / "wedge"
    code = foamfx_main(["wedge", str(SCENE), "--water", str(shot), "--out", str(out)] + WEDGE
                       + ["--set", "foam.birth.gamma=1.5,3", "--scheduler", cluster.scheduler_address])
    assert code == 0
    return out


def test_two_by_two_wedge_on_the_cluster(cluster_wedge):
    out = cluster_wedge
    table = json.loads((out / wedges.TABLE_JSON).read_text())
    rows = table["wedges"]
    assert [r["settings"] for r in rows] == [
        {"foam.motion.alpha": a, "foam.birth.gamma": g} for a in ("0", "10") for g in ("1.5", "3")]
    sheet = read_png(out / wedges.SHEET_NAME)
    for r in rows:
        manifest = json.loads((Path(r["foam_dir"]) / "manifest.json").read_text())
        params = manifest["parameters"]
        assert params["motion"]["alpha"] == float(r["settings"]["foam.motion.alpha"])
        assert params["birth"]["gamma"] == float(r["settings"]["foam.birth.gamma"])
        foam = open_cache(r["foam_dir"])
        assert foam.frames == FRAMES
        assert r["foam_count_final"] == len(foam[FRAMES[-1]]["id"]) > 0
        assert r["foam_count_final"] == manifest["diagnostics"][str(FRAMES[-1])]["count"]
        energies = [d["rotational_energy_J"] for d in manifest["diagnostics"].values()]
        assert r["rotational_energy_mean_J"] == pytest.approx(np.mean(energies), rel=1e-12)
        # its panel on the sheet is its own last frame with its label drawn on it
        x, y, w, h = r["panel"]
        panel = read_png(Path(r["render_dir"]) / f"frame_{FRAMES[-1]:06d}.png")
        np.testing.assert_array_equal(sheet[y:y + h, x:x + w], output.draw_label(panel, r["label"]))
        assert r["label"] == f"alpha={r['settings']['foam.motion.alpha']} gamma={r['settings']['foam.birth.gamma']}"
    assert sheet.shape == (2 * 64 + 3 * wedges.GAP, 2 * 96 + 3 * wedges.GAP, 3)
    assert len({(r["panel"][0], r["panel"][1]) for r in rows}) == 4
    # a lower gamma (more candidate foam) never gives less foam at the same alpha
    by = {(r["settings"]["foam.motion.alpha"], r["settings"]["foam.birth.gamma"]): r for r in rows}
    for a in ("0", "10"):
        assert by[(a, "1.5")]["foam_count_peak"] >= by[(a, "3")]["foam_count_peak"]
    with open(out / wedges.TABLE_CSV, newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == 4
    assert [int(c["foam_count_final"]) for c in csv_rows] == [r["foam_count_final"] for r in rows]
    assert (out / wedges.VIDEO_NAME).stat().st_size > 0


def test_wedge_key_names_are_checked_before_any_pass(shot, tmp_path, capsys):
    code = foamfx_main(["wedge", str(SCENE), "--water", str(shot), "--out", str(tmp_path / "w"),
                        "--set", "foam.rate=1,2", "--set", "foam.motion.alfa=1,2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "foam.motion.alfa: no such foam key" in err[0]
    assert not (tmp_path / "w").exists()


def test_paths_are_checked_on_every_worker(cluster, tmp_path):
    from foamfx.core.errors import FoamfxError
    from foamfx.farm.client import check_paths, worker_problems

    with distributed.Client(cluster, set_as_default=False) as client:
        check_paths(client, [tmp_path], [tmp_path / "out"])  # seen and writable: no error
        assert (tmp_path / "out").is_dir() and not list((tmp_path / "out").iterdir())  # the probe is gone
        missing = tmp_path / "not_mounted"
        problems = worker_problems(client, [missing], [tmp_path / "out", missing])
        assert len(problems) == 2  # every worker answers
        for found in problems.values():
            assert found[0] == f"{missing}: not found" and found[1].startswith(f"{missing}: not writable")
            assert len(found) == 2
        with pytest.raises(FoamfxError, match=r"not_mounted: no such file or directory$"):
            check_paths(client, [missing])


@pytest.mark.parametrize("address", ["farm01:http", "tcp://", "ucx://farm01:8786"])
def test_a_malformed_scheduler_address_is_one_line_exit_2(shot, tmp_path, capsys, address):
    code = foamfx_main(["export", str(shot), "--scheduler", address])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"foamfx: error: --scheduler {address}: not a scheduler address like tcp://HOST:8786")
    assert not (shot / "usd").exists()


def test_wedges_in_process_equal_the_cluster_wedges(shot, cluster_wedge, tmp_path):
    out = tmp_path / "serial"
    assert foamfx_main(["wedge", str(SCENE), "--water", str(shot), "--out", str(out)] + WEDGE
                       + ["--set", "foam.gamma=3", "--no-video"]) == 0
    serial = json.loads((out / wedges.TABLE_JSON).read_text())["wedges"]
    farm = {r["label"]: r for r in json.loads((cluster_wedge / wedges.TABLE_JSON).read_text())["wedges"]}
    assert [r["label"] for r in serial] == ["alpha=0 gamma=3", "alpha=10 gamma=3"]
    for r in serial:
        other = farm[r["label"]]
        for key in wedges.CSV_COLUMNS[2:]:
            assert r[key] == other[key], key
        a, b = open_cache(r["foam_dir"]), open_cache(other["foam_dir"])
        for f in FRAMES:
            for name in ("id", "position", "omega", "lifespan"):
                np.testing.assert_array_equal(a[f][name], b[f][name])
            np.testing.assert_array_equal(read_png(Path(r["render_dir"]) / f"frame_{f:06d}.png"),
                                          read_png(Path(other["render_dir"]) / f"frame_{f:06d}.png"))
    assert not (out / wedges.VIDEO_NAME).exists() and (out / wedges.SHEET_NAME).exists()
