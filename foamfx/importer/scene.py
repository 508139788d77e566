"""The scene an import stands for: domain, cameras, colliders, gravity and particle properties.

Without ``--scene`` the domain is the data's bounds (over every imported
frame) padded by :data:`DOMAIN_PAD` cells, the camera frames that box as
``foamfx sim``'s default camera does, there are no colliders but the meshes
given with ``--collider`` and gravity is -9.81 m/s^2 along y. With
``--scene FILE`` (a foamfx scene) its domain, cameras, colliders, forces,
``[angular]`` and ``[foam]`` sections are used as given, so a re-imported
foamfx shot gets the foam settings it was simulated with.
"""

import hashlib
import math
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from foamfx.core.errors import FoamfxError, SceneError
from foamfx.io.water_manifest import default_camera
from foamfx.scene.model import Scene, deep_merge, load
from foamfx.core.constants import PAPER_INERTIA_FACTOR

#: Cells of padding around the data's bounds when the domain comes from the data.
DOMAIN_PAD = 2
#: foamfx's water: 2 x 2 x 2 particles per cell, so the grid spacing is twice the particle spacing.
PARTICLES_PER_AXIS = 2
#: k of the scaled moment of inertia I = k m h^2 per torque kernel (the solver's calibration,
#: docs/angular_momentum.md "Moment of inertia"; written here because foamfx.importer does
#: not import foamfx.solver).
SCALED_INERTIA = {"grid": 1.0 / 6.0, "exact": 2.0 / 11.0}


def _floats(a):
    return [float(v) for v in a]


class ImportScene:
    """What the manifest's ``parameters`` and the derivations need besides the particles."""

    def __init__(self, scene_file, source, water_dir, colliders, preset=None):
        self.water_dir = Path(water_dir)
        if preset is not None and scene_file is None:
            raise FoamfxError("--preset: needs --scene")
        self.loaded = load(scene_file, preset) if scene_file is not None else None
        self.preset = preset
        if self.loaded is not None:
            self.scene_path = self.loaded.path.resolve()
            self.raw = dict(self.loaded.raw)
            self.scene_hash = hashlib.sha256(Path(scene_file).read_bytes()).hexdigest()[:16]
            self.name = self.loaded.model.scene.name
        else:
            self.scene_path = (self.water_dir / "import.toml").resolve()  # meshes resolve beside the cache
            self.raw = {}
            self.scene_hash = None
            self.name = Path(str(source.path)).stem.split(".")[0] or "import"
        model = self.loaded.model if self.loaded is not None else None
        self.angular = (model.angular if model is not None else Scene.model_validate(
            {"scene": {"name": "x"}}).angular)
        g = np.asarray(model.solver.gravity if model is not None else [0.0, -9.81, 0.0], dtype=np.float64)
        for force in (model.forces if model is not None else []):
            if force.type == "uniform":
                g = g + np.asarray(force.acceleration)
        self.gravity = g
        self.density = float(model.solver.density) if model is not None else 1000.0
        self.colliders = [c.model_dump(mode="json") for c in model.colliders] if model is not None else []
        self.collider_keys = []
        for i, spec in enumerate(colliders or []):
            self.colliders.append(self._collider(spec, source, i))
            self.collider_keys.append(str(spec))
        self.lattice_origin = (_floats(model.domain.origin) if model is not None else None)

    def _collider(self, spec, source, i):
        """A scene ``[[colliders]]`` entry for ``--collider FILE`` or ``--collider /usd/prim/path``."""
        spec = str(spec)
        mesh_file = Path(spec).suffix.lower() in (".obj", ".stl", ".ply")
        if spec.startswith("/") and not mesh_file:
            from foamfx.importer.readers import collider_mesh_from_usd

            if source.kind != "usd":
                raise FoamfxError(f"--collider {spec}: a USD prim path needs a USD source")
            name = spec.rstrip("/").rsplit("/", 1)[-1] or f"collider{i}"
            obj = collider_mesh_from_usd(source.path, spec, self.water_dir / "colliders" / f"{name}.obj")
            return {"name": name, "solid": {"shape": "mesh", "file": str(obj.resolve())}}
        path = Path(spec)
        if not path.is_file():
            raise FoamfxError(f"--collider {spec}: no such mesh file")
        if not mesh_file:
            raise FoamfxError(f"--collider {spec}: not an OBJ, STL or PLY mesh")
        # a mesh file is in the source's units and axes
        rotate = [-90.0, 0.0, 0.0] if source.up_axis.upper() == "Z" else [0.0, 0.0, 0.0]
        return {"name": path.stem, "solid": {"shape": "mesh", "file": str(path.resolve()), "rotate": rotate,
                                             "scale": float(source.meters_per_unit)}}

    def particle_properties(self, spacing):
        """dx, radius, volume, mass, torque support h and inertia I from the particle spacing (m)."""
        if self.loaded is not None:  # a foamfx scene: its grid and its 2 x 2 x 2 seeding
            d = self.loaded.model.domain
            dx = float(max(d.size) / d.resolution)
            spacing = dx / PARTICLES_PER_AXIS
        else:
            dx = PARTICLES_PER_AXIS * float(spacing)
        volume = float(spacing) ** 3
        mass = self.density * volume
        a = self.angular
        h = a.support * dx
        if a.inertia == "paper":
            inertia = (a.inertia_factor or PAPER_INERTIA_FACTOR) * mass
        else:
            inertia = (a.inertia_factor or SCALED_INERTIA[a.method]) * mass * h * h
        return {"dx": dx, "spacing": float(spacing), "radius": 0.5 * float(spacing), "volume": volume,
                "mass": mass, "h": h, "inertia": inertia, "density": self.density}

    def domain_and_parameters(self, bounds, dx, frames, fps):
        """The manifest's ``domain`` and ``parameters`` (a valid foamfx scene)."""
        if self.loaded is not None:
            d = self.loaded.model.domain
            origin = np.asarray(d.origin, dtype=np.float64)
            shape = [max(1, int(round(s / dx))) for s in d.size]
            size = _floats(d.size)
            resolution = d.resolution
        else:
            lo = np.asarray(bounds[0], dtype=np.float64) - DOMAIN_PAD * dx
            hi = np.asarray(bounds[1], dtype=np.float64) + DOMAIN_PAD * dx
            shape = [max(1, int(math.ceil((b - a) / dx))) for a, b in zip(lo, hi)]
            origin, size, resolution = lo, [n * dx for n in shape], max(shape)
        if self.lattice_origin is None:
            self.lattice_origin = _floats(origin)
        override = {"scene": {"name": self.name, "fps": float(fps), "frames": [int(frames[0]), int(frames[-1])]},
                    "domain": {"origin": _floats(origin), "size": _floats(size), "resolution": int(resolution),
                               "dim": 3},
                    "colliders": self.colliders, "fluids": [], "emitters": []}
        raw = deep_merge(self.raw, override)
        raw["colliders"] = self.colliders
        if not raw.get("cameras"):
            raw["cameras"] = [default_camera(origin, size)]
        try:
            params = Scene.model_validate(raw).model_dump(mode="json")
        except ValidationError as e:
            err = e.errors()[0]
            raise SceneError(f"import: parameters.{'.'.join(str(p) for p in err['loc'])}: {err['msg']}") from None
        return {"origin": _floats(origin), "size": _floats(size), "resolution": shape}, params
