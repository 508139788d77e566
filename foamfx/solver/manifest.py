"""What a simulated water cache records about its scene: the fingerprint and the manifest.

Shared by the FLIP solver (:mod:`foamfx.solver.simulate`) and prescribed water
(:mod:`foamfx.solver.prescribed`); the manifest's fields are spelled once, in
:mod:`foamfx.io.water_manifest`.
"""

import hashlib
import json

from foamfx.core.errors import FoamfxError, SceneError
from foamfx.io.water_manifest import clear_water, default_camera, water_manifest  # noqa: F401 (clear_water re-used)
from foamfx.scene.model import usd_shapes

#: [solver] keys that shape the run, not the water: left out of the fingerprint.
RUN_SETTINGS = ("checkpoint_every", "checkpoint_seconds")
#: Scene sections that only the output stages read: left out of the fingerprint.
OUTPUT_SECTIONS = ("export", "render", "cache")


def fingerprint(scene):
    """Hash of everything that shapes the simulation except the last frame number."""
    params = scene.model.model_dump(mode="json")
    params["scene"]["frames"] = params["scene"]["frames"][0]
    params["cameras"] = None  # cameras do not change the water
    params["foam"] = None  # nor do foam settings: re-tuning foam never re-simulates
    for section in OUTPUT_SECTIONS:  # nor export / render settings (dropped, not None: caches
        params.pop(section, None)    # written before these sections existed keep their fingerprint)
    for key in RUN_SETTINGS:  # nor how often the run checkpoints
        params["solver"].pop(key, None)
    usd = usd_digests(scene)
    if usd:  # a changed USD file re-simulates (added only then: other caches keep their fingerprint)
        params["usd_files"] = {key: entry["sha256"] for key, entry in usd.items()}
    text = json.dumps(params, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def usd_digests(scene):
    """{dotted key: {"path", "prim", "sha256"}} of the scene's USD solids and emitter volumes.

    The digest covers the file and every layer its stage uses (foamfx/io/usd_stage.py).
    """
    out = {}
    for key, shape in usd_shapes(scene.model):
        from foamfx.io.usd_stage import file_digest  # pxr only for scenes that use USD

        path = scene.resolve(shape.file)
        try:
            digest = file_digest(path)
        except FoamfxError as e:
            raise SceneError(f"{scene.label}: {key}.file: {e}") from None
        out[key] = {"path": str(path.resolve()), "prim": shape.prim, "sha256": digest}
    return out


def build_manifest(scene, solver, failures=None):
    """The water manifest of ``scene`` (a LoadedScene) simulated by ``solver`` (its grid and particle constants)."""
    m = scene.model
    g = solver.grid
    from foamfx.world.camera_usd import scene_camera_dicts

    cameras = (scene_camera_dicts(m.cameras, scene.path, m.scene.fps)
               or [default_camera(g.origin_array, g.size, g.is_2d)])
    return water_manifest(
        scene_name=m.scene.name, scene_path=scene.path.resolve(), preset=scene.preset,
        parameters=m.model_dump(mode="json"), fingerprint=fingerprint(scene), fps=m.scene.fps,
        frames=m.scene.frames, dx=g.dx, dim=m.domain.dim,
        domain={"origin": list(g.origin), "size": g.size.tolist(), "resolution": list(g.shape)},
        particle_radius=solver.particle_radius, particle_volume=solver.particle_volume,
        particle_mass=solver.particle_mass,
        particle_inertia=solver.angular.inertia if solver.angular is not None else None,
        cameras=cameras, seed=m.scene.seed, failures=failures, usd_files=usd_digests(scene))
