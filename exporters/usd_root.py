"""The root stage ``DIR/usd/foamfx.usda``: value clips over the frame layers,
a UsdVolVolume whose fields point at the per-frame VDB files, and the shot's
cameras under ``/foamfx/cameras`` (exporters/usd_camera.py).

The root is rebuilt from what is on disk after every export, so exporting a
shot in pieces (``--frames 1:50`` then ``--frames 51:100``) ends with one root
that covers every frame written so far. Files are written in dependency
order (topology, manifest, root), each atomically, and the root refers to
them by their final relative names.
"""

import os
import warnings

from foamfx.io.atomic import atomic_path
from exporters.layout import (MANIFEST_NAME, ROOT_NAME, STEM, TOPOLOGY_NAME, USD_FRAME_PATTERN,
                                     VDB_FRAME_PATTERN, list_frames)
from exporters.usd import ROOT_PATH, refresh_layer, set_stage_metadata
from exporters.usd_camera import write_cameras

VOLUME_PATH = f"{ROOT_PATH}/volume"

#: pyopenvdb gridClass -> UsdVol fieldClass token
FIELD_CLASS = {"fog volume": "fogVolume", "level set": "levelSet", "staggered": "staggered",
               "unknown": "unknown", "": "unknown"}
#: pyopenvdb valueTypeName -> UsdVol fieldDataType token
FIELD_TYPE = {"float": "float", "vec3s": "float3", "bool": "bool", "double": "double",
              "int32": "int", "int64": "int64", "vec3d": "double3", "vec3i": "int3"}


def _stitch(usd_dir, frame_files):
    """Write foamfx.topology.usda and foamfx.manifest.usda from the frame layers."""
    from pxr import Sdf, UsdUtils

    files = [str(p) for p in frame_files]
    for p in files:
        refresh_layer(p)
    with atomic_path(usd_dir / TOPOLOGY_NAME) as tmp:
        topology = Sdf.Layer.CreateNew(str(tmp))
        UsdUtils.StitchClipsTopology(topology, files)  # saves it
    with atomic_path(usd_dir / MANIFEST_NAME) as tmp:
        manifest = Sdf.Layer.CreateNew(str(tmp))
        UsdUtils.StitchClipsManifest(manifest, topology, files, Sdf.Path(ROOT_PATH))
        manifest.Save()
    refresh_layer(usd_dir / TOPOLOGY_NAME)
    refresh_layer(usd_dir / MANIFEST_NAME)


def _author_clips(prim, usd_dir, frames):
    from pxr import Sdf, Usd

    clips = Usd.ClipsAPI(prim)
    clips.SetClipAssetPaths([Sdf.AssetPath(f"./{os.path.relpath(p, usd_dir)}") for p in frames.values()])
    clips.SetClipPrimPath(ROOT_PATH)
    clips.SetClipActive([(float(f), i) for i, f in enumerate(frames)])
    clips.SetClipTimes([(float(f), float(f)) for f in frames])
    clips.SetClipManifestAssetPath(Sdf.AssetPath(f"./{MANIFEST_NAME}"))


def grid_summary(vdb_files):
    """``{frame: {grid: (valueTypeName, gridClass, world (lo, hi) or None)}}`` from file headers."""
    import pyopenvdb as vdb

    out = {}
    for frame, path in vdb_files.items():
        grids = {}
        for g in vdb.readAllGridMetadata(str(path)):
            meta = g.metadata
            lo, hi = meta.get("file_bbox_min"), meta.get("file_bbox_max")
            box = None
            if lo is not None and hi is not None and all(a <= b for a, b in zip(lo, hi)):
                a = g.transform.indexToWorld(tuple(x - 0.5 for x in lo))
                b = g.transform.indexToWorld(tuple(x + 0.5 for x in hi))
                box = (tuple(min(p, q) for p, q in zip(a, b)), tuple(max(p, q) for p, q in zip(a, b)))
            grids[g.name] = (g.valueTypeName, str(meta.get("class", "unknown")), box)
        out[frame] = grids
    return out


def _volume_extent(grids):
    boxes = [box for (_, _, box) in grids.values() if box is not None]
    if not boxes:
        return None
    lo = tuple(min(b[0][q] for b in boxes) for q in range(3))
    hi = tuple(max(b[1][q] for b in boxes) for q in range(3))
    return lo, hi


def _author_volume(stage, usd_dir, vdb_files, summary):
    """A Volume prim with one OpenVDBAsset per grid; filePath and extent per frame."""
    from pxr import Gf, Sdf, Tf, UsdVol, Vt

    names = []
    for grids in summary.values():
        names += [g for g in grids if g not in names]
    vol = UsdVol.Volume.Define(stage, VOLUME_PATH)
    first = {}
    for grids in summary.values():
        for g, info in grids.items():
            first.setdefault(g, info)
    for grid in names:
        type_name, grid_class, _ = first[grid]
        field = UsdVol.OpenVDBAsset.Define(stage, vol.GetPath().AppendChild(Tf.MakeValidIdentifier(grid)))
        field.CreateFieldNameAttr(grid)
        field.CreateFieldDataTypeAttr(FIELD_TYPE.get(type_name, type_name))
        field.CreateFieldClassAttr(FIELD_CLASS.get(grid_class, "unknown"))
        if type_name.startswith("vec3"):
            field.CreateVectorDataRoleHintAttr("Vector")
        path_attr = field.CreateFilePathAttr()
        for frame, path in vdb_files.items():
            if grid in summary[frame]:
                path_attr.Set(Sdf.AssetPath(os.path.relpath(path, usd_dir)), float(frame))
        vol.CreateFieldRelationship(grid, field.GetPath())
    extent = vol.CreateExtentAttr()
    for frame in vdb_files:
        box = _volume_extent(summary[frame])
        if box is None:  # an empty frame: USD's empty range, as for empty point sets
            big = 3.4028234663852886e38
            box = ((big,) * 3, (-big,) * 3)
        extent.Set(Vt.Vec3fArray([Gf.Vec3f(*box[0]), Gf.Vec3f(*box[1])]), float(frame))
    return vol


def write_root(out_dir, settings):
    """(Re)write DIR/usd/foamfx.usda for every frame layer and VDB file on disk.

    Returns the root path, or None when nothing has been exported yet.
    """
    from pxr import Sdf, Usd

    usd_dir = out_dir / "usd"
    frames = list_frames(usd_dir / "frames", USD_FRAME_PATTERN)
    vdb_files = list_frames(out_dir / "vdb", VDB_FRAME_PATTERN)
    if not frames and not vdb_files:
        return None
    all_frames = sorted(set(frames) | set(vdb_files))
    if vdb_files:
        try:
            summary = grid_summary(vdb_files)
        except ImportError:  # USD-only run without pyopenvdb: leave the volume out
            warnings.warn("pyopenvdb is not importable; the root stage has no volume prim", stacklevel=2)
            vdb_files, summary = {}, {}
    else:
        summary = {}
    usd_dir.mkdir(parents=True, exist_ok=True)
    if frames:
        _stitch(usd_dir, frames.values())
    root_path = usd_dir / ROOT_NAME
    with atomic_path(root_path) as tmp:
        layer = Sdf.Layer.CreateNew(str(tmp))
        if frames:
            layer.subLayerPaths.append(f"./{TOPOLOGY_NAME}")
        stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
        prim = stage.DefinePrim(ROOT_PATH, "Xform")
        if frames:
            _author_clips(prim, usd_dir, frames)
        if vdb_files:
            _author_volume(stage, usd_dir, vdb_files, summary)
        write_cameras(stage, ROOT_PATH, settings.get("cameras") or [], all_frames, settings["meters_per_unit"],
                      settings.get("render_size"))
        set_stage_metadata(stage, settings, all_frames[0], all_frames[-1])
        layer.documentation = f"{STEM} export: {len(frames)} frame layers, {len(vdb_files)} VDB files"
        layer.Save()
        del stage
    refresh_layer(root_path)
    return root_path
