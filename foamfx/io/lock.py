"""One OS lock per output folder, held for the whole of a run.

``foamfx sim``, ``foam``, ``export`` and ``render`` each take the lock of the
folder they write (``--out``, or the shot folder for ``export``) before they
touch anything in it. A second run into a busy folder raises
:class:`foamfx.core.errors.FoamfxError` at once (one line, exit status 2) and has
created, changed and deleted nothing there.

The lock is ``fcntl.flock`` on ``DIR/.foamfx.lock``: the kernel drops it when
the holding process ends, however it ends (a SIGKILL included), so there is
never a stale lock to remove by hand. The file holds the holder's pid and
command, for the message a refused run prints. A run removes it as it ends
(while still holding the lock); a run that opened the file just before
locks it only if it is still the file at that name, so two runs never hold
locks on two different files of one name. A killed run leaves the file, empty
of meaning: the next run locks it as usual.

A process already holding a folder's lock may take it again (``foamfx run``
holds the shot's lock while it calls the stages, each of which asks for it):
nested requests are counted, and the lock goes when the outermost ends.
Start-up cleanup of temporaries happens under the lock, and
:func:`foamfx.io.atomic.remove_stale_temporaries` leaves any temporary whose
writer's pid is still alive.
"""

import contextlib
import fcntl
import functools
import inspect
import os
import threading
from pathlib import Path

from foamfx.io.atomic import remove_stale_temporaries
from foamfx.core.errors import FoamfxError

LOCK_NAME = ".foamfx.lock"

_held = {}  # resolved folder -> [fd, depth]
_guard = threading.Lock()


def _prepare(folder):
    """Create ``folder`` (and its parents) or say in one line why it cannot be written.

    Returns the folders it created, deepest first.
    """
    if folder.exists() and not folder.is_dir():
        raise FoamfxError(f"{folder}: output folder exists and is not a directory")
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (NotADirectoryError, FileExistsError):
        raise FoamfxError(f"{folder}: cannot create the output folder: a parent is a file") from None
    except OSError as e:
        raise FoamfxError(f"{folder}: cannot create the output folder ({e.strerror})") from None
    return created


def _holder(path):
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = path.read_text().strip()
        if text:
            return f" ({text})"
    return ""


def _open_locked(folder, path):
    """A descriptor of ``path`` holding its flock, or FoamfxError when another process holds it."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise FoamfxError(f"{path}: cannot open the folder's lock file ({e.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise FoamfxError(f"{folder}: busy: another foamfx run{_holder(path)} is writing there; "
                              "wait for it to finish or choose another --out") from None
        except OSError as e:  # a file system without flock: say so rather than run unprotected
            os.close(fd)
            raise FoamfxError(f"{path}: cannot lock the output folder ({e.strerror})") from None
        try:  # the holder before us may have removed the file (see release): lock the one in place
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def acquire(folder, command):
    """Take the lock of ``folder`` for ``command`` (a word such as "sim"); returns the key for :func:`release`."""
    folder = Path(folder)
    created = _prepare(folder)
    key = folder.resolve()
    with _guard:
        if key in _held:
            _held[key][1] += 1
            return key
        path = key / LOCK_NAME
        fd = _open_locked(folder, path)
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}, foamfx {command}\n".encode(), 0)
        _held[key] = [fd, 1, [p.resolve() for p in created]]
    remove_stale_temporaries(key)  # what a killed run left at the top (a render's images); the stages
    return key                     # clean their own subfolders


def release(key, failed=False):
    """Undo one :func:`acquire`; the lock goes with the outermost.

    ``failed``: the run stopped with an error. Folders this lock created
    that hold nothing but the lock file are then removed again, so a run
    refused for bad input leaves no empty output folder behind.
    """
    with _guard:
        entry = _held.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] > 0:
            return
        del _held[key]
        fd, _, created = entry
        path = key / LOCK_NAME
        with contextlib.suppress(OSError):
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)  # still locked: a run that opened it meanwhile re-checks the inode
        if failed and key in created:
            with contextlib.suppress(OSError):
                for folder in created:
                    os.rmdir(folder)  # only if empty: a refused run leaves no folder behind
        os.close(fd)  # closing the descriptor drops the flock


@contextlib.contextmanager
def output_lock(folder, command):
    """``with output_lock(out, "sim"):`` -- the run's body, alone in ``out``."""
    key = acquire(folder, command)
    try:
        yield key
    except BaseException:
        release(key, failed=True)
        raise
    release(key)


def locks_output(folder_of, command, create=True):
    """Decorate a stage's run function so it holds the lock of its output folder.

    ``folder_of`` is the name of the parameter holding the folder (``"out"``)
    or a callable taking the bound arguments' dict and returning it.
    ``create=False`` (a folder the stage reads as well as writes, e.g. the
    shot folder of ``export``): a folder that does not exist is not created;
    the function runs without the lock and reports the missing input itself.
    """
    def decorate(func):
        signature = inspect.signature(func)

        @functools.wraps(func)
        def locked(*args, **kwargs):
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            folder = (folder_of(bound.arguments) if callable(folder_of)
                      else bound.arguments[folder_of])
            if folder is None or str(folder) == "":
                raise FoamfxError(f"foamfx {command}: the output folder is empty")
            if not create and not Path(folder).is_dir():
                return func(*args, **kwargs)
            with output_lock(folder, command):
                return func(*args, **kwargs)

        return locked

    return decorate
