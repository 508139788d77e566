"""Emitters, the tornado force field and mesh colliders inside the solver."""

import numpy as np

from foamfx.solver.flip import FlipSolver
from foamfx.experiments.common import scene_from_dict
from helpers import SCENES, angular_momentum_about


def base(**sections):
    data = {"scene": {"name": "t", "fps": 24.0, "frames": [1, 25], "seed": 4},
            "domain": {"size": [1.0, 1.0, 1.0], "resolution": 16},
            "angular": {"enabled": False}}
    data.update(sections)
    return FlipSolver(scene_from_dict(data, "test"))


def test_emitter_adds_water_on_its_frames_at_its_velocity():
    solver = base(emitters=[{"volume": {"shape": "box", "center": [0.2, 0.7, 0.5], "size": [0.1, 0.1, 0.1]},
                             "velocity": [2.0, 0.0, 0.0], "frames": [1, 6]}])
    solver.initialize()
    assert len(solver.particles) == 0
    counts = []
    for _ in range(10):
        solver.advance_frame()
        counts.append(len(solver.particles))
    assert counts[0] > 0 and counts[4] > counts[0]
    assert counts[-1] == counts[6]  # nothing new after frame 6
    ids = solver.particles.id
    assert len(np.unique(ids)) == len(ids)
    # the stream left the nozzle moving along +x
    assert solver.particles.x[:, 0].max() > 0.4
    assert np.median(solver.particles.v[:, 0]) > 0.5


def test_rotating_emitter_turns_its_jet():
    solver = base(scene={"name": "t", "fps": 24.0, "frames": [1, 25], "seed": 4},
                  solver={"gravity": [0.0, 0.0, 0.0]},
                  emitters=[{"volume": {"shape": "sphere", "center": [0.5, 0.5, 0.5], "radius": 0.08},
                             "velocity": [1.5, 0.0, 0.0],
                             "motion": {"angular_velocity": [0.0, np.pi, 0.0]}}])  # half a turn per s
    solver.initialize()
    directions = []
    for frame in range(12):
        solver.advance_frame()
        if frame in (0, 11):
            inside = np.linalg.norm(solver.particles.x - 0.5, axis=1) < 0.05
            directions.append(solver.particles.v[inside].mean(axis=0))
    first, last = (d / np.linalg.norm(d) for d in directions)
    assert first[0] > 0.9  # starts along +x
    # after 0.5 s the emitter has turned by 90 degrees about +y: +x -> -z
    assert last[2] < -0.7 and abs(last[0]) < 0.5


def test_tornado_spins_the_water_about_its_axis_after_its_ramp():
    tornado = {"type": "tornado", "center": [0.5, 0.0, 0.5], "axis": [0.0, 1.0, 0.0], "radius": 0.15,
               "tangential": 4.0, "inward": 0.5, "updraft": 0.5, "start_time": 0.25, "ramp_time": 0.25}
    solver = base(fluids=[{"volume": {"shape": "box", "center": [0.5, 0.2, 0.5], "size": [1.0, 0.4, 1.0]}}],
                  forces=[tornado], solver={"cfl": 3.0})
    solver.initialize()
    spins = []
    for _ in range(18):
        solver.advance_frame()
        p = solver.particles
        spins.append(angular_momentum_about(p.x, p.v, solver.particle_mass, [0.5, 0.0, 0.5])[1])
    before = spins[4]  # t < 0.25 s: the field is off
    assert abs(before) < 1e-4 * spins[-1]
    assert spins[-1] > 0  # counter-clockwise seen from +y, as tangential > 0 means
    assert spins[-1] > spins[12] > spins[8]


def test_mesh_collider_keeps_water_out_of_the_u_corridor_walls():
    corridor = {"solid": {"shape": "mesh", "file": str(SCENES / "meshes" / "u_corridor.obj")}}
    # the corridor's walls and floor are 5 cm thick: resolve them with dx = 3.1 cm
    solver = base(domain={"size": [2.0, 1.0, 2.0], "resolution": 64},
                  fluids=[{"volume": {"shape": "box", "center": [0.45, 0.35, 0.9], "size": [0.4, 0.2, 1.2]}}],
                  colliders=[corridor])
    solver.initialize()
    n0 = len(solver.particles)
    assert n0 > 0
    for _ in range(8):
        solver.advance_frame()
    phi = solver.colliders.phi(solver.particles.x, solver.time)
    # walls under two cells thick are resolved only approximately (docs/solids.md):
    # a few particles sliding into the floor/wall corner may sit just inside
    assert (phi > 0.0).mean() > 0.999
    assert phi.min() > -0.5 * solver.grid.dx
    assert len(solver.particles) == n0
