"""``validate-export``: check what ``foamfx export`` wrote, as a DCC would read it.

1. USD's own validators (``pxr.UsdValidation``, every registered validator)
   on the root stage and on every frame layer; Error-type results count.
2. foamfx's checks, which the stock validators do not make:
   root-layer metadata; every frame layer referenced by the root's clips and
   sampled at its own frame; per-particle array lengths equal the point
   count at every time sample; authored extents equal the recomputed ones
   (``ComputeExtentFromPlugins`` / ``ComputeExtentAtTime``); every volume
   field's ``filePath`` resolves to a file holding a grid of that name, type
   and class; the volume extent matches the grids' active voxels.
3. The particle prims against the caches next to the export
   (:mod:`.validate_cache`): primvar names, types, interpolation and element
   sizes, point counts and ids equal to the cache at every frame, foam
   values in range (opacity, types, birth criteria, lifespan, age).
4. Every ``.vdb`` file: header readable, file metadata ``frame`` equal to the
   number in its name, the grids of the caches present (``foam_density``
   with a foam cache) with their type and class, and ``vdb_print -l`` exits
   0 (when it is on PATH).

:func:`validate_export` returns the findings, one line each; an empty list
means the export is valid.
"""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from foamfx.core.errors import FoamfxError
from exporters.layout import ROOT_NAME, STEM, USD_FRAME_PATTERN, VDB_FRAME_PATTERN, list_frames
from exporters.filecheck import usd_problem, vdb_problem
from exporters.usd_root import FIELD_CLASS, FIELD_TYPE
from exporters.cache_checks import open_export_caches, particle_cache_findings, required_grids

#: Per-particle schema arrays (all must have one entry per point when authored).
INSTANCER_ARRAYS = ("positions", "velocities", "accelerations", "ids", "scales", "orientations",
                    "orientationsf", "angularVelocities", "protoIndices")
POINTS_ARRAYS = ("points", "velocities", "accelerations", "ids", "normals")
#: UsdVol fieldClass -> pyopenvdb gridClass; fieldDataType -> valueTypeName
#: (the inverses of usd_root's tables)
GRID_CLASS = {token: name for name, token in FIELD_CLASS.items() if name}
GRID_TYPE = {token: name for name, token in FIELD_TYPE.items()}


def _validator_findings(stage, label):
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    out = []
    for err in UsdValidation.ValidationContext(validators).Validate(stage):
        if err.HasNoError() or err.GetType() != UsdValidation.ValidationErrorType.Error:
            continue
        message = " ".join(err.GetMessage().split())
        out.append(f"{label}: {err.GetIdentifier()}: {message}")
    return out


def _metadata_findings(layer, label):
    out = []
    info = layer.pseudoRoot
    for key in ("upAxis", "metersPerUnit", "framesPerSecond", "timeCodesPerSecond", "startTimeCode",
                "endTimeCode", "defaultPrim"):
        if not info.HasInfo(key):
            out.append(f"{label}: layer metadata {key} not authored")
    if info.HasInfo("framesPerSecond") and info.HasInfo("timeCodesPerSecond"):
        if layer.framesPerSecond != layer.timeCodesPerSecond:
            out.append(f"{label}: framesPerSecond {layer.framesPerSecond} != timeCodesPerSecond "
                       f"{layer.timeCodesPerSecond}")
    if info.HasInfo("defaultPrim") and layer.defaultPrim != STEM:
        out.append(f"{label}: defaultPrim is {layer.defaultPrim!r}, expected {STEM!r}")
    return out


def _times(attr):
    from pxr import Usd

    samples = attr.GetTimeSamples()
    return [Usd.TimeCode(t) for t in samples] if samples else [Usd.TimeCode.Default()]


def _expected_length(primvar, n):
    from pxr import UsdGeom

    interp = primvar.GetInterpolation()
    size = primvar.GetElementSize()
    if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        return n * size
    if interp == UsdGeom.Tokens.constant:
        return size
    return None  # uniform / faceVarying: no rule for points


def _extent_close(a, b, scale):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != (2, 3) or b.shape != (2, 3):
        return False
    empty = lambda e: bool((e[0] > e[1]).any())  # noqa: E731 - an inverted range means "empty"
    if empty(a) or empty(b):
        return empty(a) and empty(b)
    return bool(np.allclose(a, b, rtol=1e-5, atol=1e-6 * max(scale, 1.0)))


def _geometry_findings(prim, label):
    """Array lengths and extents at every sample of a PointInstancer or Points prim."""
    from pxr import UsdGeom

    instancer = prim.IsA(UsdGeom.PointInstancer)
    geom = UsdGeom.PointInstancer(prim) if instancer else UsdGeom.Points(prim)
    count_attr = geom.GetPositionsAttr() if instancer else geom.GetPointsAttr()
    names = INSTANCER_ARRAYS if instancer else POINTS_ARRAYS
    where = f"{label}: {prim.GetPath()}"
    out = []
    n_protos = len(geom.GetPrototypesRel().GetTargets()) if instancer else 0
    primvars = [pv for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithAuthoredValues()]
    for t in _times(count_attr):
        at = "default" if t.IsDefault() else f"t={t.GetValue():g}"
        counted = count_attr.Get(t)
        if counted is None:
            out.append(f"{where}.{count_attr.GetName()} @{at}: no value")
            continue
        n = len(counted)
        for name in names:
            attr = prim.GetAttribute(name)
            if not attr or not attr.HasAuthoredValue():
                continue
            value = attr.Get(t)
            if value is None:
                out.append(f"{where}.{name} @{at}: no value")
            elif len(value) != n:
                out.append(f"{where}.{name} @{at}: length {len(value)} != point count {n}")
        if not instancer:
            widths = geom.GetWidthsAttr()
            if widths.HasAuthoredValue():
                value = widths.Get(t)
                want = 1 if geom.GetWidthsInterpolation() == UsdGeom.Tokens.constant else n
                if value is None or len(value) != want:
                    out.append(f"{where}.widths @{at}: length {0 if value is None else len(value)} != {want}")
        for pv in primvars:
            want = _expected_length(pv, n)
            value = pv.Get(t)
            if want is not None and (value is None or len(value) != want):
                got = "no value" if value is None else f"length {len(value)}"
                out.append(f"{where}.{pv.GetName()} @{at}: {got} != {want} ({pv.GetInterpolation()})")
        if instancer and n_protos:
            proto = geom.GetProtoIndicesAttr().Get(t)
            if proto is not None and len(proto) and (np.asarray(proto).max() >= n_protos or np.asarray(proto).min() < 0):
                out.append(f"{where}.protoIndices @{at}: index outside the {n_protos} prototypes")
        out += _extent_finding(geom, instancer, t, at, where, counted)
    return out


def _extent_finding(geom, instancer, t, at, where, counted):
    from pxr import UsdGeom

    authored = geom.GetExtentAttr().Get(t)
    if authored is None:
        return [f"{where}.extent @{at}: extent not authored"]
    if instancer:
        computed = geom.ComputeExtentAtTime(t, t)
    else:
        computed = UsdGeom.Boundable.ComputeExtentFromPlugins(geom, t)
    if computed is None:
        return [f"{where}.extent @{at}: cannot recompute the extent (inconsistent arrays)"]
    scale = float(np.abs(np.asarray(counted)).max()) if len(counted) else 1.0
    if not _extent_close(authored, computed, scale):
        return [f"{where}.extent @{at}: authored {list(map(tuple, authored))} != computed "
                f"{list(map(tuple, computed))}"]
    return []


def _grid_metadata(path, cache):
    if path not in cache:
        import pyopenvdb as vdb

        why = vdb_problem(path)  # before OpenVDB reads it: a truncated table can ask it for gigabytes
        if why is not None:
            cache[path] = why
            return why
        try:
            cache[path] = {g.name: g for g in vdb.readAllGridMetadata(path)}
        except Exception as e:  # noqa: BLE001 - pyopenvdb raises assorted types for bad files
            cache[path] = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    return cache[path]


def _volume_findings(prim, label, cache):
    from pxr import UsdVol

    from exporters.usd_root import grid_summary

    where = f"{label}: {prim.GetPath()}"
    out = []
    vol = UsdVol.Volume(prim)
    fields = vol.GetFieldPaths()
    if not fields:
        out.append(f"{where}: volume has no field relationships")
    files_per_time = {}
    for name, path in fields.items():
        asset = UsdVol.OpenVDBAsset(prim.GetStage().GetPrimAtPath(path))
        if not asset:
            out.append(f"{where}: field:{name} -> {path} is not an OpenVDBAsset")
            continue
        grid = asset.GetFieldNameAttr().Get() or ""
        data_type = asset.GetFieldDataTypeAttr().Get()
        field_class = asset.GetFieldClassAttr().Get()
        attr = asset.GetFilePathAttr()
        for t in _times(attr):
            at = "default" if t.IsDefault() else f"t={t.GetValue():g}"
            ap = attr.Get(t)
            resolved = ap.resolvedPath if ap is not None else ""
            if not resolved or not os.path.isfile(resolved):
                out.append(f"{where}/{asset.GetPrim().GetName()}.filePath @{at}: "
                           f"{ap.path if ap is not None else None} does not resolve to a file")
                continue
            files_per_time[t.GetValue() if not t.IsDefault() else None] = resolved
            grids = _grid_metadata(resolved, cache)
            if isinstance(grids, str):
                out.append(f"{resolved}: unreadable VDB ({grids})")
                continue
            if grid not in grids:
                out.append(f"{where}/{asset.GetPrim().GetName()} @{at}: grid {grid!r} missing in {resolved} "
                           f"(has {sorted(grids)})")
                continue
            g = grids[grid]
            if data_type is not None and GRID_TYPE.get(data_type) != g.valueTypeName:
                out.append(f"{where}/{asset.GetPrim().GetName()} @{at}: fieldDataType {data_type!r} but grid "
                           f"{grid!r} in {resolved} is {g.valueTypeName}")
            actual_class = str(g.metadata.get("class", "unknown"))
            if field_class is not None and GRID_CLASS.get(field_class) != actual_class:
                out.append(f"{where}/{asset.GetPrim().GetName()} @{at}: fieldClass {field_class!r} but grid "
                           f"{grid!r} in {resolved} is {actual_class!r}")
    extent = vol.GetExtentAttr()
    for time, resolved in files_per_time.items():
        at = "default" if time is None else f"t={time:g}"
        authored = extent.Get(time) if time is not None else extent.Get()
        if authored is None:
            out.append(f"{where}.extent @{at}: extent not authored")
            continue
        if isinstance(_grid_metadata(resolved, cache), str):
            continue
        grids = grid_summary({0: Path(resolved)})[0]
        boxes = [b for (_, _, b) in grids.values() if b is not None]
        if boxes:
            lo = [min(b[0][q] for b in boxes) for q in range(3)]
            hi = [max(b[1][q] for b in boxes) for q in range(3)]
            expected = [lo, hi]
        else:
            expected = [[3.4e38] * 3, [-3.4e38] * 3]
        scale = float(np.abs(np.asarray(expected)).max()) if boxes else 1.0
        if not _extent_close(authored, expected, scale):
            out.append(f"{where}.extent @{at}: authored {list(map(tuple, authored))} != active voxel bounds "
                       f"{[tuple(x) for x in expected]} of {resolved}")
    return out


def _clip_findings(stage, label, frame_files):
    """Every frame layer on disk is one of the root's clips."""
    from pxr import Usd

    prim = stage.GetPrimAtPath(f"/{STEM}")
    if not prim:
        return [f"{label}: no /{STEM} prim"]
    clips = Usd.ClipsAPI(prim)
    assets = {os.path.normpath(p.resolvedPath) for p in (clips.GetClipAssetPaths() or []) if p.resolvedPath}
    return [f"{label}: frame layer {path} is not one of the root's value clips (re-run foamfx export)"
            for path in frame_files.values() if os.path.normpath(str(path.resolve())) not in assets]


def _frame_layer_findings(stage, label, frame):
    """A frame layer's samples sit at its own frame number (= the time code)."""
    from pxr import UsdGeom

    out = []
    for prim in stage.Traverse():
        attr = None
        if prim.IsA(UsdGeom.PointInstancer):
            attr = UsdGeom.PointInstancer(prim).GetPositionsAttr()
        elif prim.IsA(UsdGeom.Points):
            attr = UsdGeom.Points(prim).GetPointsAttr()
        if attr is not None and list(attr.GetTimeSamples()) != [float(frame)]:
            out.append(f"{label}: {attr.GetPath()}: time samples {list(attr.GetTimeSamples())}, "
                       f"expected [{float(frame)}] from the file name")
    return out


def _vdb_file_findings(path, frame, cache, required):
    """One .vdb file; ``required`` is ``{grid: (valueTypeName, class)}`` it must hold."""
    import pyopenvdb as vdb

    out = []
    grids = _grid_metadata(str(path), cache)
    if isinstance(grids, str):
        return [f"{path}: unreadable VDB ({grids})"]
    for name, (type_name, grid_class) in required.items():
        g = grids.get(name)
        if g is None:
            out.append(f"{path}: grid {name!r} missing (has {sorted(grids)})")
        elif (g.valueTypeName, str(g.metadata.get("class", "unknown"))) != (type_name, grid_class):
            out.append(f"{path}: grid {name!r} is {g.valueTypeName} {str(g.metadata.get('class', 'unknown'))!r}, "
                       f"expected {type_name} {grid_class!r}")
    try:
        meta = vdb.readMetadata(str(path))
    except Exception as e:  # noqa: BLE001
        return [f"{path}: unreadable file metadata ({e})"]
    if meta.get("frame") != frame:
        out.append(f"{path}: file metadata frame = {meta.get('frame')!r}, expected {frame} from the file name")
    tool = shutil.which("vdb_print")
    if tool:
        run = subprocess.run([tool, "-l", str(path)], capture_output=True, text=True)
        if run.returncode != 0:
            why = (run.stderr.strip().splitlines() or ["no message"])[0]
            out.append(f"{path}: vdb_print -l exited {run.returncode}: {why}")
    return out


def _span(frames):
    """``[1, 2, 3, 7]`` -> ``"1..3, 7"``."""
    runs, start = [], frames[0]
    for a, b in zip(frames, frames[1:] + [None]):
        if b != a + 1:
            runs.append(f"{start}..{a}" if a != start else f"{a}")
            start = b
    return ", ".join(runs)


def _missing_frame_findings(where, exported, caches):
    """Frames the caches hold that ``exported`` (frame -> path) lacks: an export stopped part-way."""
    held = sorted(set().union(*(c.frames for c in caches.values()))) if caches else []
    missing = [f for f in held if f not in exported]
    if not missing:
        return []
    return [f"{where}: {len(missing)} of the caches' {len(held)} frames not exported ({_span(missing)}; "
            f"the caches hold {_span(held)}); re-run foamfx export"]


def validate_export(out_dir: "str | Path") -> list:
    """Check the export in ``out_dir``; return the findings (empty list: valid).

    Raises FoamfxError when ``out_dir`` is missing or holds no export.
    """
    from pxr import Tf, Usd, UsdGeom, UsdVol

    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise FoamfxError(f"{out_dir}: no such directory")
    root = out_dir / "usd" / ROOT_NAME
    frame_files = list_frames(out_dir / "usd" / "frames", USD_FRAME_PATTERN)
    vdb_files = list_frames(out_dir / "vdb", VDB_FRAME_PATTERN)
    if not root.exists() and not frame_files and not vdb_files:
        raise FoamfxError(f"{out_dir}: nothing exported here (no usd/{ROOT_NAME}, usd/frames/ or vdb/)")
    if vdb_files:
        from exporters.vdb import require_pyopenvdb

        require_pyopenvdb()
    caches, findings = open_export_caches(out_dir)
    cache = {}
    if not root.exists():
        findings.append(f"{root}: root stage missing (re-run foamfx export)")
    else:
        try:
            stage = Usd.Stage.Open(str(root))
        except Tf.ErrorException as e:
            stage = None
            findings.append(f"{root}: cannot open ({' '.join(str(e).split())[:200]})")
        if stage is not None:
            findings += _validator_findings(stage, root)
            findings += _metadata_findings(stage.GetRootLayer(), root)
            if frame_files:
                findings += _clip_findings(stage, root, frame_files)
            for prim in stage.Traverse():
                if prim.IsA(UsdGeom.PointInstancer) or prim.IsA(UsdGeom.Points):
                    findings += _geometry_findings(prim, root)
                elif prim.IsA(UsdVol.Volume):
                    findings += _volume_findings(prim, root, cache)
            findings += particle_cache_findings(stage, root, caches)
    if root.exists() or frame_files:
        findings += _missing_frame_findings(out_dir / "usd" / "frames", frame_files, caches)
    if vdb_files:
        findings += _missing_frame_findings(out_dir / "vdb", vdb_files, caches)
    for frame, path in frame_files.items():
        why = usd_problem(path)
        if why is not None:
            findings.append(f"{path}: not a whole USD layer ({why})")
            continue
        try:
            stage = Usd.Stage.Open(str(path))
        except Tf.ErrorException as e:
            findings.append(f"{path}: cannot open ({' '.join(str(e).split())[:200]})")
            continue
        findings += _validator_findings(stage, path)
        findings += _metadata_findings(stage.GetRootLayer(), path)
        findings += _frame_layer_findings(stage, path, frame)
        if not root.exists():  # the root composes every frame layer; without it, check each one
            findings += particle_cache_findings(stage, path, caches)
    required = required_grids(caches)
    for frame, path in vdb_files.items():
        findings += _vdb_file_findings(path, frame, cache, required)
    return findings
