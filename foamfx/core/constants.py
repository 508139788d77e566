"""Numbers fixed by the method, written once.

``PARTICLES_PER_CELL``: water particles seeded per grid cell (2 x 2 x 2, jittered;
the solver, prescribed water, the density correction, pre-flight and the foam
types' neighbour counts all assume it).
``PAPER_INERTIA_FACTOR``: the paper's k in a particle's inertia I = k m (Eq. 13,
Table 1), m^2.
"""

PARTICLES_PER_CELL = 8
PAPER_INERTIA_FACTOR = 1.0 / 30.0
