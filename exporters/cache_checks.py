"""``validate-export``, part 2: the exported particle prims against the caches they came from.

For every PointInstancer and Points prim that ``foamfx export`` wrote (its
customData ``foamfx:cache`` names the cache kind):

* its primvars are exactly those the exported attributes map to (the
  prim's customData ``foamfx:attributes``, else every cache attribute;
  :func:`exporters.usd.primvar_plan`) plus the int32 ``id``, each with the planned type,
  ``vertex`` interpolation and element size 1;
* at every time sample the point count and the ``ids`` equal the cache's
  frame (zero points where the cache lacks the frame), when ``DIR/<kind>``
  is still there;
* foam values are in range: ``displayOpacity`` in [0, 1], ``foamType`` one
  of :data:`foamfx.io.cache.FOAM_TYPES`, ``birthCriterion`` one of
  :data:`foamfx.io.cache.BIRTH_CRITERIA`, ``lifespan`` and ``age`` >= 0,
  ``birthFrame`` <= the frame.

:func:`required_grids` names the grids every ``.vdb`` file must hold for the
caches present (``foam_density`` whenever there is a foam cache).
"""

from pathlib import Path

import numpy as np

from foamfx.io import cache as fcache
from foamfx.core.errors import FoamfxError
from exporters.usd import primvar_name, primvar_plan, sdf_type

#: Default attributes of a kind whose cache is gone (an export copied elsewhere).
DEFAULT_ATTRIBUTES = {"water": fcache.WATER_ATTRIBUTES, "foam": fcache.FOAM_ATTRIBUTES}
#: Grids each cache kind puts into every frame's .vdb: name -> (valueTypeName, class).
GRIDS = {"water": {"density": ("float", "fog volume"), "surface": ("float", "level set"),
                   "vel": ("vec3s", "unknown")},
         "foam": {"foam_density": ("float", "fog volume")}}


def _inclusive(lo, hi):
    return lambda v: (v >= lo) & (v <= hi)


#: Foam primvar -> (test of each value, what it must be). ``birthFrame`` is checked against the time.
FOAM_RANGES = {
    primvar_name("opacity"): (_inclusive(0.0, 1.0), "in [0, 1]"),
    primvar_name("foam_type"): (_inclusive(0, len(fcache.FOAM_TYPES) - 1),
                                "a foam type 0.." + str(len(fcache.FOAM_TYPES) - 1)),
    primvar_name("birth_criterion"): (_inclusive(0, len(fcache.BIRTH_CRITERIA) - 1),
                                      "a birth criterion 0.." + str(len(fcache.BIRTH_CRITERIA) - 1)),
    primvar_name("lifespan"): (lambda v: v >= 0.0, ">= 0 s"),
    primvar_name("age"): (lambda v: v >= 0.0, ">= 0 s"),
}


def open_export_caches(out_dir):
    """``{kind: Cache}`` of the caches still next to the export (unreadable ones become findings)."""
    caches, findings = {}, []
    for kind in fcache.SHOT_KINDS:
        if (Path(out_dir) / kind / fcache.MANIFEST).exists():
            try:
                caches[kind] = fcache.open(Path(out_dir) / kind)
            except FoamfxError as e:
                findings.append(f"{e} (cannot compare the export with it)")
    return caches, findings


def required_grids(caches):
    """``{grid: (valueTypeName, class)}`` every .vdb of an export of ``caches`` holds."""
    out = {}
    for kind in caches:
        out.update(GRIDS.get(kind, {}))
    return out


def _expected_primvars(attributes):
    """``{primvar: (type name, required)}``; int64 ones may be dropped per frame (values beyond int32)."""
    out = {}
    for name, pv, key, _ in primvar_plan(attributes):
        out[pv] = (str(sdf_type(key)), np.dtype(attributes[name].dtype).itemsize <= 4 or
                   np.dtype(attributes[name].dtype).kind == "f")
    return out


def _schema_findings(prim, where, attributes):
    from pxr import UsdGeom

    out = []
    chosen = prim.GetCustomDataByKey("foamfx:attributes")  # [export] attributes as written
    if chosen is not None:
        attributes = {k: v for k, v in attributes.items() if k in set(chosen)}
    expected = _expected_primvars(attributes)
    expected["id"] = ("int[]", True)  # the ids' low 32 bits, for Blender
    authored = {str(pv.GetPrimvarName()): pv for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithAuthoredValues()}
    for name, (type_name, required) in expected.items():
        pv = authored.get(name)
        if pv is None:
            if required:
                out.append(f"{where}: primvars:{name} missing (the cache has it)")
            continue
        if str(pv.GetTypeName()) != type_name:
            out.append(f"{where}.primvars:{name}: type {pv.GetTypeName()}, expected {type_name}")
        if pv.GetInterpolation() != UsdGeom.Tokens.vertex:
            out.append(f"{where}.primvars:{name}: interpolation {pv.GetInterpolation()!r}, expected 'vertex'")
        if pv.GetElementSize() != 1:
            out.append(f"{where}.primvars:{name}: elementSize {pv.GetElementSize()}, expected 1")
    for name in sorted(set(authored) - set(expected)):
        out.append(f"{where}: primvars:{name} is not an attribute of the cache")
    return out


def _cache_frame_findings(cache, frame, at, where, ids):
    """Point count and ids of one sample against frame ``frame`` of ``cache``."""
    n = 0 if ids is None else len(ids)
    if not cache.has_frame(frame):
        return [] if n == 0 else [f"{where} @{at}: {n} points but {cache.folder} has no frame {frame}"]
    try:
        cached = np.asarray(cache[frame]["id"])
    except FoamfxError as e:
        return [f"{e} (cannot compare {where} @{at})"]
    if n != len(cached):
        return [f"{where} @{at}: {n} points but {cache.path(frame)} holds {len(cached)}"]
    if ids is None or not np.array_equal(np.asarray(ids, dtype=np.int64), cached):
        return [f"{where}.ids @{at}: differ from the ids in {cache.path(frame)}"]
    return []


def _foam_value_findings(prim, where, t, at):
    from pxr import UsdGeom

    out = []
    api = UsdGeom.PrimvarsAPI(prim)
    for name, (test, want) in FOAM_RANGES.items():
        pv = api.GetPrimvar(name)
        value = pv.Get(t) if pv else None
        if value is None or len(value) == 0:
            continue
        v = np.asarray(value)
        bad = ~test(v)
        if bad.any():
            out.append(f"{where}.primvars:{name} @{at}: {int(bad.sum())} of {len(v)} values not {want} "
                       f"(min {v.min():g}, max {v.max():g})")
    pv = api.GetPrimvar(primvar_name("birth_frame"))
    value = pv.Get(t) if pv and not t.IsDefault() else None
    if value is not None and len(value) and np.asarray(value).max() > t.GetValue():
        late = int((np.asarray(value) > t.GetValue()).sum())
        out.append(f"{where}.primvars:{primvar_name('birth_frame')} @{at}: {late} of {len(value)} particles "
                   f"born after frame {t.GetValue():g}")
    return out


def particle_cache_findings(stage, label, caches):
    """Findings for every exported particle prim of ``stage`` against ``caches`` ({kind: Cache})."""
    from pxr import Usd, UsdGeom

    out = []
    for prim in stage.Traverse():
        instancer = prim.IsA(UsdGeom.PointInstancer)
        if not (instancer or prim.IsA(UsdGeom.Points)):
            continue
        kind = prim.GetCustomDataByKey("foamfx:cache")
        if kind not in DEFAULT_ATTRIBUTES:
            continue
        where = f"{label}: {prim.GetPath()}"
        cache = caches.get(kind)
        out += _schema_findings(prim, where, cache.attributes if cache else DEFAULT_ATTRIBUTES[kind])
        count_attr = prim.GetAttribute("positions" if instancer else "points")
        ids_attr = prim.GetAttribute("ids")
        for time in count_attr.GetTimeSamples():
            t = Usd.TimeCode(time)
            at = f"t={time:g}"
            if cache is not None:
                if float(time).is_integer():
                    out += _cache_frame_findings(cache, int(time), at, where, ids_attr.Get(t))
                else:
                    out.append(f"{where} @{at}: a sample between frames; the cache has whole frames only")
            if kind == "foam":
                out += _foam_value_findings(prim, where, t, at)
    return out
