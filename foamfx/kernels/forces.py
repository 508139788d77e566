"""External body forces on the MAC grid and at particles.

A force field is a (uniform) gravity vector plus any number of tornado swirls.
Tornadoes are packed as rows of a (m, 11) float64 array::

    [cx, cy, cz, ax, ay, az, radius, tangential, inward, updraft, strength]

with a unit ``axis``, core ``radius`` (m), the three accelerations (m/s^2) and
the ramp ``strength`` in [0, 1] at the current time. Inside the core each
component grows linearly with the distance r from the axis (solid-body-like),
outside it decays as radius / r, the usual Rankine profile.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_parallel, prange


@njit(inline="always")
def tornado_acceleration(px, py, pz, tornadoes):
    """Summed acceleration (m/s^2) of all tornado rows at one point."""
    axx = 0.0
    ayy = 0.0
    azz = 0.0
    for t in range(tornadoes.shape[0]):
        cx, cy, cz = tornadoes[t, 0], tornadoes[t, 1], tornadoes[t, 2]
        ex, ey, ez = tornadoes[t, 3], tornadoes[t, 4], tornadoes[t, 5]
        core = tornadoes[t, 6]
        strength = tornadoes[t, 10]
        if strength == 0.0:
            continue
        rx, ry, rz = px - cx, py - cy, pz - cz
        along = rx * ex + ry * ey + rz * ez
        rx -= along * ex
        ry -= along * ey
        rz -= along * ez
        r = math.sqrt(rx * rx + ry * ry + rz * rz)
        if r < 1e-12:
            profile = 0.0
            nx = 0.0
            ny = 0.0
            nz = 0.0
        else:
            profile = r / core if r < core else core / r
            nx, ny, nz = rx / r, ry / r, rz / r
        # tangential direction: axis x radial
        tx = ey * nz - ez * ny
        ty = ez * nx - ex * nz
        tz = ex * ny - ey * nx
        s = strength * profile
        axx += s * (tornadoes[t, 7] * tx - tornadoes[t, 8] * nx + tornadoes[t, 9] * ex)
        ayy += s * (tornadoes[t, 7] * ty - tornadoes[t, 8] * ny + tornadoes[t, 9] * ey)
        azz += s * (tornadoes[t, 7] * tz - tornadoes[t, 8] * nz + tornadoes[t, 9] * ez)
    return axx, ayy, azz


@njit_parallel
def apply_body_forces(grid, axis, gravity, tornadoes, origin, dx, dt):
    """grid += dt * a(x_face) for the face array of component ``axis`` (0, 1, 2).

    grid : face velocities (m/s), shape per :mod:`foamfx.core.grid`
    gravity : (3,) float64 m/s^2; tornadoes : (m, 11) float64 (module doc)
    """
    nx, ny, nz = grid.shape
    offx = 0.0 if axis == 0 else 0.5
    offy = 0.0 if axis == 1 else 0.5
    offz = 0.0 if axis == 2 else 0.5
    g = gravity[axis]
    for i in prange(nx):
        px = origin[0] + (i + offx) * dx
        for j in range(ny):
            py = origin[1] + (j + offy) * dx
            for k in range(nz):
                pz = origin[2] + (k + offz) * dx
                a = g
                if tornadoes.shape[0] > 0:
                    tx, ty, tz = tornado_acceleration(px, py, pz, tornadoes)
                    a += tx if axis == 0 else (ty if axis == 1 else tz)
                grid[i, j, k] += dt * a


@njit_parallel
def body_force_velocity_change(x, gravity, tornadoes, dt, planar, out):
    """Velocity change (m/s) the body forces give each particle over ``dt``.

    x : (n, 3) float64 m; out : (n, 3) float64. With ``planar`` (2D) z is 0.
    """
    for p in prange(x.shape[0]):
        ax, ay, az = gravity[0], gravity[1], gravity[2]
        if tornadoes.shape[0] > 0:
            tx, ty, tz = tornado_acceleration(x[p, 0], x[p, 1], x[p, 2], tornadoes)
            ax += tx
            ay += ty
            az += tz
        out[p, 0] = dt * ax
        out[p, 1] = dt * ay
        out[p, 2] = 0.0 if planar else dt * az


@njit_parallel
def enforce_solid_faces(grid, axis, cell_type, solid_velocity, solid_code):
    """Prescribe face velocities on solid boundaries (normal component only).

    Faces between a cell of type ``solid_code`` and anything take the solid's
    velocity from ``solid_velocity`` (same shape as ``grid``); the domain's
    outer faces along ``axis`` are walls at rest.
    """
    nx, ny, nz = grid.shape
    cnx, cny, cnz = cell_type.shape
    di = 1 if axis == 0 else 0
    dj = 1 if axis == 1 else 0
    dk = 1 if axis == 2 else 0
    n_along = cnx if axis == 0 else (cny if axis == 1 else cnz)
    for pi in prange(nx):
        i = np.int64(pi)  # prange indices may be unsigned; keep index arithmetic signed
        for j in range(ny):
            for k in range(nz):
                lo_i, lo_j, lo_k = i - di, j - dj, k - dk
                idx = i if axis == 0 else (j if axis == 1 else k)
                if idx == 0 or idx == n_along:
                    grid[i, j, k] = 0.0
                    continue
                # the face lies between cell (lo_i, lo_j, lo_k) and cell (i, j, k)
                if cell_type[lo_i, lo_j, lo_k] == solid_code or cell_type[i, j, k] == solid_code:
                    grid[i, j, k] = solid_velocity[i, j, k]
