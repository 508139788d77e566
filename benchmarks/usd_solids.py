"""The cost of a deforming USD collider: one SDF + velocity grid rebuild per new time.

A sphere of radius 0.2 m whose points pulse (time-sampled once a frame, as a
DCC writes a deforming mesh) is read as a ``shape = "usd"`` solid
(foamfx/world/usd_solids.py) at spacing ``1 / N`` m, the dx of an N^3 grid
on a 1 m domain. Each row is one (triangles, N): the median over ``--repeat``
new times of a rebuild (reading the points through pxr, the SDF grid of
foamfx/world/meshes.py, the closest-point velocity grid), the SDF grid's
nodes, and the share of that spent in the SDF build alone.
"""

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

DESCRIPTION = "deforming USD collider: seconds per SDF + velocity rebuild"


def add_arguments(parser):
    parser.add_argument("--cases", nargs="+", default=["12x24:16", "48x96:64", "96x192:64", "96x192:128"],
                        help="RINGSxSEGMENTS:N (sphere tessellation : grid cells per metre)")
    parser.add_argument("--repeat", type=int, default=5, help="rebuilds timed per case")


def sphere(rings, segments, radius=0.2, center=(0.5, 0.5, 0.5)):
    """UV sphere: points (v, 3), triangles (t, 3), outward."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], axis=-1).reshape(-1, 3)
    pts = np.concatenate([[[0.0, 1.0, 0.0]], ring, [[0.0, -1.0, 0.0]]]) * radius + np.asarray(center)
    tris = []
    for j in range(segments):
        k = (j + 1) % segments
        tris.append((0, 1 + k, 1 + j))
        last = 1 + (rings - 2) * segments
        tris.append((len(pts) - 1, last + j, last + k))
    for i in range(rings - 2):
        for j in range(segments):
            k = (j + 1) % segments
            a, b = 1 + i * segments + j, 1 + i * segments + k
            c, d = a + segments, b + segments
            tris += [(a, b, d), (a, d, c)]
    return pts, np.array(tris)


def write_pulsing_sphere(path, rings, segments, frames=30):
    from pxr import Gf, Usd, UsdGeom, Vt

    pts, tris = sphere(rings, segments)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)  # unauthored, USD's fallback is centimetres
    mesh = UsdGeom.Mesh.Define(stage, "/blob")
    mesh.CreateFaceVertexCountsAttr().Set([3] * len(tris))
    mesh.CreateFaceVertexIndicesAttr().Set([int(i) for i in tris.reshape(-1)])
    points = mesh.CreatePointsAttr()
    for f in range(1, frames + 1):
        scale = 1.0 + 0.1 * np.sin(f / 4.0)
        moved = 0.5 + (pts - 0.5) * scale
        points.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in moved]), f)
    stage.Save()
    return len(tris)


class _Scene:
    """The two scene facts a USD solid reads (fps, first frame) and where its file is."""

    def __init__(self, folder):
        from types import SimpleNamespace

        self.path = Path(folder) / "bench.toml"
        self.label = str(self.path)
        self.model = SimpleNamespace(scene=SimpleNamespace(fps=24.0, frames=[1, 30]))

    def resolve(self, relative):
        return self.path.parent / relative


def run(args):
    from foamfx.scene.model import UsdShape
    from foamfx.world import meshes
    from foamfx.world.usd_solids import usd_body

    rows = []
    with tempfile.TemporaryDirectory(prefix="foamfx-bench-usd-") as folder:
        for case in args.cases:
            tess, n = case.split(":")
            rings, segments = (int(v) for v in tess.split("x"))
            path = Path(folder) / f"blob_{rings}x{segments}_{n}.usda"
            triangles = write_pulsing_sphere(path, rings, segments)
            model = UsdShape(shape="usd", file=path.name, prim="/blob")
            shape, _ = usd_body(model, _Scene(folder), 1.0 / int(n), "colliders.0.solid")
            shape.at(0.01)  # compile / warm
            times, sdf_times = [], []
            for k in range(args.repeat):
                t = 0.05 + 0.37 * k / 24.0  # a new time code each time (between samples)
                start = time.perf_counter()
                shape.at(t)
                times.append(time.perf_counter() - start)
                pts = shape.source.world_points(shape.source.time_code(t))[shape.source.weld_first]
                start = time.perf_counter()
                meshes.build_sdf_grid(pts, shape.source.triangles, shape.resolution, shape.band_cells)
                sdf_times.append(time.perf_counter() - start)
            rows.append({"triangles": triangles, "N": int(n), "sdf_nodes": int(shape.phi_grid.size),
                         "rebuild_s": statistics.median(times), "sdf_only_s": statistics.median(sdf_times)})
    return rows
