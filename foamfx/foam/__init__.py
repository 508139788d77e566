"""The foam pass: foam born, moved and dissolved over a finished water cache.

It reads only what the water cache holds (per frame, by persistent id) and
never imports :mod:`foamfx.solver`. ``foamfx foam`` (:mod:`foamfx.foam.foam_pass`)
runs, per frame f::

    motion        advect the living foam from frame f-1 to f (water interpolated
                  by id), angular-momentum transfer Eqs. (14)-(15), types, solids
    dissolution   lifespan from momentum (§3.2.3), screen-density culling, opacity
    birth         Birth.emit (birth.py): the maps Z, D (Eqs. 1-5, projection.py),
                  the curvature flow Eq. (9) and F (curvature.py), the regions C,
                  C* (Eqs. 6, 10) and their marching-squares triangles back in 3D
                  (Eqs. 7-8, regions.py), Weber-number emission (emission.py)
    write         one atomic foam frame and a full-precision checkpoint
                  (checkpoint.py); with --maps the maps as PNG/.npy (maps.py)

Motion and dissolution are ``(foam, water_prev, water, ctx, rng) -> stats``
stages listed by :func:`foamfx.foam.foam_pass.default_stages`; the first frame of a
pass gets births only. Settings are the scene's ``[foam]`` section
(:mod:`foamfx.scene.foam`, :mod:`foamfx.foam.settings` for ``--set``);
:mod:`foamfx.foam.auto` picks gamma and beta from the shot itself. See
docs/foam.md.
"""
