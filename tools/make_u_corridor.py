"""Write houdini_style_scenes/meshes/u_corridor.obj: a U-shaped open-top channel.

In plan (x, z) the channel's centre line runs down one straight leg, turns
through a half circle and comes back up the other leg; both leg ends are open.
The cross-section is a U (floor plus two walls), swept along the centre line
into one closed, outward-oriented solid. Metres, y up; it fits in the box
[0, 2] x [0, 1] x [0, 2].

Usage: python tools/make_u_corridor.py [OUT.obj]
"""

import sys
from pathlib import Path

import numpy as np

from foamfx.io.atomic import write_text

CHANNEL_WIDTH = 0.5     # m, inside, wall to wall
WALL = 0.05             # m, wall thickness
FLOOR = 0.05            # m, floor thickness
HEIGHT = 0.5            # m, floor bottom to wall top
BEND_RADIUS = 0.5       # m, centre-line radius of the half circle
LEG_LENGTH = 1.0        # m, straight part of each leg
BEND_SEGMENTS = 32
LEG_SEGMENTS = 10
CENTER_X = 1.0          # m, x of the bend centre
BEND_Z = 0.8            # m, z of the bend centre (legs run from here to +z)


def centre_line():
    """Centre-line points (k, 2) in (x, z) and unit lateral directions (k, 2)."""
    z_leg = BEND_Z + np.linspace(LEG_LENGTH, 0.0, LEG_SEGMENTS + 1)
    leg_a = np.stack([np.full_like(z_leg, CENTER_X - BEND_RADIUS), z_leg], axis=1)
    theta = np.linspace(np.pi, 2.0 * np.pi, BEND_SEGMENTS + 1)[1:-1]
    bend = np.stack([CENTER_X + BEND_RADIUS * np.cos(theta), BEND_Z + BEND_RADIUS * np.sin(theta)], axis=1)
    leg_b = np.stack([np.full_like(z_leg, CENTER_X + BEND_RADIUS), z_leg[::-1]], axis=1)
    path = np.concatenate([leg_a, bend, leg_b])
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    lateral = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # tangent turned +90 deg in (x, z)
    return path, lateral


def cross_section():
    """U polygon (8, 2) in (lateral offset, y), counter-clockwise."""
    a = 0.5 * CHANNEL_WIDTH + WALL
    b = 0.5 * CHANNEL_WIDTH
    return np.array([[-a, 0.0], [a, 0.0], [a, HEIGHT], [b, HEIGHT],
                     [b, FLOOR], [-b, FLOOR], [-b, HEIGHT], [-a, HEIGHT]])


def corridor():
    """Vertices (v, 3) and triangles (t, 3) of the swept, capped solid."""
    path, lateral = centre_line()
    section = cross_section()
    k, s = path.shape[0], section.shape[0]
    verts = np.empty((k, s, 3))
    verts[..., 0] = path[:, None, 0] + section[None, :, 0] * lateral[:, None, 0]
    verts[..., 1] = section[None, :, 1]
    verts[..., 2] = path[:, None, 1] + section[None, :, 0] * lateral[:, None, 1]
    verts = verts.reshape(-1, 3)
    ring = np.arange(k - 1)[:, None] * s
    edge = np.arange(s)[None, :]
    a = ring + edge
    b = ring + (edge + 1) % s
    sides = np.concatenate([np.stack([a, b, b + s], -1).reshape(-1, 3),
                            np.stack([a, b + s, a + s], -1).reshape(-1, 3)])
    cap = np.array([[0, 1, 4], [0, 4, 5], [1, 2, 3], [1, 3, 4], [5, 6, 7], [5, 7, 0]])
    tris = np.concatenate([sides, cap[:, ::-1], cap + (k - 1) * s])
    p = verts[tris]
    volume = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0
    if volume < 0.0:
        tris = tris[:, ::-1]
    return verts, tris


def obj_text(verts, tris):
    lines = ["# U-shaped open-top corridor, metres, y up (tools/make_u_corridor.py)"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
    lines += [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in tris]
    return "\n".join(lines) + "\n"


def main(argv):
    root = Path(__file__).resolve().parent.parent
    out = Path(argv[1]) if len(argv) > 1 else root / "houdini_style_scenes" / "meshes" / "u_corridor.obj"
    verts, tris = corridor()
    write_text(out, obj_text(verts, tris))
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    print(f"{out}: {len(verts)} vertices, {len(tris)} triangles, bounds {lo.round(3)} .. {hi.round(3)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
