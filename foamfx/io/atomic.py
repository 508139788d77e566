"""Atomic file writes: a temporary file in the target folder, then ``os.replace``.

A killed process leaves either the previous complete file or none, never a
partial one. Temporary names start with ``.`` and end with ``.tmp`` so readers
and globbing skip them; :func:`remove_stale_temporaries` cleans up after a kill.
"""

import contextlib
import itertools
import os
import queue
import re
import threading
from pathlib import Path


def _write_error(path, error):
    """An OSError of writing ``path`` as one line (OutputError: a FoamfxError, exit status 2)."""
    from foamfx.core.errors import OutputError

    if isinstance(error, OutputError):
        return error
    if isinstance(error, (FileExistsError, NotADirectoryError)):
        blocker = next((p for p in Path(path).parents if p.exists() and not p.is_dir()), None)
        if blocker is not None:
            return OutputError(f"{path}: cannot write: {blocker} is a file, not a folder")
    return OutputError(f"{path}: cannot write ({error.strerror or error})")


@contextlib.contextmanager
def atomic_path(path, check=None):
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    Use for libraries that insist on writing to a named file themselves
    (USD, OpenVDB, Pillow). The temporary keeps the final file's suffix so
    libraries that pick a format by extension still do the right thing.
    ``check(tmp, path)``, when given, runs on the written temporary before the
    rename and raises if it is not whole: some libraries return normally
    after a full disk refused part of the file. An OSError (a full or
    read-only disk, a folder in the way) becomes a one-line FoamfxError.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            yield tmp
            if check is not None:
                check(tmp, path)
            _fsync_file(tmp)
            os.replace(tmp, path)
        except OSError as e:
            raise _write_error(path, e) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


@contextlib.contextmanager
def atomic_open(path, mode="wb"):
    """Open a temporary file for writing; rename it over ``path`` when closed cleanly."""
    with atomic_path(path) as tmp:
        with open(tmp, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


class BackgroundSync:
    """Atomic writes finished on a background thread, in the order they were made.

    :meth:`write` hands over a function that fills the file; :meth:`open`
    fills it on the calling thread. Either way a worker thread then fsyncs the
    temporary file, renames it over its target and runs the optional ``then``
    callable: a file appears only complete and durable, and never before one
    written earlier. The caller waits for the disk only in :meth:`wait` or when
    ``depth`` files are already pending. A kill loses the files still pending
    (their temporaries are removed by :func:`remove_stale_temporaries`); an
    error of the worker is raised by the next call.

    The worker runs Python code, so while the caller sits in a numba kernel
    (which holds the GIL) it only gets on inside the GIL-free parts (zlib's
    CRC, the ``write`` and ``fsync`` system calls): enough to overlap a frame's
    writing with the next frame's simulation.
    """

    def __init__(self, depth=1):
        self._pending = queue.Queue(maxsize=depth)
        self._error = None
        self._serial = itertools.count()  # two pending writes of one path need two temporaries
        self._thread = threading.Thread(target=self._work, name="foamfx-sync", daemon=True)
        self._thread.start()

    def _temporary(self, path):
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _write_error(path, e) from None
        return path, path.with_name(f".{path.stem}.{os.getpid()}-{next(self._serial)}.tmp{path.suffix}")

    def write(self, path, fill, mode="wb", then=None):
        """Write ``path`` in the background: ``fill(f)`` writes the content into the open file.

        Whatever ``fill`` reads must not change until the file is written.
        Returns a :class:`threading.Event` set once the worker is done with it
        (written, or failed: the next call raises the error).
        """
        self._raise()
        path, tmp = self._temporary(path)
        done = threading.Event()
        self._pending.put((tmp, path, fill, mode, then, done))
        return done

    @contextlib.contextmanager
    def open(self, path, mode="wb", then=None):
        """Fill the file here (``with sync.open(path) as f``); fsync and rename in the background."""
        self._raise()
        path, tmp = self._temporary(path)
        try:
            with open(tmp, mode) as f:
                yield f
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._pending.put((tmp, path, None, mode, then, None))

    def wait(self):
        """Block until every file handed over so far is durable and in place."""
        self._pending.join()
        self._raise()

    def _raise(self):
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _work(self):
        while True:
            tmp, path, fill, mode, then, done = self._pending.get()
            try:
                if self._error is None:
                    if fill is not None:
                        with open(tmp, mode) as f:
                            fill(f)
                    _fsync_file(tmp)
                    os.replace(tmp, path)
                    if then is not None:
                        then()
            except OSError as e:
                self._error = _write_error(path, e)
            except Exception as e:  # noqa: BLE001 - handed to the writing thread by _raise
                self._error = e
            finally:
                if tmp.exists():
                    with contextlib.suppress(OSError):
                        tmp.unlink()
                if done is not None:
                    done.set()
                # drop the arrays ``fill`` holds now, not when the next file arrives
                del tmp, path, fill, mode, then, done
                self._pending.task_done()


def write_text(path, text):
    """Write a small text file atomically."""
    with atomic_open(path, "w") as f:
        f.write(text)


#: The writer's pid in a temporary's name: ``.NAME.PID.tmpSUFFIX`` or ``.NAME.PID-SERIAL.tmpSUFFIX``.
_TEMPORARY_PID = re.compile(r"\.(\d+)(?:-\d+)?\.tmp[^.]*(?:\.[^.]+)?$")


def _writer_alive(name):
    """Whether the process that named temporary ``name`` may still be writing it."""
    m = _TEMPORARY_PID.search(name)
    if m is None or int(m.group(1)) == os.getpid():  # ours: a run starting here has none in flight
        return False
    try:
        os.kill(int(m.group(1)), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # a live process of another user (or a name we cannot judge): leave it
    return True


def remove_stale_temporaries(folder):
    """Delete temporaries left by a killed writer in ``folder`` (not recursive).

    A temporary whose writer (the pid in its name) is still alive is left
    alone: it may be a live run's file in progress. Output folders are also
    locked for the run (foamfx.io.lock), so this only matters for a folder
    written without the lock.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    count = 0
    for p in folder.glob(".*.tmp*"):
        if _writer_alive(p.name):
            continue
        with contextlib.suppress(OSError):
            p.unlink()
            count += 1
    return count


def _fsync_file(path):
    """fsync a written file: a full disk or an I/O error that only shows now raises (OSError)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# -- reading: the one check every reader makes before it opens a file ---------------------------

