"""The foam pass: foam born, moved and dissolved over a finished water cache.

It reads only what the water cache holds (per frame, by persistent id) and
never imports :mod:`foamfx.solver`. Stages of one frame (``run.py``)::

    motion        advect the living foam from frame f-1 to f (water interpolated
                  by id), angular-momentum transfer Eqs. (14)-(15), types, solids
    dissolution   lifespan from momentum (§3.2.3), screen-density culling, opacity
    birth         projection maps Eqs. (1)-(5), curvature flow Eq. (9), regions
                  Eqs. (6), (10), marching squares, back to 3D Eqs. (7)-(8),
                  Weber-number emission
    write         one atomic foam frame (+ a full-precision checkpoint)

Parameters are the scene's ``[foam]`` section (:mod:`foamfx.foam.params`).
"""
