"""The one check every reader makes before it opens a file: is it a regular file?

A FIFO would block the ``open`` waiting for a writer, a device would be read
forever, a link loop or dangling link gives an OSError that names nothing:
each gets a one-line reason here instead, naming the path and the key that
gave it (scene files, masks, meshes, cache frames, checkpoints, import sources).
"""

import errno
import os
import stat


def file_problem(path):
    """Why ``path`` cannot be read as a regular file (None: it can).

    Symlinks are followed; a dangling link, a link loop, a directory, a FIFO,
    a socket or a device each get their own reason. A FIFO is refused here,
    before any ``open`` that would block waiting for a writer.
    """
    path = os.fspath(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        return "a dangling symbolic link" if os.path.islink(path) else "no such file"
    except OSError as e:
        if e.errno == errno.ELOOP:
            return "a symbolic link loop"
        return f"cannot be read ({e.strerror or e})"
    except ValueError:  # a NUL byte in the name
        return "not a valid file name"
    if stat.S_ISDIR(info.st_mode):
        return "a directory, not a file"
    if not stat.S_ISREG(info.st_mode):
        return "not a regular file (a FIFO, socket or device)"
    return None


def check_readable(path, key=None, error=None, missing=None):
    """``path`` if it is a regular file to read; else ``error`` (default FoamfxError) in one line.

    The message is ``PATH: KEY: reason`` (``KEY: PATH: reason`` when ``key``
    names a command-line option or a scene key that gave the path, as
    ``--mask``): every reader of scene files, masks, meshes, cache frames,
    checkpoints and import sources calls this first. ``missing``: the reason
    to give for a plain missing file (e.g. "frame file is missing").
    """
    from foamfx.core.errors import FoamfxError

    problem = file_problem(path)
    if problem is None:
        return path
    if problem == "no such file" and missing:
        problem = missing
    error = error or FoamfxError
    raise error(f"{key}: {path}: {problem}" if key else f"{path}: {problem}")
