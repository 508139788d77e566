"""One lock per output folder (foamfx.io.lock): concurrent runs into one folder, and start-up cleanup."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from foamfx.io import lock
from foamfx.io.atomic import remove_stale_temporaries
from foamfx.core.errors import FoamfxError
from helpers import ROOT, SCENES, foamfx_cli
from test_sim_cli import assert_one_line_error, assert_same_arrays, read_all

DAM = SCENES / "dam_break.toml"
SIM_ARGS = [DAM, "--preset", "tiny", "--frames", "1:4", "--quiet"]


def _held(folder):
    """Whether this process holds the lock of ``folder``."""
    return Path(folder).resolve() in lock._held


def listing(folder):
    """{relative path: (size, mtime_ns)} of everything under ``folder``."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = p.stat()
        out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns)
    return out


def wait_for_lock(folder, pid, proc, timeout=300):
    """Block until process ``pid`` holds the lock of ``folder`` (its pid is in the lock file)."""
    path = folder / lock.LOCK_NAME
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and path.read_text().startswith(f"pid {pid},"):
            return
        time.sleep(0.005)
    raise AssertionError(f"run {pid} never took the lock of {folder} (exit {proc.poll()})")


def test_second_sim_into_a_busy_folder_exits_2_and_the_first_is_unharmed(tmp_path):
    busy = tmp_path / "busy"
    first = subprocess.Popen([sys.executable, "-m", "foamfx", "sim", *map(str, SIM_ARGS), "--out", str(busy)],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_lock(busy, first.pid, first)
        os.kill(first.pid, signal.SIGSTOP)  # the first run is certainly mid-run while the second tries
        before = listing(busy)
        second = foamfx_cli("sim", *SIM_ARGS, "--out", busy)
        assert_one_line_error(second, str(busy), "busy", f"pid {first.pid}")
        assert listing(busy) == before  # the second run touched nothing
    finally:
        os.kill(first.pid, signal.SIGCONT)
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    alone = tmp_path / "alone"
    assert foamfx_cli("sim", *SIM_ARGS, "--out", alone).returncode == 0
    assert_same_arrays(read_all(alone), read_all(busy))
    assert sorted(read_all(busy)) == [1, 2, 3, 4]
    assert not list(busy.rglob(".*.tmp*"))
    # the lock went with the first run: a third run into the folder resumes (nothing to do)
    assert foamfx_cli("sim", *SIM_ARGS, "--out", busy).returncode == 0


@pytest.mark.parametrize("command", [
    ["foam", DAM, "--water", "{out}", "--out", "{out}", "--quiet"],
    ["export", "{out}", "--usd", "--vdb", "--quiet"],
    ["render", "{out}", "--out", "{out}", "--quiet"],
])
def test_every_writing_command_refuses_a_folder_another_process_holds(water_cache, command):
    out, _ = water_cache
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from foamfx.io import lock; "
                               f"lock.acquire({str(out)!r}, 'test'); print('held', flush=True); "
                               "sys.stdin.read()"],
                              cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = listing(out)
        result = foamfx_cli(*[str(a).format(out=out) for a in command])
        assert_one_line_error(result, str(out), "busy", "foamfx test")
        assert listing(out) == before
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)


def test_lock_is_reentrant_in_one_process_and_dropped_by_the_outermost(tmp_path):
    folder = tmp_path / "shot"
    outer = lock.acquire(folder, "run")
    inner = lock.acquire(folder, "sim")  # the pipeline's stage inside the pipeline's lock
    assert inner == outer and _held(folder)
    lock.release(inner)
    assert _held(folder)
    lock.release(outer)
    assert not _held(folder)
    with lock.output_lock(folder, "again"):  # free again
        assert _held(folder)


def test_a_failed_run_leaves_no_folder_it_created_and_a_file_is_no_folder(tmp_path):
    target = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError), lock.output_lock(target, "sim"):
        raise RuntimeError("bad scene")
    assert not (tmp_path / "new").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(FoamfxError, match="not a directory"):
        lock.acquire(tmp_path / "file", "sim")
    with pytest.raises(FoamfxError, match="a parent is a file"):
        lock.acquire(tmp_path / "file" / "out", "sim")


def test_start_up_cleanup_keeps_temporaries_of_live_writers(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout.strip()
        live = tmp_path / f".frame_000003.{sleeper.pid}.tmp.npz"
        live_serial = tmp_path / f".manifest.{sleeper.pid}-4.tmp.json"
        stale = tmp_path / f".frame_000002.{dead}.tmp.npz"
        ours = tmp_path / f".frame_000001.{os.getpid()}.tmp.npz"
        for p in (live, live_serial, stale, ours):
            p.write_bytes(b"partial")
        assert remove_stale_temporaries(tmp_path) == 2
        assert live.exists() and live_serial.exists()
        assert not stale.exists() and not ours.exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert remove_stale_temporaries(tmp_path) == 2  # its writer is gone now


def test_leftovers_of_a_killed_export_and_render_go_with_the_next_run(water_cache, tmp_path):
    out, _ = water_cache
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    usd_leftover = out / "usd" / f".foamfx.topology.{dead}.tmp.usda"
    render = tmp_path / "render"
    render_leftover = render / f".frame_0001.{dead}.tmp.png"
    for p in (usd_leftover, render_leftover):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("partial")
    assert foamfx_cli("export", out, "--usd", "--quiet").returncode == 0
    assert not usd_leftover.exists() and (out / "usd" / "foamfx.usda").exists()
    with lock.output_lock(render, "render"):  # what `foamfx render --out` takes first
        assert not render_leftover.exists()
