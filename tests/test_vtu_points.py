"""Point-only VTU files (``NumberOfCells="0"``), which meshio cannot read: foamfx.importer.vtu_points.

The files come from two writers: meshio's (ascii, joint base64, zlib and lzma
blocks) and the VTK layouts written below from the file format's description
(appended raw or base64 data, a header encoded apart from its payload,
several compressed blocks, big-endian files, several pieces), so the reader is
checked against files it did not write.
"""

import base64
import lzma
import warnings
import zlib

import meshio
import numpy as np
import pytest

from foamfx.core.errors import FoamfxError
from foamfx.importer import vtu_points

LAYOUTS = [(placement, compressor, header, order, pieces)
           for placement in ("appended-raw", "appended-base64", "binary")
           for compressor in (None, "zlib", "lzma")
           for header, order, pieces in (("UInt32", "<", 1), ("UInt64", ">", 2))]


def _encode(values, compressor, header, block):
    """The header and payload bytes of one array, as VTK lays them out (blocks of ``block`` bytes)."""
    raw = np.ascontiguousarray(values).tobytes()
    if compressor is None:
        return np.array([len(raw)], dtype=header).tobytes(), raw
    pack = {"zlib": zlib.compress, "lzma": lzma.compress}[compressor]
    parts = [pack(raw[i:i + block]) for i in range(0, len(raw), block)]
    last = len(raw) - (len(parts) - 1) * block
    sizes = [len(parts), block, last if last < block else 0, *map(len, parts)]
    return np.array(sizes, dtype=header).tobytes(), b"".join(parts)


def write_vtk_layout(path, pieces_arrays, placement="appended-raw", compressor=None, header="UInt32", order="<",
                     block=1000):
    """A VTU of ``pieces_arrays`` (a list per piece of {name: array}, "Points" the positions)."""
    header_dtype = np.dtype(order + {"UInt32": "u4", "UInt64": "u8"}[header])
    types = {"f4": "Float32", "f8": "Float64", "i8": "Int64", "i4": "Int32"}
    appended, xml = bytearray(), []
    for arrays in pieces_arrays:
        count = len(arrays["Points"])
        xml.append(f'<Piece NumberOfPoints="{count}" NumberOfCells="0">')
        for group in ("Points", "PointData"):
            xml.append(f"<{group}>")
            for name, values in arrays.items():
                if (name == "Points") != (group == "Points"):
                    continue
                values = np.asarray(values).astype(np.asarray(values).dtype.newbyteorder(order))
                components = values.shape[1] if values.ndim == 2 else 1
                kind = types[values.dtype.str[1:]]
                head, body = _encode(values, compressor, header_dtype, block)
                if placement == "binary":
                    text = (base64.b64encode(head) + base64.b64encode(body)).decode()
                    xml.append(f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{components}" '
                               f'format="binary">{text}</DataArray>')
                else:
                    chunk = head + body if placement == "appended-raw" else \
                        base64.b64encode(head) + base64.b64encode(body)
                    xml.append(f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{components}" '
                               f'format="appended" offset="{len(appended)}"/>')
                    appended += chunk
            xml.append(f"</{group}>")
        xml.append("<Cells/></Piece>")
    byte_order = "LittleEndian" if order == "<" else "BigEndian"
    attributes = f'type="UnstructuredGrid" version="1.0" byte_order="{byte_order}" header_type="{header}"'
    if compressor:
        attributes += f' compressor="vtk{"ZLib" if compressor == "zlib" else "LZMA"}DataCompressor"'
    text = f'<?xml version="1.0"?>\n<VTKFile {attributes}>\n<UnstructuredGrid>' + "".join(xml) + "</UnstructuredGrid>"
    data = text.encode()
    if placement != "binary":
        encoding = "raw" if placement == "appended-raw" else "base64"
        data += f'\n<AppendedData encoding="{encoding}">\n_'.encode() + bytes(appended) + b"\n</AppendedData>"
    path.write_bytes(data + b"\n</VTKFile>\n")
    return path


def write_point_only_vtu(path, x, rng, velocity=None):
    """A point-only VTU of ``x`` (and ``velocity``) in a layout drawn with ``rng`` from both writers."""
    choice = int(rng.integers(0, len(LAYOUTS) + 3))
    data = {} if velocity is None else {"velocity": np.asarray(velocity, dtype=np.float32)}
    if choice >= len(LAYOUTS):
        kw = [dict(binary=False), dict(binary=True, compression="zlib"), dict(binary=True, compression=None)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # meshio warns that ASCII is for debugging
            meshio.vtu.write(str(path), meshio.Mesh(x, [], point_data=data), **kw[choice - len(LAYOUTS)])
        return path
    placement, compressor, header, order, pieces = LAYOUTS[choice]
    split = np.array_split(np.arange(len(x)), pieces)
    arrays = [{"Points": x[i], **{k: v[i] for k, v in data.items()}} for i in split]
    return write_vtk_layout(path, arrays, placement, compressor, header, order, block=256)


@pytest.fixture
def particles():
    rng = np.random.default_rng(5)
    x = rng.random((700, 3))
    return x, rng.random((700, 3)).astype(np.float32), np.arange(700, dtype=np.int64) * 7


@pytest.mark.parametrize("options", [dict(binary=False), dict(binary=True, compression=None),
                                     dict(binary=True, compression="zlib"), dict(binary=True, compression="lzma"),
                                     dict(binary=True, header_type="UInt64")], ids=str)
def test_meshio_written_point_only_files_read_back_exactly(tmp_path, particles, options):
    x, v, ids = particles
    path = tmp_path / "p.vtu"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        meshio.vtu.write(str(path), meshio.Mesh(x, [], point_data={"velocity": v, "id": ids}), **options)
    with pytest.raises(Exception):
        meshio.vtu.read(str(path))  # why this module exists
    assert vtu_points.has_no_cells(path)
    points, data = vtu_points.read(path)
    tolerance = 1e-15 if options.get("binary") else 1e-10  # meshio prints ascii to 11 digits or so
    np.testing.assert_allclose(points, x, rtol=tolerance, atol=0)
    np.testing.assert_allclose(data["velocity"], v, rtol=1e-6, atol=0)
    assert np.array_equal(data["id"], ids)


@pytest.mark.parametrize("placement, compressor, header, order, pieces", LAYOUTS,
                         ids=["-".join(map(str, layout)) for layout in LAYOUTS])
def test_vtk_layouts_read_back_bit_for_bit(tmp_path, particles, placement, compressor, header, order, pieces):
    x, v, ids = particles
    split = np.array_split(np.arange(len(x)), pieces)
    path = write_vtk_layout(tmp_path / "p.vtu", [{"Points": x[i], "velocity": v[i], "id": ids[i]} for i in split],
                            placement, compressor, header, order, block=512)  # several blocks per array
    points, data = vtu_points.read(path)
    assert points.dtype == np.float64 and points.dtype.isnative
    assert np.array_equal(points, x) and np.array_equal(data["velocity"], v) and np.array_equal(data["id"], ids)


def _damaged(tmp_path, particles, how):
    x, v, _ = particles
    path = write_vtk_layout(tmp_path / "p.vtu", [{"Points": x, "velocity": v}], "appended-raw",
                            "zlib" if how.startswith("zlib") else None)
    data = path.read_bytes()
    edits = {
        "truncated": lambda d: d[:len(d) // 2] + d[-40:],
        "zlib-corrupt-block": lambda d: d.replace(zlib.compress(np.ascontiguousarray(x).tobytes()[:1000])[10:20],
                                                  b"\0" * 10, 1),
        "points-count": lambda d: d.replace(b'NumberOfPoints="700"', b'NumberOfPoints="7000000000"'),
        "components": lambda d: d.replace(b'NumberOfComponents="3"', b'NumberOfComponents="2"', 1),
        "offset": lambda d: d.replace(b'offset="0"', b'offset="99999999999"'),
        "type": lambda d: d.replace(b'type="Float64"', b'type="Float128"'),
        "lz4": lambda d: d.replace(b'header_type="UInt32"', b'header_type="UInt32" compressor="vtkLZ4DataCompressor"'),
        "polydata": lambda d: d.replace(b'type="UnstructuredGrid"', b'type="PolyData"'),
        "entities": lambda d: d.replace(b"<VTKFile", b'<!DOCTYPE x [<!ENTITY a "aaaaaaaa">]>\n<VTKFile', 1),
        "not-xml": lambda d: d.replace(b"<Points>", b"<Points", 1),
    }
    path.write_bytes(edits[how](data))
    return path


@pytest.mark.parametrize("how, field", [("truncated", "Piece 0."), ("zlib-corrupt-block", "Piece 0.Points"),
                                        ("points-count", "Piece 0.Points"), ("components", "Piece 0.Points"),
                                        ("offset", "offset"), ("type", "Float128"), ("lz4", "VTKFile.compressor"),
                                        ("polydata", "VTKFile"), ("entities", "VTKFile"), ("not-xml", "VTKFile")])
def test_a_damaged_point_only_file_is_an_error_naming_it_and_the_array(tmp_path, particles, how, field):
    path = _damaged(tmp_path, particles, how)
    with pytest.raises(FoamfxError) as e:
        vtu_points.read(path)
    assert str(path) in str(e.value) and field in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_a_vtu_with_cells_is_left_to_meshio(tmp_path):
    path = tmp_path / "mesh.vtu"
    meshio.vtu.write(str(path), meshio.Mesh(np.eye(3), [("triangle", np.array([[0, 1, 2]]))]))
    assert not vtu_points.has_no_cells(path)
