"""Point clouds through meshio: one PLY or VTU file per cache and frame.

* ``.ply`` (binary): ``x, y, z`` plus one property per attribute component.
  PLY has no vector properties, so 3-vectors become ``name_x, name_y,
  name_z`` (other sizes ``name_0, name_1, ...``). The 64-bit ``id`` is
  written as ``int`` when every id fits in 32 bits, else as ``double``
  (exact below 2^53), because many PLY readers know no 64-bit integers.
* ``.vtu`` (ParaView, VTK): one vertex cell per particle and every
  attribute as point data with its own dtype and components (id as Int64).

Attribute names are the cache's own (``angular_momentum``, ``foam_type``).
"""

import numpy as np

from foamfx.io.atomic import atomic_path
from exporters.filecheck import require_whole

_AXES = ("x", "y", "z")


def ply_columns(attributes, arrays):
    """``{property name: 1-D array}`` for every attribute except position."""
    columns = {}
    for name, spec in attributes.items():
        if name == "position":
            continue
        a = np.asarray(arrays[name])
        if a.dtype == np.float16:
            a = a.astype(np.float32)
        elif a.dtype == np.bool_:
            a = a.astype(np.uint8)
        if a.ndim == 1:
            if a.dtype.itemsize == 8 and a.dtype.kind in "iu":
                fits = a.size == 0 or (a.min() >= np.iinfo(np.int32).min and a.max() <= np.iinfo(np.int32).max)
                a = a.astype(np.int32) if fits else a.astype(np.float64)
            columns[name] = np.ascontiguousarray(a)
            continue
        suffixes = _AXES if a.shape[1] == 3 else [str(c) for c in range(a.shape[1])]
        for c, suffix in enumerate(suffixes):
            columns[f"{name}_{suffix}"] = np.ascontiguousarray(a[:, c])
    return columns


def write_point_cloud(path, pset, fmt):
    """Write one particle set as ``fmt`` ("ply" or "vtu") to ``path``, atomically."""
    import meshio

    points = np.ascontiguousarray(pset.arrays["position"], dtype=np.float32)
    n = points.shape[0]
    if fmt == "ply":
        mesh = meshio.Mesh(points, [], point_data=ply_columns(pset.attributes, pset.arrays))
        kwargs = {"binary": True}
    elif fmt == "vtu":
        data = {name: np.ascontiguousarray(pset.arrays[name]) for name in pset.attributes if name != "position"}
        cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))] if n else []
        mesh = meshio.Mesh(points, cells, point_data=data)
        kwargs = {"binary": True}
    else:
        raise ValueError(f"point cloud format {fmt!r}: expected 'ply' or 'vtu'")
    with atomic_path(path, check=require_whole) as tmp:
        meshio.write(str(tmp), mesh, file_format="ply" if fmt == "ply" else "vtu", **kwargs)
    return path
