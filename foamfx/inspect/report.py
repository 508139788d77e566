"""What is in a cache, a USD file or a VDB file (``foamfx inspect PATH``, foamfx/cli/inspect.py).

Scripts use the same functions::

    from foamfx.inspect.report import inspect_cache, attribute_stats
    report = inspect_cache("out/dam_break")              # OUT, OUT/water or OUT/foam
    report["caches"]["water"]["stats"]["omega"]["max"]   # max |omega| of the last frame, rad/s

Statistics (:func:`attribute_stats`) are over the finite values; vectors are
summarised by their magnitude plus per-component min/max; NaN and Inf are
counted per array element. ``pxr`` and ``pyopenvdb`` are imported only for
USD and VDB files. See docs/inspecting.md.
"""

from pathlib import Path

import numpy as np

from foamfx.io import cache as cache_io
from foamfx.io import failures
from foamfx.io.atomic import atomic_path
from foamfx.core.errors import FoamfxError
from foamfx.core.frames import parse_frames, select_frames
from foamfx.inspect.stats import _number, attribute_stats, fmt as _fmt  # noqa: F401 (attribute_stats: public here too)
from foamfx.io.usd_stage import USD_SUFFIXES, open_stage as _open_stage
VDB_SUFFIXES = (".vdb",)


# --- caches ------------------------------------------------------------------------------------

def _open_caches(path):
    """[(kind, Cache)] for OUT (water and foam), or one cache folder."""
    return [(c.kind, c) for c in cache_io.open_shot(path)]


def _counts_by_type(c, frame):
    if "foam_type" not in c.attributes:
        return {str(c.kind): frame.count}
    types = np.asarray(frame["foam_type"]).astype(np.int64)
    names = {v: k for k, v in cache_io.FOAM_TYPES.items()}
    counts = {name: 0 for name in cache_io.FOAM_TYPES}
    values, n = np.unique(types, return_counts=True)
    for v, k in zip(values, n):
        key = names.get(int(v), "other")
        counts[key] = counts.get(key, 0) + int(k)
    return counts


def frame_span(frame=None, frames=None):
    """(first, last) of a frame number ``frame`` or a ``frames`` range ("A:B", "A:", ":B", "N" or a
    (first, last) pair, None for an open end); None when both are None (all frames)."""
    if frame is not None:
        return int(frame), int(frame)
    if frames is None or isinstance(frames, tuple):
        return frames
    return parse_frames(frames)


def _chosen(available, span, where):
    """The frames of ``available`` in ``span``; FoamfxError when a range was asked and none is there."""
    chosen = select_frames(available, span)
    if span is not None and not chosen:
        have = f"{_fmt(available[0])}..{_fmt(available[-1])}" if available else "none"
        raise FoamfxError(f"{where}: --frames {_span_text(span)}: no frames there (frames: {have})")
    return chosen


def _span_text(span):
    first, last = ("" if x is None else x for x in span)
    return str(first) if first == last else f"{first}:{last}"


def _cache_report(c, wanted=None):
    frames = c.frames
    report = {"folder": str(c.folder), "kind": c.kind, "format_version": c.manifest.get("format_version"),
              "fps": c.manifest.get("fps"), "dx": c.manifest.get("dx"),
              "attributes": {a.name: {"dtype": a.dtype, "components": a.components, "units": a.units}
                             for a in c.attributes.values()}}
    span = list(range(frames[0], frames[-1] + 1)) if frames else []
    report["frames"] = {"first": frames[0] if frames else None, "last": frames[-1] if frames else None,
                        "count": len(frames), "missing": sorted(set(span) - set(frames))}
    chosen = select_frames(frames, wanted)
    per_frame = []
    for f in chosen:
        fr = c[f]
        codec, precision = fr.storage
        size = c.path(f).stat().st_size
        entry = {"frame": f, "time": _number(fr.time), "count": fr.count,
                 "counts_by_type": _counts_by_type(c, fr), "codec": codec, "precision": precision,
                 "bytes": size, "bytes_per_particle": size / fr.count if fr.count else None}
        if "failures" in fr.meta:  # a simulated water frame
            entry["failures"] = failures.frame_failures(fr.meta)
        per_frame.append(entry)
    report["per_frame"] = per_frame
    if c.kind == "water":
        report["failures"] = failures.totals(c.manifest.get("failures"))
    report["storage"] = _storage(c, per_frame)
    counts = [p["count"] for p in per_frame]
    report["count"] = {"min": min(counts), "max": max(counts), "total": int(sum(counts))} if counts else {}
    report["stats_frame"] = chosen[-1] if chosen else None
    report["stats"] = {}
    if chosen:
        fr = c[chosen[-1]]
        report["stats"] = {name: attribute_stats(fr[name]) for name in fr}
    if c.kind == "foam" or "foam_type" in c.attributes:
        from foamfx.inspect.foam import foam_report

        report["foam"] = foam_report(c, chosen, report["stats_frame"])
    return report


def _storage(c, per_frame):
    """How the reported frames are stored: codec(s), precision(s), bytes per particle per frame
    (all their bytes over all their particles) beside the uncompressed size of one particle."""
    raw = sum(np.dtype(a.dtype).itemsize * a.components for a in c.attributes.values())
    particles = sum(p["count"] for p in per_frame)
    size = sum(p["bytes"] for p in per_frame)
    return {"codec": sorted({p["codec"] for p in per_frame}), "precision": sorted({p["precision"] for p in per_frame}),
            "compression": c.manifest.get("compression"), "bytes": size,
            "bytes_per_particle": size / particles if particles else None, "uncompressed_bytes_per_particle": raw}


def inspect_cache(path: "str | Path", frame: "int | None" = None, *, frames=None) -> dict:
    """Report on a cache folder (OUT, OUT/water, OUT/foam, or one frame_NNNNNN.npz).

    Returns ``{"type": "cache", "path", "caches": {kind: report}}``; each
    report has the frame range, the particle counts by type of every frame
    in ``frames`` (a range, see :func:`frame_span`; default all) or of the
    one frame ``frame``, and the statistics of every attribute of the last
    of those frames. A cache with no frame in the range reports none. A
    water report also has the solver failures: ``failures`` (the manifest's
    totals over the cache) and, per simulated frame, ``per_frame[i]["failures"]``.
    """
    path = Path(path)
    span = frame_span(frame, frames)
    m = cache_io.FRAME_PATTERN.match(path.name)
    if m and path.is_file():
        path = path.parent
        span = (int(m.group(1)),) * 2 if span is None else span
    caches = _open_caches(path)
    if span is not None:
        _chosen(sorted(set().union(*(c.frames for _, c in caches))), span, path)
    return {"type": "cache", "path": str(path),
            "caches": {kind: _cache_report(c, span) for kind, c in caches}}


# --- USD ----------------------------------------------------------------------------------------

def _point_prims(stage):
    from pxr import UsdGeom

    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.PointBased):
            yield prim, prim.GetAttribute("points")
        elif prim.IsA(UsdGeom.PointInstancer):
            yield prim, prim.GetAttribute("positions")


def _usd_arrays(prim, time):
    """{name: (usd type, interpolation, numpy array)} of the per-point data of ``prim`` at ``time``."""
    from pxr import UsdGeom

    out = {}
    for name in ("points", "positions", "velocities", "accelerations", "ids", "widths", "protoIndices",
                 "angularVelocities"):
        attr = prim.GetAttribute(name)
        if attr and attr.HasValue():
            out[name] = (str(attr.GetTypeName()), None, attr.Get(time))
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvars():
        if pv.HasValue():
            out[str(pv.GetPrimvarName())] = (str(pv.GetTypeName()), str(pv.GetInterpolation()), pv.Get(time))
    return {k: (t, i, np.asarray(v)) for k, (t, i, v) in out.items() if v is not None}


def inspect_usd(path, frame=None, *, frames=None):
    """Report on the point prims (Points, PointInstancer) of a USD file.

    Per prim: the point count at every time sample in ``frames`` (time codes,
    a range as for :func:`inspect_cache`; default all) and, at the last of
    them or at ``frame``, the statistics of points, velocities, ids, widths
    and every primvar.
    """
    from pxr import Usd, UsdGeom

    span = frame_span(frame, frames)
    stage = _open_stage(path)
    report = {"type": "usd", "path": str(path), "start": stage.GetStartTimeCode(), "end": stage.GetEndTimeCode(),
              "fps": stage.GetFramesPerSecond(), "time_codes_per_second": stage.GetTimeCodesPerSecond(),
              "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
              "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
              "default_prim": str(stage.GetDefaultPrim().GetPath()) if stage.GetDefaultPrim() else None,
              "prims": {}}
    for prim, points in _point_prims(stage):
        samples = points.GetTimeSamples()
        if span is not None and samples:
            samples = _chosen(samples, span, f"{path}: {prim.GetPath()}")
        counts = [{"time": t, "count": len(points.Get(t) or [])} for t in samples]
        if not samples:
            counts = [{"time": None, "count": len(points.Get() or [])}]
        time = Usd.TimeCode(samples[-1]) if samples else Usd.TimeCode.Default()
        arrays = _usd_arrays(prim, time)
        stats = {}
        for name, (type_name, interpolation, values) in arrays.items():
            stats[name] = dict(attribute_stats(values), usd_type=type_name, interpolation=interpolation)
        report["prims"][str(prim.GetPath())] = {
            "type": str(prim.GetTypeName()), "counts": counts,
            "stats_time": None if time.IsDefault() else time.GetValue(), "stats": stats}
        from foamfx.inspect.foam import usd_type_counts

        by_type = usd_type_counts(arrays)
        if by_type is not None:
            report["prims"][str(prim.GetPath())]["counts_by_type"] = by_type
    return report


# --- VDB ----------------------------------------------------------------------------------------

def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        return _number(v)
    return str(v)


def inspect_vdb(path):
    """Report on every grid of a .vdb file: name, value type, class, voxel size,
    active voxel count, active bounding box, min/max of the active values, metadata."""
    import pyopenvdb as vdb

    path = Path(path)
    if not path.is_file():
        raise FoamfxError(f"{path}: no such file")
    try:
        grids, file_meta = vdb.readAll(str(path))
    except Exception as e:  # noqa: BLE001 - pyopenvdb raises IOError/RuntimeError/ValueError for bad files
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise FoamfxError(f"{path}: not a readable VDB file ({why})") from None
    report = {"type": "vdb", "path": str(path), "metadata": {k: _jsonable(v) for k, v in file_meta.items()},
              "grids": {}}
    for g in grids:
        lo, hi = g.evalMinMax()
        active = int(g.activeVoxelCount())
        report["grids"][g.name] = {
            "type": g.valueTypeName, "class": str(g.gridClass),
            "voxel_size": _jsonable(tuple(g.transform.voxelSize())), "active_voxels": active,
            "bbox": _jsonable(g.evalActiveVoxelBoundingBox()) if active else None,
            "min": _jsonable(lo) if active else None, "max": _jsonable(hi) if active else None,
            "background": _jsonable(g.background),
            "metadata": {k: _jsonable(v) for k, v in g.metadata.items()}}
    return report


# --- dispatch, histogram, CLI ------------------------------------------------------------------

def inspect_path(path: "str | Path", frame: "int | None" = None, *, frames=None) -> dict:
    """:func:`inspect_cache`, :func:`inspect_usd` or :func:`inspect_vdb`, by what ``path`` is."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        return inspect_usd(path, frame, frames=frames)
    if suffix in VDB_SUFFIXES:
        if frame is not None or frames is not None:
            raise FoamfxError(f"{path}: --frames: a VDB file holds one frame (pick the file of that frame)")
        return inspect_vdb(path)
    if path.is_dir() or cache_io.FRAME_PATTERN.match(path.name) or not path.exists():
        return inspect_cache(path, frame, frames=frames)
    raise FoamfxError(f"{path}: not a cache folder, USD file ({', '.join(USD_SUFFIXES)}) or VDB file (.vdb)")


def _histogram_values(path, attr, span):
    """(values, source, units, frame) for a histogram of ``attr`` from a cache or a USD file, at the
    last frame (time sample) in ``span`` (all frames when None)."""
    path = Path(path)
    if path.suffix.lower() in USD_SUFFIXES:
        stage = _open_stage(path)
        from pxr import Usd

        for prim, points in _point_prims(stage):
            samples = points.GetTimeSamples()
            t = _chosen(samples, span, f"{path}: {prim.GetPath()}")[-1] if samples else None
            arrays = _usd_arrays(prim, Usd.TimeCode(t) if t is not None else Usd.TimeCode.Default())
            if attr in arrays:
                return arrays[attr][2], str(prim.GetPath()), "", t
        raise FoamfxError(f"{path}: {attr}: no point prim has this attribute or primvar")
    m = cache_io.FRAME_PATTERN.match(path.name)
    if m and path.is_file():
        path = path.parent
        span = (int(m.group(1)),) * 2 if span is None else span
    caches = _open_caches(path)
    for kind, c in caches:
        if attr in c.attributes and c.frames:
            f = _chosen(c.frames, span, c.folder)[-1]
            return c[f][attr], f"{kind} cache", c.attributes[attr].units, f
    c = caches[0][1]
    raise FoamfxError(f"{c.folder / cache_io.MANIFEST}: attributes: no {attr!r} (has {', '.join(c.attributes)})")


def histogram(path: "str | Path", attr: str, out_png: "str | Path", frame: "int | None" = None, bins: int = 64,
              *, frames=None) -> dict:
    """Write a PNG histogram of ``attr`` (magnitude for vectors, finite values) of one frame: ``frame``,
    or the last frame in the range ``frames`` (see :func:`frame_span`), or the last frame.

    Returns ``{"attribute", "frame", "count", "out"}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values, source, units, f = _histogram_values(path, attr, frame_span(frame, frames))
    a = np.asarray(values, dtype=np.float64)
    label = attr
    if a.ndim == 2:
        a = np.sqrt((a * a).sum(axis=1))
        label = f"|{attr}|"
    label += f" [{units}]" if units else ""
    a = a[np.isfinite(a)]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    ax.hist(a, bins=bins, color="#3a7bd5")
    ax.set_xlabel(label)
    ax.set_ylabel("particles")
    ax.set_title(f"{Path(path).name} ({source}): {attr}, frame {f}, {a.size} finite values")
    fig.tight_layout()
    out_png = Path(out_png)
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return {"attribute": attr, "frame": f, "count": int(a.size), "out": str(out_png)}
