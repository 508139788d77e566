"""Is an exported file whole? Cheap structural checks, without the libraries that wrote it.

Used three times: on the temporary right after it is written (before the
rename that gives it its final name), on an existing file a rerun would
skip, and by ``validate-export``. A full disk can leave a file short
without the writing library saying so: pyopenvdb's ``write`` returns
normally after the system refused the rest of the data. Reading such a
file back through OpenVDB is not safe either (a truncated grid descriptor
can make it read a length of gigabytes), so the ``.vdb`` check here walks
the file's grid table in Python, reading at most a few kilobytes, and
compares every offset with the file's size.

Each check returns ``None`` for a whole file, else one phrase saying why not.
"""

import struct
from pathlib import Path

#: OpenVDB's magic number, the first int64 of every file.
VDB_MAGIC = 0x56444220
#: Files written before this format version lack the instance-parent name in grid descriptors.
_VDB_INSTANCING_VERSION = 217
_USDC_MAGIC = b"PXR-USDC"
_MAX_NAME = 1 << 16  # no grid, type or metadata name is longer: anything else is garbage


class _Reader:
    def __init__(self, f, size):
        self.f, self.size = f, size

    def take(self, n):
        data = self.f.read(n)
        if len(data) != n:
            raise ValueError("ends inside its header")
        return data

    def u32(self):
        return struct.unpack("<I", self.take(4))[0]

    def i64(self):
        return struct.unpack("<q", self.take(8))[0]

    def string(self, limit=_MAX_NAME):
        n = self.u32()
        if n > limit or self.f.tell() + n > self.size:
            raise ValueError(f"a string of {n} bytes at offset {self.f.tell() - 4}")
        return self.take(n)


def vdb_problem(path):
    """Why the ``.vdb`` file ``path`` is not whole, or None.

    Layout (OpenVDB's io::File): magic, format and library versions, a
    grid-offsets flag, a UUID, the file metadata (name, type, sized value),
    the grid count, then per grid a descriptor (name, type, instance parent,
    and the offsets of the grid, its data and its end). The grids follow one
    another, so the last grid's end is the file's size.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            r = _Reader(f, size)
            if size < 8 or r.i64() != VDB_MAGIC:
                return "not an OpenVDB file (no magic number)" if size else "empty file"
            version = r.u32()
            r.take(8)  # library major, minor
            if r.take(1) != b"\x01":
                return "written without grid offsets"
            r.take(36)  # UUID
            for _ in range(r.u32()):  # file metadata: name, type, value
                r.string()
                r.string()
                r.string(limit=size)
            count = r.u32()
            if count == 0:
                return "holds no grids"
            end = f.tell()
            for i in range(count):
                r.string()
                r.string()
                if version >= _VDB_INSTANCING_VERSION:
                    r.string()
                grid, block, end = r.i64(), r.i64(), r.i64()
                if not f.tell() <= grid <= block <= end <= size:
                    return f"grid {i + 1} of {count} ends at byte {end}, past the file's {size} (truncated)"
                f.seek(end)
            if end != size:
                return f"{size - end} bytes after the last grid"
    except ValueError as e:
        return f"truncated: {e}"
    except OSError as e:
        return f"unreadable ({e.strerror})"
    return None


def usd_problem(path):
    """Why the USD layer ``path`` (``.usdc`` crate or ``.usda`` text) is not whole, or None."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(24)
            if path.suffix == ".usda" or head.startswith(b"#usda"):
                if not head.startswith(b"#usda"):
                    return "not a USD text layer (no #usda header)" if size else "empty file"
                return None
            if not head.startswith(_USDC_MAGIC):
                return "not a USD crate file (no PXR-USDC header)" if size else "empty file"
            if len(head) < 24:
                return "truncated: ends inside its header"
            # the table of contents comes last: a section count, then (name[16], start, size) each
            toc = struct.unpack("<q", head[16:24])[0]
            if not 24 <= toc <= size - 8:
                return f"table of contents at byte {toc}, past the file's {size} (truncated)"
            f.seek(toc)
            sections = struct.unpack("<Q", f.read(8))[0]
            if toc + 8 + 32 * sections != size:
                return f"table of contents of {sections} sections does not end the file (truncated)"
            for i in range(sections):
                start, length = struct.unpack("<qq", f.read(32)[16:])
                if not 0 <= start <= start + length <= toc:
                    return f"section {i + 1} of {sections} lies outside the file (truncated)"
    except OSError as e:
        return f"unreadable ({e.strerror})"
    return None


def point_cloud_problem(path):
    """Why a ``.ply`` or ``.vtu`` point cloud is not whole, or None (header and, for VTU, the closing tag)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(4096)
            if path.suffix == ".ply":
                if not head.startswith(b"ply") or b"end_header" not in head:
                    return "no PLY header" if size else "empty file"
                return None
            f.seek(max(0, size - 64))
            if b"<VTKFile" not in head or b"</VTKFile>" not in f.read():
                return "no VTKFile element from start to end (truncated)" if size else "empty file"
    except OSError as e:
        return f"unreadable ({e.strerror})"
    return None


_CHECKS = {".vdb": vdb_problem, ".usdc": usd_problem, ".usda": usd_problem, ".usd": usd_problem,
           ".ply": point_cloud_problem, ".vtu": point_cloud_problem}


def problem(path):
    """Why the exported file ``path`` is not whole (by its suffix), or None; a missing file is "missing"."""
    path = Path(path)
    if not path.exists():
        return "missing"
    check = _CHECKS.get(path.suffix)
    return check(path) if check else None


def is_whole(path):
    """True when ``path`` exists and passes its format's check: a rerun may skip it."""
    return problem(path) is None


def require_whole(path, final):
    """Raise FoamfxError naming ``final`` when the just-written temporary ``path`` is not whole."""
    why = problem(path)
    if why is not None:
        from foamfx.core.errors import OutputError

        raise OutputError(f"{final}: the written file is not whole ({why}); is the disk full?")
