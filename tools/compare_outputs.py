"""Compare two `foamfx run` output folders: cache arrays, USD attributes, VDB grids (values, not bytes).

    python tools/compare_outputs.py OUT_A OUT_B     # exit 0 and IDENTICAL when they agree

Wall-clock timings in frame metadata are the only fields allowed to differ; a VDB file
carries a random UUID, so grids are compared by active voxels, values and transform.
"""
import sys, json
from pathlib import Path
import numpy as np

a, b = Path(sys.argv[1]), Path(sys.argv[2])
bad = []
n = {"npz": 0, "usd": 0, "vdb": 0}
for kind in ("water", "foam"):
    fa = sorted((a / kind).glob("frame_*.npz"))
    fb = sorted((b / kind).glob("frame_*.npz"))
    if [p.name for p in fa] != [p.name for p in fb]:
        bad.append(f"{kind}: frame lists differ {len(fa)} vs {len(fb)}")
    for pa in fa:
        pb = b / kind / pa.name
        if not pb.exists():
            continue
        za, zb = np.load(pa), np.load(pb)
        for k in za.files:
            if k == "__meta__":
                def strip(m):  # wall-clock timings are the only fields allowed to differ
                    return {k2: strip(v) for k2, v in m.items() if "seconds" not in k2} if isinstance(m, dict) else m
                ma, mb = strip(json.loads(str(za[k]))), strip(json.loads(str(zb[k])))
                if ma != mb: bad.append(f"{pa}: meta differs")
                continue
            if not np.array_equal(za[k], zb[k]):
                bad.append(f"{kind}/{pa.name}: {k} differs")
        n["npz"] += 1
from pxr import Usd
for la in sorted((a / "usd" / "frames").glob("*.usd*")):
    lb = b / "usd" / "frames" / la.name
    sa, sb = Usd.Stage.Open(str(la)), Usd.Stage.Open(str(lb))
    for prim in sa.Traverse():
        pb = sb.GetPrimAtPath(prim.GetPath())
        if not pb:
            bad.append(f"{la.name}: {prim.GetPath()} missing"); continue
        for attr in prim.GetAttributes():
            other = pb.GetAttribute(attr.GetName())
            for t in attr.GetTimeSamples() or [Usd.TimeCode.Default()]:
                va, vb = attr.Get(t), other.Get(t) if other else None
                if va is None and vb is None: continue
                try:
                    eq = np.array_equal(np.asarray(va), np.asarray(vb))
                except Exception:
                    eq = va == vb
                if not eq: bad.append(f"{la.name}: {attr.GetPath()} @ {t} differs")
    n["usd"] += 1
import pyopenvdb as vdb
for va in sorted((a / "vdb").glob("*.vdb")):
    vb_ = b / "vdb" / va.name
    ga = {g.name: g for g in vdb.readAll(str(va))[0]}
    gb = {g.name: g for g in vdb.readAll(str(vb_))[0]}
    if set(ga) != set(gb): bad.append(f"{va.name}: grids {sorted(ga)} vs {sorted(gb)}")
    for name in ga:
        A, B = ga[name], gb.get(name)
        if B is None: continue
        if A.evalActiveVoxelBoundingBox() != B.evalActiveVoxelBoundingBox() or A.activeVoxelCount() != B.activeVoxelCount():
            bad.append(f"{va.name}:{name} active voxels differ"); continue
        if A.activeVoxelCount() == 0:
            continue
        lo, hi = A.evalActiveVoxelBoundingBox()
        shape = tuple(int(h - l + 1) for l, h in zip(lo, hi))
        vec = "vec" in A.valueTypeName.lower()
        da = np.zeros(shape + ((3,) if vec else ()), dtype=np.float32); db = np.zeros_like(da)
        A.copyToArray(da, ijk=lo); B.copyToArray(db, ijk=lo)
        if not np.array_equal(da, db): bad.append(f"{va.name}:{name} values differ")
        if A.transform.voxelSize() != B.transform.voxelSize(): bad.append(f"{va.name}:{name} transform differs")
    n["vdb"] += 1
print(json.dumps(n), "compared")
print("\n".join(bad[:30]) if bad else "IDENTICAL")
sys.exit(1 if bad else 0)
