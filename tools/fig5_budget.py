"""Where the Fig. 5 blob's angular momentum goes: L_z after each stage of every substep.

Wraps the stages of one FlipSolver running the Fig. 5 scene (the solver's
options overridden from the command line) and sums, over the run, what each
stage changed in the particles' angular momentum about the centre of mass
(Sigma m x x v plus, for APIC, the sub-cell part; docs/angular_momentum.md,
"Fig. 5: where the solver's angular momentum went"):

  transfer   G2P of the unprojected P2G grid minus the substep's start
  pressure   G2P of the projected grid (before extrapolation) minus that
  extrap     what the extrapolation after the projection changes in G2P
  exchange   the angular stage's spin-flow exchange (feedback)
  torque     the spin the torque stage added (Eq. 12), not through the exchange
  advect     the move (C fixed)

Prints one JSON line per run (L(t)/L0 every 0.5 s, stage sums in units of L0,
the linear momentum the pressure moved over sum m|v|). A study tool, not a
benchmark: it runs G2P twice more per substep.

Usage: python tools/fig5_budget.py LABEL [--transfer apic] [--flip-ratio 0] [--advection particle]
           [--face-density particles] [--cfl 2] [--resolution 400] [--feedback] [--inertia paper]
           [--rk4] [--zero-affine]
"""

import argparse
import json
import time

import numpy as np

from foamfx.core.jit import njit
from foamfx.kernels import apic as transfer
from foamfx.solver import flip as flipmod
from foamfx.experiments import fig5
from foamfx.experiments.common import affine_angular_momentum, scene_from_dict

STAGES = ("transfer", "pressure", "extrap", "exchange", "torque", "advect")


def orbital(x, v, m, c):
    r = x - c
    return float(m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]).sum())


@njit
def _velocity(u, v, px, py, pz, ox, oy, oz, dx):
    a = transfer._gather_component(u, u, 0, px, py, pz, ox, oy, oz, dx, False, False)[0]
    b = transfer._gather_component(v, v, 1, px, py, pz, ox, oy, oz, dx, False, False)[0]
    return a, b


@njit
def advect_rk4(x, u, v, w, origin, dx, dt, midpoint, planar):
    """Classic RK4 through the MAC velocity (2D), the study's stand-in for advect_particles."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    for p in range(x.shape[0]):
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        k1x, k1y = _velocity(u, v, px, py, pz, ox, oy, oz, dx)
        k2x, k2y = _velocity(u, v, px + 0.5 * dt * k1x, py + 0.5 * dt * k1y, pz, ox, oy, oz, dx)
        k3x, k3y = _velocity(u, v, px + 0.5 * dt * k2x, py + 0.5 * dt * k2y, pz, ox, oy, oz, dx)
        k4x, k4y = _velocity(u, v, px + dt * k3x, py + dt * k3y, pz, ox, oy, oz, dx)
        x[p, 0] = px + dt * (k1x + 2 * k2x + 2 * k3x + k4x) / 6.0
        x[p, 1] = py + dt * (k1y + 2 * k2y + 2 * k3y + k4y) / 6.0


class Budget:
    """Stage sums of one solver's angular momentum changes (kg m^2/s)."""

    def __init__(self, solver, rk4=False):
        self.s = solver
        self.m = solver.particle_mass
        self.acc = dict.fromkeys(STAGES, 0.0)
        self.momentum_moved = 0.0
        self.momentum_scale = 0.0
        self._exchanged = 0.0
        self._install(rk4)

    def particles_L(self, x, v, C, c):
        s = self.s
        extra = affine_angular_momentum(x, C, s.grid.origin_array, s.grid.dx, self.m) if s.affine else 0.0
        return orbital(x, v, self.m, c) + extra

    def _install(self, rk4):
        s, b = self.s, self
        to_grid, project, advect, g2p = s._transfer_to_grid, s.pressure.project, s._advect, transfer.g2p

        def transfer_to_grid():
            p = s.particles
            b.c = p.x.mean(axis=0)
            b.start = b.particles_L(p.x, p.v, p.C, b.c)
            to_grid()
            b.faces_p2g = [f.copy() for f in s.faces]

        def pressure(*args, **kwargs):
            stats = project(*args, **kwargs)
            b.faces_projected = [f.copy() for f in s.faces]
            return stats

        def grid_to_particles(x, u, v, w, uo, vo, wo, origin, dx, r, upd, planar, vel, vel_out, C):
            tmp = np.empty_like(vel)
            Ct = np.zeros((len(x), 3, 3), np.float32)
            g2p(x, *b.faces_p2g, *b.faces_p2g, origin, dx, r, True, planar, vel, tmp, Ct)
            round_trip, momentum = b.particles_L(x, tmp, Ct, b.c), b.m * tmp.sum(0)
            g2p(x, *b.faces_projected, uo, vo, wo, origin, dx, r, True, planar, vel, tmp, Ct)
            projected = b.particles_L(x, tmp, Ct, b.c)
            b.momentum_moved += float(np.abs(b.m * tmp.sum(0) - momentum)[:2].sum())
            b.momentum_scale = b.m * float(np.abs(vel).sum())
            g2p(x, u, v, w, uo, vo, wo, origin, dx, r, upd, planar, vel, vel_out, C)
            b.after_g2p = b.particles_L(x, vel_out, C, b.c)
            b.acc["transfer"] += round_trip - b.start
            b.acc["pressure"] += projected - round_trip
            b.acc["extrap"] += b.after_g2p - projected
            b.spin_before = float(s.particles.L[:, 2].sum()) if s.angular is not None else 0.0

        def move(dt, t_new):
            p = s.particles
            before = b.particles_L(p.x, p.v, p.C, b.c)
            b.acc["exchange"] += before - b.after_g2p
            if s.angular is not None:
                exchanged = s.angular.exchanged["spin"][2] if s.angular.feedback else 0.0
                b.acc["torque"] += float(p.L[:, 2].sum()) - b.spin_before - (exchanged - b._exchanged)
                b._exchanged = exchanged
            advect(dt, t_new)
            b.acc["advect"] += b.particles_L(p.x, p.v, p.C, p.x.mean(axis=0)) - before

        s._transfer_to_grid, s.pressure.project, s._advect = transfer_to_grid, pressure, move
        # the solver calls transfer.g2p / advect_particles through its module: give it a copy
        module = type("transfer", (), {})()
        for name in dir(transfer):
            if not name.startswith("__"):
                setattr(module, name, getattr(transfer, name))
        module.g2p = grid_to_particles
        if rk4:
            module.advect_particles = advect_rk4
        flipmod.transfer = module


def solver_for(args):
    data = fig5.scene(args.feedback, args.resolution, fig5.DOMAIN, args.inertia)
    data["solver"].update({"transfer": args.transfer, "flip_ratio": args.flip_ratio, "cfl": args.cfl,
                           "advection": args.advection, "max_substeps": 64})
    data["solver"]["pressure"] = {"face_density": args.face_density}
    s = flipmod.FlipSolver(scene_from_dict(data, "fig5"))
    s.particles = fig5.blob(s, np.random.default_rng(5))
    if args.zero_affine and not s.particles.affine_dropped:
        s.particles.C[...] = 0.0
    s.next_id = fig5.PARTICLES
    s.resort()
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("label")
    ap.add_argument("--transfer", default="apic", choices=["apic", "flip"])
    ap.add_argument("--flip-ratio", type=float, default=0.0)
    ap.add_argument("--advection", default="particle", choices=["rk2", "euler", "particle"])
    ap.add_argument("--face-density", default="particles", choices=["uniform", "particles"])
    ap.add_argument("--cfl", type=float, default=2.0)
    ap.add_argument("--resolution", type=int, default=400)
    ap.add_argument("--feedback", action="store_true")
    ap.add_argument("--inertia", default="paper", choices=["paper", "scaled"])
    ap.add_argument("--rk4", action="store_true", help="classic RK4 through the grid instead of --advection")
    ap.add_argument("--zero-affine", action="store_true", help="start with C = 0 (the sub-cell part at 0)")
    ap.add_argument("--frames", type=int, default=int(fig5.DURATION * fig5.FPS))
    args = ap.parse_args(argv)
    t0 = time.time()
    s = solver_for(args)
    budget = Budget(s, args.rk4)
    p = s.particles
    L0 = budget.particles_L(p.x, p.v, p.C, p.x.mean(axis=0)) + (float(p.L[:, 2].sum()) if s.angular else 0.0)
    rows, substeps = [], 0
    for frame in range(args.frames):
        substeps += len(s.advance_frame())
        p = s.particles
        if (frame + 1) % int(fig5.FPS / 2) == 0:
            spin = float(p.L[:, 2].sum()) if s.angular else 0.0
            rows.append({"t": round(s.time, 6),
                         "total": (budget.particles_L(p.x, p.v, p.C, p.x.mean(axis=0)) + spin) / L0})
    print(json.dumps({"label": args.label, "args": vars(args), "substeps": substeps, "rows": rows,
                      "stages_over_L0": {k: v / L0 for k, v in budget.acc.items()},
                      "pressure_momentum_moved_over_sum_m_abs_v": budget.momentum_moved / budget.momentum_scale,
                      "seconds": round(time.time() - t0, 1)}))


if __name__ == "__main__":
    main()
