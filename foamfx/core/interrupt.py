"""Ctrl-C and closed pipes end a command quietly.

Python's own SIGINT handler raises KeyboardInterrupt in whatever Python code
runs at that moment. When that is a finaliser (``ZipFile.__del__`` closing a
cache frame the garbage collector just dropped), Python prints "Exception
ignored in ..." and the interrupt is lost: the run goes on. :func:`install`
puts a handler in its place that sees such a moment, lets the finaliser
finish and delivers the interrupt a moment later, in ordinary code, where
the command's ``except KeyboardInterrupt`` reports it in one line.

:func:`quiet_broken_pipe` is for the end of a command whose standard output
went to a reader that stopped early (``foamfx inspect DIR --json | head``):
the rest of the output has nowhere to go, which is not an error.
"""

import contextlib
import os
import signal
import sys
import threading

#: Seconds to wait before delivering an interrupt that arrived inside a finaliser.
RETRY_S = 0.02


def _inside_finaliser(frame):
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _handler(signum, frame):
    if _inside_finaliser(frame):
        # raising here would be printed as "Exception ignored in ..." and swallowed
        timer = threading.Timer(RETRY_S, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def handled():
    """Run the body with the finaliser-aware SIGINT handler (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def quiet_broken_pipe():
    """After a BrokenPipeError on stdout: point stdout at /dev/null so the final flush stays silent."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
