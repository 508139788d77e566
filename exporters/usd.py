"""One USD layer per frame: water and foam as point instancers (and points).

Prims (see docs/exporting.md for the full attribute table)::

    /foamfx                        Xform, the default prim
    /foamfx/water                  PointInstancer, one sphere per particle
    /foamfx/water/Prototypes/sphere  Sphere, radius = the particle radius
    /foamfx/foam                   PointInstancer (when a foam cache exists)
    /foamfx/waterPoints            Points (only with points=True / --points)
    /foamfx/foamPoints             Points

Every per-particle array is authored at time code ``frame`` only (never a
default value), so value clips can string the frame layers together. Arrays
go through ``Vt.*Array.FromNumpy`` with the dtype cast done explicitly first
(FromNumpy casts silently otherwise).
"""

import warnings

import numpy as np

from foamfx import __version__
from foamfx.io.atomic import atomic_path
from exporters import raster
from exporters.filecheck import require_whole
from exporters.layout import STEM, timed

#: Cache attributes with a dedicated schema property (everything else is a primvar).
SCHEMA_ATTRIBUTES = ("position", "velocity", "id")
#: Cache attributes whose primvar takes a name DCCs already know instead of the
#: camelCase of the cache name: ``displayOpacity`` is the Gprim opacity primvar
#: that Hydra (usdview, Omniverse) draws with and Houdini maps to ``Alpha``.
PRIMVAR_NAMES = {"opacity": "displayOpacity"}
FLT_MAX = float(np.finfo(np.float32).max)
ROOT_PATH = f"/{STEM}"


def camel_case(name):
    """``angular_momentum`` -> ``angularMomentum`` (primvar naming)."""
    head, *rest = name.split("_")
    return head + "".join(p[:1].upper() + p[1:] for p in rest)


def primvar_name(name):
    """The primvar a cache attribute becomes: :data:`PRIMVAR_NAMES`, else its camelCase."""
    return PRIMVAR_NAMES.get(name, camel_case(name))


def primvar_plan(attributes):
    """How each non-schema attribute becomes primvars.

    Returns a list of ``(cache name, primvar name, type key, component)``
    where the type key is one of ``"float"``, ``"int"``, ``"float2"``,
    ``"vector3f"`` (all on Blender's importer whitelist: never int64, half or
    double, pitfall P6) and ``component`` is None or the column written for
    attributes with more than three components (``name_0``, ``name_1``...).
    The primvar name is :func:`primvar_name` of the cache name.
    """
    plan = []
    for name, spec in attributes.items():
        if name in SCHEMA_ATTRIBUTES:
            continue
        kind = np.dtype(spec.dtype).kind
        if kind not in "fiub":
            warnings.warn(f"attribute {name!r} ({spec.dtype}) has no USD primvar type; not exported",
                          stacklevel=2)
            continue
        pv = primvar_name(name)
        if spec.components == 1:
            plan.append((name, pv, "float" if kind == "f" else "int", None))
        elif spec.components == 2:
            plan.append((name, pv, "float2", None))
        elif spec.components == 3:
            plan.append((name, pv, "vector3f", None))
        else:
            plan += [(name, f"{pv}_{c}", "float", c) for c in range(spec.components)]
    return plan


def sdf_type(key):
    """Sdf value type of a :func:`primvar_plan` type key."""
    from pxr import Sdf

    return {"float": Sdf.ValueTypeNames.FloatArray, "int": Sdf.ValueTypeNames.IntArray,
            "float2": Sdf.ValueTypeNames.Float2Array, "vector3f": Sdf.ValueTypeNames.Vector3fArray}[key]


def _vt_value(key, array, name):
    """Vt array of ``array`` after an explicit cast to the type's dtype (P5)."""
    from pxr import Vt

    if key == "int":
        if array.dtype.itemsize > 4 or array.dtype == np.uint32:
            info = np.iinfo(np.int32)
            if array.size and (array.min() < info.min or array.max() > info.max):
                warnings.warn(f"attribute {name!r} has values outside int32; not exported", stacklevel=3)
                return None
        return Vt.IntArray.FromNumpy(np.ascontiguousarray(array, dtype=np.int32))
    cls = {"float": Vt.FloatArray, "float2": Vt.Vec2fArray, "vector3f": Vt.Vec3fArray}[key]
    return cls.FromNumpy(np.ascontiguousarray(array, dtype=np.float32))


class VtArrays:
    """The Vt arrays of one particle set, converted from numpy once.

    Both prims of a set (instancer and ``--points``) share these: VtArrays
    are copy-on-write, so authoring one twice copies nothing, and the crate
    writer stores identical arrays once.
    """

    def __init__(self, pset):
        from pxr import Vt

        self.count = pset.count
        self.positions = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pset.arrays["position"], dtype=np.float32))
        self.ids = Vt.Int64Array.FromNumpy(np.ascontiguousarray(pset.arrays["id"], dtype=np.int64))
        # the ids again as the int32 primvar "id", since Blender reads no int64: their low 32 bits,
        # which are the ids themselves below 2^31 (the solver's and the foam pass's counters) and
        # stay unique while a shot's ids span less than 2^32
        ids = np.ascontiguousarray(pset.arrays["id"], dtype=np.int64)
        self.int_ids = Vt.IntArray.FromNumpy((ids & 0xFFFFFFFF).astype(np.uint32).view(np.int32))
        self.velocities = None
        if "velocity" in pset.arrays:
            self.velocities = Vt.Vec3fArray.FromNumpy(
                np.ascontiguousarray(pset.arrays["velocity"], dtype=np.float32))
        self.primvars = []
        for name, pv, key, component in primvar_plan(pset.attributes):
            array = pset.arrays[name] if component is None else pset.arrays[name][:, component]
            value = _vt_value(key, array, name)
            if value is not None:
                self.primvars.append((pv, key, value))

    def author_primvars(self, prim, time):
        from pxr import UsdGeom

        api = UsdGeom.PrimvarsAPI(prim)
        api.CreatePrimvar("id", sdf_type("int"), UsdGeom.Tokens.vertex).Set(self.int_ids, time)
        for pv, key, value in self.primvars:
            api.CreatePrimvar(pv, sdf_type(key), UsdGeom.Tokens.vertex).Set(value, time)


def _scales(pset):
    """Per-instance scales: radius attribute / prototype radius, else all 1 (filled in C++)."""
    from pxr import Gf, Vt

    if "radius" in pset.arrays and pset.attributes["radius"].components == 1:
        s = (pset.arrays["radius"] / pset.radius).astype(np.float32)
        return Vt.Vec3fArray.FromNumpy(np.repeat(s[:, None], 3, axis=1))
    return Vt.Vec3fArray(pset.count, Gf.Vec3f(1.0, 1.0, 1.0))


def _widths(pset):
    if "radius" in pset.arrays and pset.attributes["radius"].components == 1:
        return (2.0 * pset.arrays["radius"]).astype(np.float32)
    return np.full(pset.count, 2.0 * pset.radius, dtype=np.float32)


def write_instancer(stage, path, pset, time, vt=None):
    """Author ``pset`` as a UsdGeomPointInstancer at ``path`` for time code ``time``.

    ``vt`` is the set's :class:`VtArrays` when the caller already made them.
    """
    from pxr import Gf, UsdGeom, Vt

    vt = vt or VtArrays(pset)
    r = float(pset.radius)
    inst = UsdGeom.PointInstancer.Define(stage, path)
    protos = stage.DefinePrim(f"{path}/Prototypes", "Scope")
    sphere = UsdGeom.Sphere.Define(stage, protos.GetPath().AppendChild("sphere"))
    sphere.CreateRadiusAttr(r)
    sphere.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-r, -r, -r), Gf.Vec3f(r, r, r)]))
    inst.CreatePrototypesRel().SetTargets([sphere.GetPath()])

    n = vt.count
    scales = _scales(pset) if "radius" in pset.arrays else None
    inst.CreatePositionsAttr().Set(vt.positions, time)
    inst.CreateIdsAttr().Set(vt.ids, time)
    # filled in C++ (one prototype). No orientations (identity is the schema's fallback) and scales
    # only where a radius attribute sizes the instances: 20 B per instance saved
    inst.CreateProtoIndicesAttr().Set(Vt.IntArray(n, 0), time)
    if "radius" in pset.arrays:
        inst.CreateScalesAttr().Set(scales, time)
    if vt.velocities is not None:
        inst.CreateVelocitiesAttr().Set(vt.velocities, time)
    if "omega" in pset.arrays and "angular_velocities" in pset.extras:  # rad/s -> degrees/s (P8)
        inst.CreateAngularVelocitiesAttr().Set(
            Vt.Vec3fArray.FromNumpy(np.multiply(pset.arrays["omega"], np.float32(180.0 / np.pi),
                                                dtype=np.float32)), time)
    vt.author_primvars(inst.GetPrim(), time)

    out = np.empty((2, 3))
    positions = np.ascontiguousarray(pset.arrays["position"], dtype=np.float32)
    per_instance = np.asarray(scales) if "radius" in pset.arrays else np.zeros((0, 3), dtype=np.float32)
    raster.instancer_extent(positions, per_instance, np.full(3, -r), np.full(3, r), out)
    out = np.clip(out, -FLT_MAX, FLT_MAX)  # empty: USD's own empty range (+max, -max)
    inst.CreateExtentAttr().Set(Vt.Vec3fArray.FromNumpy(out.astype(np.float32)), time)
    inst.GetPrim().SetCustomDataByKey("foamfx:cache", pset.kind)
    inst.GetPrim().SetCustomDataByKey("foamfx:attributes", Vt.StringArray(sorted(pset.attributes)))
    return inst


def write_points(stage, path, pset, time, vt=None):
    """Author ``pset`` as UsdGeomPoints (widths = 2 * radius, pitfall P9)."""
    from pxr import Usd, UsdGeom, Vt

    vt = vt or VtArrays(pset)
    pts = UsdGeom.Points.Define(stage, path)
    pts.CreatePointsAttr().Set(vt.positions, time)
    pts.CreateIdsAttr().Set(vt.ids, time)
    pts.CreateWidthsAttr().Set(Vt.FloatArray.FromNumpy(_widths(pset)), time)
    pts.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    if vt.velocities is not None:
        pts.CreateVelocitiesAttr().Set(vt.velocities, time)
    vt.author_primvars(pts.GetPrim(), time)
    extent = UsdGeom.Boundable.ComputeExtentFromPlugins(pts, Usd.TimeCode(time))
    pts.CreateExtentAttr().Set(extent, time)
    pts.GetPrim().SetCustomDataByKey("foamfx:cache", pset.kind)
    pts.GetPrim().SetCustomDataByKey("foamfx:attributes", Vt.StringArray(sorted(pset.attributes)))
    return pts


def set_stage_metadata(stage, settings, start, end):
    """upAxis, metersPerUnit, fps = timeCodesPerSecond, time range, defaultPrim (P1)."""
    from pxr import UsdGeom

    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if settings["up_axis"] == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, settings["meters_per_unit"])
    stage.SetTimeCodesPerSecond(settings["fps"])
    stage.SetFramesPerSecond(settings["fps"])
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    layer = stage.GetRootLayer()
    layer.defaultPrim = STEM
    data = dict(layer.customLayerData)
    data["foamfx_version"] = __version__
    layer.customLayerData = data


def refresh_layer(path):
    """Reload ``path`` if this process still holds an older copy of it open.

    Files are replaced by rename, so a layer that an earlier stage opened
    would otherwise keep showing the previous content.
    """
    from pxr import Sdf

    layer = Sdf.Layer.Find(str(path))
    if layer is not None:
        layer.Reload(True)


def write_frame_layer(path, frame, sets, settings, points=False, timings=None):
    """Write frame ``frame`` of every particle set to one ``.usdc`` layer, atomically.

    Parameters
    ----------
    path : output ``.usdc`` path (its name carries the frame number).
    frame : int, the frame number = the USD time code of every sample.
    sets : list of layout.ParticleSet, one per cache (water, foam).
    settings : dict with fps, meters_per_unit, up_axis (layout.stage_settings).
    points : also write UsdGeomPoints prims next to the instancers.
    timings : optional dict, receives seconds per stage (author, save).
    """
    from pxr import Usd, UsdGeom

    with timed(timings, "author"):
        stage = Usd.Stage.CreateInMemory()
        UsdGeom.Xform.Define(stage, ROOT_PATH)
        set_stage_metadata(stage, settings, frame, frame)
        time = float(frame)
        for pset in sets:
            vt = VtArrays(pset)
            write_instancer(stage, f"{ROOT_PATH}/{pset.kind}", pset, time, vt)
            if points:
                write_points(stage, f"{ROOT_PATH}/{pset.kind}Points", pset, time, vt)
            del vt
    with timed(timings, "save"), atomic_path(path, check=require_whole) as tmp:
        stage.GetRootLayer().Export(str(tmp))
    with timed(timings, "free"):
        del stage
    refresh_layer(path)
    return path
