"""Particle <-> MAC grid transfers: APIC (Jiang et al. 2015) with a FLIP/PIC blend.

Weights are trilinear ("tent") per velocity component on its own staggered
grid (see :mod:`foamfx.core.grid`). The affine matrix ``C`` of a particle has rows
``c_a = grad(v_a)`` (1/s), so ``C[a, b] = d v_a / d x_b`` in world units; on
G2P it is the gradient of the interpolated component (mantaflow's MAC APIC),
and on P2G it adds ``w * c_a . (x_face - x_p)`` to each face's momentum.

P2G, a gather over runs of face x-planes on the same stencil, is
:mod:`foamfx.kernels.p2g`; this module has the stencil, G2P, the faces'
normalisation and the advection through the grid.
"""

import math

from foamfx.core.jit import njit, njit_parallel, prange


@njit(inline="always")
def axis_stencil(g, n):
    """``(lo, hi, frac)`` of the tent stencil at grid coordinate ``g`` (cells) on ``n`` faces.

    ``lo = floor(g)`` clamped into [0, max(n - 2, 0)], ``hi = min(lo + 1, n - 1)``,
    ``frac = g - lo`` clamped into [0, 1]: one axis of :func:`component_stencil`.
    """
    lo = min(max(int(math.floor(g)), 0), max(n - 2, 0))
    return lo, min(lo + 1, n - 1), min(max(g - lo, 0.0), 1.0)


@njit(inline="always")
def component_stencil(px, py, pz, a, ox, oy, oz, dx, nx, ny, nz):
    """Base indices and fractions of the trilinear stencil of component ``a``.

    ``nx, ny, nz`` are the shape of that component's face array. Returns
    ``(i0, j0, k0, i1, j1, k1, fx, fy, fz)``; indices are clamped into the
    array and fractions into [0, 1], so a one-cell slab (2D) keeps full weight
    on its single layer.
    """
    gx = (px - ox) / dx - (0.0 if a == 0 else 0.5)
    gy = (py - oy) / dx - (0.0 if a == 1 else 0.5)
    gz = (pz - oz) / dx - (0.0 if a == 2 else 0.5)
    i0 = min(max(int(math.floor(gx)), 0), max(nx - 2, 0))
    j0 = min(max(int(math.floor(gy)), 0), max(ny - 2, 0))
    k0 = min(max(int(math.floor(gz)), 0), max(nz - 2, 0))
    fx = min(max(gx - i0, 0.0), 1.0)
    fy = min(max(gy - j0, 0.0), 1.0)
    fz = min(max(gz - k0, 0.0), 1.0)
    i1 = min(i0 + 1, nx - 1)
    j1 = min(j0 + 1, ny - 1)
    k1 = min(k0 + 1, nz - 1)
    return i0, j0, k0, i1, j1, k1, fx, fy, fz


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def normalise_faces(num, den, out):
    """out = num / den where den > 0, else 0. All (face shape) float64."""
    nx, ny, nz = num.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                d = den[i, j, k]
                out[i, j, k] = num[i, j, k] / d if d > 0.0 else 0.0


@njit(inline="always")
def _gather_component(grid, grid_old, a, px, py, pz, ox, oy, oz, dx, want_grad, want_delta):
    """Interpolated value, its gradient (3) and the FLIP increment of component ``a``."""
    nx, ny, nz = grid.shape
    i0, j0, k0, i1, j1, k1, fx, fy, fz = component_stencil(px, py, pz, a, ox, oy, oz, dx, nx, ny, nz)
    val = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    delta = 0.0
    inv = 1.0 / dx
    for di in range(2):
        i = i1 if di else i0
        wx = fx if di else 1.0 - fx
        dwx = inv if di else -inv
        for dj in range(2):
            j = j1 if dj else j0
            wy = fy if dj else 1.0 - fy
            dwy = inv if dj else -inv
            for dk in range(2):
                k = k1 if dk else k0
                wz = fz if dk else 1.0 - fz
                dwz = inv if dk else -inv
                g = grid[i, j, k]
                val += wx * wy * wz * g
                if want_grad:
                    gx += dwx * wy * wz * g
                    gy += wx * dwy * wz * g
                    gz += wx * wy * dwz * g
                if want_delta:
                    delta += wx * wy * wz * (g - grid_old[i, j, k])
    return val, gx, gy, gz, delta


@njit_parallel
def g2p(x, u, v, w, u_old, v_old, w_old, origin, dx, flip_ratio, update_affine, planar,
        vel, vel_out, C):
    """Grid to particles: ``vel_out <- r (vel + du) + (1 - r) v_pic``, and ``C <- grad v``.

    x : (n, 3) float64, m
    u, v, w : face velocities after projection (float64, m/s); ``*_old`` before forces
    flip_ratio : r in [0, 1]; 0 is pure (A)PIC
    update_affine : write C (n, 3, 3) float32 (APIC rows c_a = grad v_a, 1/s)
    planar : 2D slab run: z velocity and every z derivative are zeroed
    vel : (n, 3) float64, m/s, the particles' velocity before the update
    vel_out : (n, 3) float64 out, m/s; may be ``vel`` itself (in place)
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    want_delta = flip_ratio > 0.0
    for p in prange(x.shape[0]):
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        for a in range(3):
            before = vel[p, a]
            grid = u if a == 0 else (v if a == 1 else w)
            old = u_old if a == 0 else (v_old if a == 1 else w_old)
            val, gx, gy, gz, delta = _gather_component(grid, old, a, px, py, pz, ox, oy, oz, dx,
                                                       update_affine, want_delta)
            if planar and a == 2:
                after = 0.0
                val = 0.0
                gx = 0.0
                gy = 0.0
                gz = 0.0
            else:
                after = flip_ratio * (before + delta) + (1.0 - flip_ratio) * val
            vel_out[p, a] = after
            if planar:
                gz = 0.0
            if update_affine:
                C[p, a, 0] = gx
                C[p, a, 1] = gy
                C[p, a, 2] = gz


@njit_parallel
def advect_particles(x, u, v, w, origin, dx, dt, midpoint, planar):
    """Move particles through the MAC velocity field, in place.

    x : (n, 3) float64, m. With ``midpoint`` (RK2) the velocity is sampled at
    x + dt/2 * u(x), else at x (explicit Euler). ``planar`` keeps z fixed.
    Each particle only reads the grid and writes its own row.
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    for p in prange(x.shape[0]):
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        vx, _, _, _, _ = _gather_component(u, u, 0, px, py, pz, ox, oy, oz, dx, False, False)
        vy, _, _, _, _ = _gather_component(v, v, 1, px, py, pz, ox, oy, oz, dx, False, False)
        vz = 0.0
        if not planar:
            vz, _, _, _, _ = _gather_component(w, w, 2, px, py, pz, ox, oy, oz, dx, False, False)
        if midpoint:
            mx, my, mz = px + 0.5 * dt * vx, py + 0.5 * dt * vy, pz + 0.5 * dt * vz
            vx, _, _, _, _ = _gather_component(u, u, 0, mx, my, mz, ox, oy, oz, dx, False, False)
            vy, _, _, _, _ = _gather_component(v, v, 1, mx, my, mz, ox, oy, oz, dx, False, False)
            if not planar:
                vz, _, _, _, _ = _gather_component(w, w, 2, mx, my, mz, ox, oy, oz, dx, False, False)
        x[p, 0] = px + dt * vx
        x[p, 1] = py + dt * vy
        x[p, 2] = pz + dt * vz


@njit_parallel
def advect_with_velocity(x, vel, dt, planar):
    """Move every particle by its own velocity, in place: x += dt * vel (symplectic Euler).

    x : (n, 3) float64, m; vel : (n, 3) float64, m/s, the velocity the particle
    carries after every stage of the substep (G2P, the angular stage's exchange);
    dt : s; ``planar`` keeps z fixed. The displacement is parallel to the
    velocity, so sum m x x v (about any point) is unchanged by the move: the
    advection of Jiang et al. 2015's angular-momentum-conserving APIC. Through
    the grid velocity (``advect_particles``) a path bends ahead of the velocity
    it carries and the orbital angular momentum of a rotation is lost by
    about (Omega dt)^2 / 2 per substep (docs/angular_momentum.md, "Fig. 5").
    """
    for p in prange(x.shape[0]):
        x[p, 0] += dt * vel[p, 0]
        x[p, 1] += dt * vel[p, 1]
        if not planar:
            x[p, 2] += dt * vel[p, 2]

