"""A closed pipe and Ctrl-C end a command quietly (foamfx.core.interrupt, foamfx.cli.main)."""

import subprocess
import sys
import textwrap

from helpers import ROOT


def test_inspect_into_a_closed_pipe_ends_quietly(foam_cache):
    out, _, _ = foam_cache
    proc = subprocess.Popen([sys.executable, "-m", "foamfx", "inspect", str(out), "--json"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before a byte is written: every write fails with EPIPE
    err = proc.stderr.read()
    proc.wait(timeout=300)
    assert err == "" and proc.returncode == 0, err


def test_inspect_output_is_whole_when_read(foam_cache):
    """The closed-pipe handling keeps the ordinary case: every byte reaches a reader that reads."""
    out, _, _ = foam_cache
    result = subprocess.run([sys.executable, "-m", "foamfx", "inspect", str(out), "--json"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.rstrip().endswith("}"), result.stderr


SCRIPT = textwrap.dedent("""
    import signal, sys, time
    from foamfx.core import interrupt

    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, whatever the test runner left

    class Finalised:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)  # Ctrl-C arriving while a finaliser runs
            self.finished = True

    with interrupt.handled():
        try:
            Finalised()  # dropped at once: __del__ runs here
            deadline = time.time() + 30
            while time.time() < deadline:
                time.sleep(0.001)
            print("interrupt lost")
        except KeyboardInterrupt:
            print("interrupted after the finaliser")
""")


def test_ctrl_c_inside_a_finaliser_is_delivered_after_it_not_swallowed():
    result = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert result.stdout.strip() == "interrupted after the finaliser", result.stdout + result.stderr
    assert "Exception ignored" not in result.stderr and result.stderr == "", result.stderr


def test_without_the_handler_python_swallows_it():
    """The failure the handler exists for, shown with Python's own handler (so the test above can fail)."""
    plain = SCRIPT.replace("with interrupt.handled():", "if True:").replace("time.time() + 30", "time.time() + 1")
    result = subprocess.run([sys.executable, "-c", plain], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.stdout.strip() == "interrupt lost"
    assert "Exception ignored" in result.stderr and "KeyboardInterrupt" in result.stderr
