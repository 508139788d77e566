"""Atomic file writes: a temporary file in the target folder, then ``os.replace``.

A killed process leaves either the previous complete file or none, never a
partial one. Temporary names start with ``.`` and end with ``.tmp`` so readers
and globbing skip them; :func:`remove_stale_temporaries` cleans up after a kill.
"""

import contextlib
import os
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    Use for libraries that insist on writing to a named file themselves
    (USD, OpenVDB, Pillow). The temporary keeps the final file's suffix so
    libraries that pick a format by extension still do the right thing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def atomic_open(path, mode="wb"):
    """Open a temporary file for writing; rename it over ``path`` when closed cleanly."""
    with atomic_path(path) as tmp:
        with open(tmp, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_text(path, text):
    """Write a small text file atomically."""
    with atomic_open(path, "w") as f:
        f.write(text)


def remove_stale_temporaries(folder):
    """Delete temporaries left by a killed writer in ``folder`` (not recursive)."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    count = 0
    for p in folder.glob(".*.tmp*"):
        with contextlib.suppress(OSError):
            p.unlink()
            count += 1
    return count


def _fsync_file(path):
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
