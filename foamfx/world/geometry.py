"""Scene shapes and motions -> solver geometry objects (:mod:`foamfx.world.colliders`)."""

import math

from foamfx.core.errors import SceneError
from foamfx.scene.model import BoxShape, CylinderShape, MeshShape, SphereShape, UsdShape
from foamfx.world.colliders import Box, Collider, ColliderSet, Cylinder, Mesh, Motion, Sphere


def make_shape(model, scene, dx, key="shape"):
    """A solver shape from a scene shape table; meshes are resolved relative to the scene.

    ``key`` is the table's dotted key (``colliders.0.solid``): errors name it.
    """
    if isinstance(model, BoxShape):
        return Box(model.center, model.size, model.rotation, key=key)
    if isinstance(model, SphereShape):
        return Sphere(model.center, model.radius, key=key)
    if isinstance(model, CylinderShape):
        return Cylinder(model.center, model.radius, model.height, model.axis, key=key)
    if isinstance(model, MeshShape):
        return Mesh(scene.resolve(model.file), model.translate, model.rotate, model.scale, resolution=dx,
                    key=key)
    if isinstance(model, UsdShape):
        shape, motion = make_body(model, None, scene, dx, key)
        if motion is not None:
            raise SceneError(f"{key}: {model.file}: {model.prim} is animated; a still shape is needed here")
        return shape
    raise TypeError(f"unknown shape {model!r}")


def make_body(model, motion_model, scene, dx, key="shape", motion_key="motion"):
    """(shape, motion or None) of a scene shape table and its optional ``motion`` table.

    A USD prim brings its own motion when its file animates it
    (foamfx/world/usd_solids.py); any other shape moves by ``motion_model``.
    """
    if isinstance(model, UsdShape):
        from foamfx.world.usd_solids import usd_body

        shape, motion = usd_body(model, scene, dx, key, has_motion=motion_model is not None)
        return shape, motion if motion is not None else make_motion(motion_model, key=motion_key)
    return make_shape(model, scene, dx, key), make_motion(motion_model, key=motion_key)


def make_motion(model, key="motion"):
    if model is None:
        return None
    end = math.inf if model.end_time is None else model.end_time
    return Motion(model.linear_velocity, model.angular_velocity, model.pivot, model.ramp_time,
                  model.start_time, end, key=key)


def build_colliders(scene, grid):
    """The scene's ``[[colliders]]`` as a ColliderSet on ``grid``.

    A geometry error (named by its dotted key) is prefixed with the scene file.
    """
    try:
        colliders = [
            Collider(*make_body(c.solid, c.motion, scene, grid.dx, key=f"colliders.{i}.solid",
                                motion_key=f"colliders.{i}.motion"),
                     invert=c.invert, friction=c.friction, name=c.name or f"colliders.{i}")
            for i, c in enumerate(scene.model.colliders)
        ]
    except SceneError as e:
        if not str(e).startswith("colliders."):
            raise  # a mesh file's own error names that file
        label = getattr(scene, "label", None) or getattr(scene, "path", "scene")
        raise SceneError(f"{label}: {e}") from None
    return ColliderSet(colliders, grid)
