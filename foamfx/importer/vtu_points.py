"""Points and point data of a VTU file whose pieces have no cells.

A particle export from another solver is often a VTU of points alone
(``NumberOfCells="0"``). meshio's VTU reader, which the importer uses for
every other VTU, cannot read such a piece (it fails on the empty cell arrays,
and cannot read back its own point-only files either); the alternative
library that can, VTK's own wheel, is 140 MB. The importer needs the points
and the per-point arrays only, so this module reads exactly those, for every
encoding VTK writes: ``ascii``, inline ``binary`` (base64) and ``appended``
(raw or base64), uncompressed or in zlib / lzma blocks, ``UInt32`` or
``UInt64`` headers, either byte order. Every size is checked against the
file before anything is allocated; a bad file is a FoamfxError naming it and
the array.
"""

import base64
import binascii
import lzma
import re
import xml.etree.ElementTree as ET
import zlib

import numpy as np

from foamfx.core.errors import FoamfxError

DTYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
          "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}
DECOMPRESSORS = {"vtkZLibDataCompressor": zlib.decompress, "vtkLZMADataCompressor": lzma.decompress}
#: How far into the file the first ``<Piece`` tag is looked for.
SNIFF_BYTES = 1 << 16
_FIRST_PIECE = re.compile(rb"<Piece\b[^>]*\bNumberOfCells\s*=\s*[\"']\s*(\d+)\s*[\"']")


def has_no_cells(path):
    """Whether the first piece of the VTU ``path`` says ``NumberOfCells="0"`` (the header only is read)."""
    with open(path, "rb") as f:
        m = _FIRST_PIECE.search(f.read(SNIFF_BYTES))
    return m is not None and int(m.group(1)) == 0


class _File:
    """The parsed XML of one VTU and its appended block, with the encoding its root declares."""

    def __init__(self, path):
        self.path = path
        with open(path, "rb") as f:
            data = f.read()
        head_end = data.find(b"<AppendedData")
        self.appended = None
        if head_end >= 0:
            tag_end = data.find(b">", head_end)
            marker = data.find(b"_", tag_end)
            close = data.rfind(b"</AppendedData>")
            if tag_end < 0 or marker < 0 or close < marker:
                raise self.error("AppendedData", "no '_' marker or no closing tag")
            encoding = re.search(rb"encoding\s*=\s*[\"'](\w+)[\"']", data[head_end:tag_end])
            self.appended_encoding = encoding.group(1).decode() if encoding else "raw"
            self.appended = memoryview(data)[marker + 1:close]
            xml = data[:head_end] + b"</VTKFile>"
        else:
            xml = data
        if b"<!DOCTYPE" in xml[:SNIFF_BYTES] or b"<!ENTITY" in xml[:SNIFF_BYTES]:
            raise self.error("VTKFile", "a document type or entity declaration (not VTK XML)")
        try:
            self.root = ET.fromstring(xml)
        except ET.ParseError as e:
            raise self.error("VTKFile", f"not XML ({e})") from None
        a = self.root.attrib
        if self.root.tag != "VTKFile" or a.get("type") != "UnstructuredGrid":
            raise self.error("VTKFile", f"type {a.get('type')!r}, expected 'UnstructuredGrid'")
        order = a.get("byte_order", "LittleEndian")
        if order not in ("LittleEndian", "BigEndian"):
            raise self.error("VTKFile.byte_order", f"{order!r}")
        self.order = "<" if order == "LittleEndian" else ">"
        header = a.get("header_type", "UInt32")
        if header not in ("UInt32", "UInt64"):
            raise self.error("VTKFile.header_type", f"{header!r}, expected UInt32 or UInt64")
        self.header = np.dtype(self.order + DTYPES[header])
        compressor = a.get("compressor")
        if compressor is not None and compressor not in DECOMPRESSORS:
            raise self.error("VTKFile.compressor", f"{compressor!r} is not supported (re-save with zlib or lzma)")
        self.decompress = DECOMPRESSORS.get(compressor)

    def error(self, where, what):
        return FoamfxError(f"{self.path}: {where}: {what}")

    # -- one DataArray ---------------------------------------------------------------------------

    def array(self, element, count, where):
        """The values of the DataArray ``element`` as an (count, components) or (count,) array."""
        kind = element.attrib.get("type")
        if kind not in DTYPES:
            raise self.error(where, f"type {kind!r} is not a VTK number type")
        dtype = np.dtype(self.order + DTYPES[kind])
        components = element.attrib.get("NumberOfComponents", "1")
        if not components.isdigit() or not 1 <= int(components) <= 64:
            raise self.error(where, f"NumberOfComponents {components!r}")
        components = int(components)
        expected = count * components
        fmt = element.attrib.get("format", "ascii")
        if fmt == "ascii":
            text = (element.text or "").split()
            if len(text) != expected:
                raise self.error(where, f"{len(text)} values, {count} points x {components} need {expected}")
            try:
                parsed = np.array(text, dtype=np.float64 if dtype.kind == "f" else np.int64)
                values = parsed.astype(dtype.newbyteorder("="))
            except (ValueError, OverflowError) as e:
                raise self.error(where, f"not a number ({e})") from None
        elif fmt == "binary":
            values = self._blocks(_Base64((element.text or "").strip().encode(), self, where),
                                  dtype, expected, where)
        elif fmt == "appended":
            if self.appended is None:
                raise self.error(where, "format 'appended' but the file has no AppendedData")
            offset = element.attrib.get("offset", "")
            if not offset.isdigit() or int(offset) > len(self.appended):
                raise self.error(where, f"offset {offset!r} outside the {len(self.appended)} appended bytes")
            tail = self.appended[int(offset):]
            source = _Raw(tail, self, where) if self.appended_encoding == "raw" else \
                _Base64(bytes(tail).split(b"<")[0].strip(), self, where)
            values = self._blocks(source, dtype, expected, where)
        else:
            raise self.error(where, f"format {fmt!r}, expected ascii, binary or appended")
        return values.reshape(count, components) if components > 1 else values.reshape(count)

    def _blocks(self, source, dtype, expected, where):
        """``expected`` values of ``dtype`` from the header-prefixed (and maybe block-compressed) bytes."""
        size = self.header.itemsize
        need = expected * dtype.itemsize
        if self.decompress is None:
            stated = int(source.header(1)[0])
            if stated != need:
                raise self.error(where, f"{stated} bytes stated, {need} needed")
            raw = source.payload(size, need)
        else:
            blocks = int(source.header(1)[0])
            if blocks > max(1, need) or (blocks == 0 and need):
                raise self.error(where, f"{blocks} compressed blocks for {need} bytes")
            header = source.header(3 + blocks)
            block, last, sizes = int(header[1]), int(header[2]), [int(s) for s in header[3:]]
            total = (blocks - 1) * block + (last or block) if blocks else 0
            if total != need:
                raise self.error(where, f"{total} bytes in the compressed blocks, {need} needed")
            packed = source.payload((3 + blocks) * size, sum(sizes))
            parts, at = [], 0
            for i, s in enumerate(sizes):
                try:
                    part = self.decompress(bytes(packed[at:at + s]))
                except (zlib.error, lzma.LZMAError) as e:
                    raise self.error(where, f"compressed block {i} is corrupt ({e})") from None
                want = block if i < blocks - 1 else (last or block)
                if len(part) != want:
                    raise self.error(where, f"compressed block {i}: {len(part)} bytes, {want} stated")
                parts.append(part)
                at += s
            raw = b"".join(parts)
        return np.frombuffer(raw, dtype=dtype).astype(dtype.newbyteorder("="))

    # -- the pieces --------------------------------------------------------------------------------

    def read(self):
        grid = self.root.find("UnstructuredGrid")
        pieces = [] if grid is None else grid.findall("Piece")
        if not pieces:
            raise self.error("UnstructuredGrid", "no Piece")
        points, data = [], []
        for k, piece in enumerate(pieces):
            count = piece.attrib.get("NumberOfPoints", "")
            if not count.isdigit():
                raise self.error(f"Piece {k}.NumberOfPoints", f"{count!r}")
            count = int(count)
            arrays = piece.findall("Points/DataArray")
            if len(arrays) != 1:
                raise self.error(f"Piece {k}.Points", f"{len(arrays)} DataArrays, expected 1")
            x = self.array(arrays[0], count, f"Piece {k}.Points")
            if x.shape != (count, 3):
                raise self.error(f"Piece {k}.Points", f"shape {x.shape}, expected ({count}, 3)")
            points.append(x)
            named = {}
            for element in piece.findall("PointData/DataArray"):
                name = element.attrib.get("Name")
                if not name:
                    raise self.error(f"Piece {k}.PointData", "a DataArray without a Name")
                named[name] = self.array(element, count, f"Piece {k}.PointData.{name}")
            data.append(named)
        names = set(data[0])
        if any(set(d) != names for d in data):
            raise self.error("PointData", "the pieces carry different point arrays")
        return np.concatenate(points), {n: np.concatenate([d[n] for d in data]) for n in sorted(names)}


class _Raw:
    """Appended raw bytes: the header, then the payload right after it."""

    def __init__(self, data, file, where):
        self.data, self.file, self.where = data, file, where

    def header(self, items):
        size = items * self.file.header.itemsize
        if len(self.data) < size:
            raise self.file.error(self.where, f"{len(self.data)} bytes left, the header needs {size}")
        return np.frombuffer(self.data[:size], dtype=self.file.header)

    def payload(self, start, nbytes):
        if len(self.data) < start + nbytes:
            raise self.file.error(self.where, f"{len(self.data) - start} bytes left, {nbytes} stated (truncated?)")
        return self.data[start:start + nbytes]


class _Base64:
    """Base64 text: the header and the payload encoded apart (VTK) or as one stream (other writers)."""

    def __init__(self, text, file, where):
        self.text, self.file, self.where = text, file, where

    def _decode(self, text):
        try:
            return base64.b64decode(text, validate=False)
        except (binascii.Error, ValueError) as e:
            raise self.file.error(self.where, f"not base64 ({e})") from None

    def header(self, items):
        size = items * self.file.header.itemsize
        chars = -(-size // 3) * 4
        head = self._decode(self.text[:chars])[:size]
        if len(head) < size:
            raise self.file.error(self.where, f"{len(head)} header bytes, {size} needed")
        return np.frombuffer(head, dtype=self.file.header)

    def payload(self, start, nbytes):
        chars = -(-start // 3) * 4
        if self.text[:chars].endswith(b"="):  # the header was encoded on its own
            body = self._decode(self.text[chars:])
        else:
            body = self._decode(self.text)[start:]
        if len(body) < nbytes:
            raise self.file.error(self.where, f"{len(body)} bytes decoded, {nbytes} stated (truncated?)")
        return memoryview(body)[:nbytes]


def read(path):
    """(points (n, 3) float64, {name: (n,) or (n, k) array}) of the VTU ``path``, every piece in turn."""
    return _File(path).read()
