"""Solids shared by the water solver and the foam pass: shapes, motions, signed distances.

Scene ``[[colliders]]`` become a :class:`~foamfx.world.colliders.ColliderSet`
(:func:`~foamfx.world.geometry.build_colliders`); both the solver and the foam
pass query it, and neither imports the other.
"""
