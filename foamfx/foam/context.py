"""What the foam pass knows about a shot: built from the water cache alone.

:class:`FoamContext` carries everything the stages of the foam pass share —
the ``[foam]`` settings, the projective camera, the water's grid spacing,
particle radius and mass, gravity, the domain box and the scene's solids.
:func:`context_from_water` builds it from a water cache's manifest (whose
``parameters`` are the validated scene the water was simulated with), so the
foam pass never imports the solver.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from pydantic import ValidationError

from foamfx.core.errors import CacheError
from foamfx.world.fields import ForceField
from foamfx.scene.foam import FoamSection
from foamfx.core.grid import MacGrid


@dataclass
class FoamContext:
    """Shared, read-only inputs of every foam stage.

    params : FoamSection            the scene's ``[foam]`` settings
    camera : foamfx.world.camera.Camera   the camera whose image plane is the projective space
    width, height : int             image size in pixels (= nodes * spacing)
    fps : float                     frames per second of the water cache
    dx : float, m                   water grid spacing
    particle_radius : float, m      water particle radius
    particle_mass : float, kg       water particle mass
    particle_inertia : float or None, kg m^2   the water particle's moment of inertia (Eq. 13),
                                    None for a cache without the angular stage
    gravity : (3,) float64, m/s^2   gravity plus uniform force fields
    lower, upper : (3,) float64, m  the domain box (walls)
    dim : int                       2 or 3
    colliders : ColliderSet or None the scene's solids (foamfx.world)
    scratch : dict                  buffers the motion stage writes again every frame (hundreds
                                    of MB at 2.5 M water: fresh memory each frame costs its page
                                    faults); no setting, not compared
    """

    params: FoamSection
    camera: object
    width: int
    height: int
    fps: float
    dx: float
    particle_radius: float
    particle_mass: float
    gravity: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    dim: int = 3
    colliders: Optional[object] = None
    particle_inertia: Optional[float] = None
    scratch: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def frame_dt(self):
        """Seconds between two cached frames."""
        return 1.0 / self.fps


def water_grid(manifest, where):
    """The water's MAC grid from a manifest's ``domain`` and ``dx``."""
    try:
        domain = manifest["domain"]
        shape = tuple(int(n) for n in domain["resolution"])
        origin = tuple(float(o) for o in domain["origin"])
        dx = float(manifest["dx"])
    except (KeyError, TypeError, ValueError) as e:
        raise CacheError(f"{where}: domain/dx: missing or malformed ({e})") from None
    if len(shape) != 3 or min(shape) < 1 or not dx > 0.0:
        raise CacheError(f"{where}: domain.resolution / dx: not a valid grid")
    return MacGrid(shape, dx, origin)


def water_scene(manifest, where):
    """The water's scene model (``foamfx.scene.model.Scene``) re-validated from its manifest."""
    from foamfx.scene.model import LoadedScene, Scene

    try:
        model = Scene.model_validate(manifest["parameters"])
    except (KeyError, TypeError) as e:
        raise CacheError(f"{where}: parameters: missing ({e})") from None
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        raise CacheError(f"{where}: parameters.{loc}: {err['msg']}") from None
    scene_path = Path(manifest.get("scene", {}).get("path", "scene.toml"))
    return LoadedScene(model, scene_path, manifest.get("scene", {}).get("preset"), manifest["parameters"])


def check_usd_files(manifest, where):
    """CacheError when a USD file the water was simulated with has changed since (its digest differs).

    The foam pass rebuilds the solids from the files: another file would
    keep foam out of solids the water never saw.
    """
    entries = manifest.get("usd_files") or {}
    if not entries:
        return
    from foamfx.core.errors import FoamfxError
    from foamfx.io.usd_stage import file_digest

    for key, entry in entries.items():
        try:
            digest = file_digest(entry["path"])
        except FoamfxError as e:
            raise CacheError(f"{where}: usd_files.{key}: {e}") from None
        except (KeyError, TypeError):
            raise CacheError(f"{where}: usd_files.{key}: malformed entry") from None
        if digest != entry.get("sha256"):
            raise CacheError(f"{where}: usd_files.{key}: {entry['path']} changed since the water was "
                             "simulated; simulate again (foamfx sim --force)")


def context_from_water(water, params, camera, with_colliders=True):
    """A :class:`FoamContext` for ``water`` (a :class:`foamfx.io.cache.Cache`) and ``params``.

    ``camera`` is a :class:`foamfx.world.camera.Camera`; the image is
    ``params.nodes * params.spacing`` pixels.
    """
    where = str(water.folder / "manifest.json")
    m = water.manifest
    grid = water_grid(m, where)
    scene = water_scene(m, where)
    colliders = None
    if with_colliders and scene.model.colliders:
        from foamfx.world.geometry import build_colliders

        check_usd_files(m, where)
        colliders = build_colliders(scene, grid)
    planar = grid.is_2d
    gravity = ForceField(scene.model.solver.gravity, scene.model.forces, planar).gravity
    try:
        radius = float(m["particle_radius"])
        mass = float(m["particle_mass"])
        inertia = m.get("particle_inertia")
        inertia = None if inertia is None else float(inertia)
    except (KeyError, TypeError, ValueError) as e:
        raise CacheError(f"{where}: particle_radius/particle_mass: missing or malformed ({e})") from None
    width = int(round(params.nodes[0] * params.spacing))
    height = int(round(params.nodes[1] * params.spacing))
    return FoamContext(params=params, camera=camera, width=width, height=height, fps=water.fps,
                       dx=grid.dx, particle_radius=radius, particle_mass=mass,
                       gravity=np.asarray(gravity, dtype=np.float64), lower=grid.origin_array.copy(),
                       upper=grid.origin_array + grid.size, dim=2 if planar else 3,
                       colliders=colliders, particle_inertia=inertia)
