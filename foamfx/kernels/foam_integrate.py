"""Moving foam particles over one substep, by type (Ihmsen et al. 2012; docs/methods.md §2.5).

Every type integrates the same linear ODE exactly over the substep, with its
own constant coefficients::

    dv/dt = a + k (u - v)

- spray: a = g, k = spray drag, u = 0 (ballistic; with k = 0 exactly
  x0 + v0 t + g t^2 / 2);
- bubble: a = -k_b g (buoyancy), k = bubble drag, u = the transferred water
  velocity at the particle;
- surface and fast-surface foam carry no inertia: v = u (fast-surface foam
  moves with the water); surface foam's position is also pulled towards the
  neighbour fraction ``surface_level`` (a correction of x, not part of v).

The exact solution makes the drag stable for any substep (no k dt < 2
limit). Particles stay inside the domain box shrunk by ``margin``: a crossing
coordinate is put back on the bound and the outward velocity component is
zeroed. With dim == 2 the z coordinate and velocity are left alone (z
velocity 0).
"""

import math

from foamfx.core.jit import njit_parallel, prange
from foamfx.kernels.foam_sample import BUBBLE, SPRAY, SURFACE


@njit_parallel
def integrate_types(x, v, foam_type, u, frac, grad, dt, gravity, spray_drag, bubble_buoyancy,
                    bubble_drag, surface_hold, surface_level, h, lower, upper, margin, dim):
    """One substep of every foam particle, in place (module doc).

    x, v : (n, 3) float64, m and m/s, updated; foam_type : (n,) int32 (from
    :func:`foamfx.kernels.foam_sample.sample_water`); u : (n, 3) m/s, water
    velocity at the particle with Eq. (15); frac : (n,) neighbour fraction phi;
    grad : (n, 3) 1/m, grad phi; dt : s (0: only set v, as at the end of a
    frame); gravity : (3,) m/s^2; spray_drag, bubble_drag, surface_hold : 1/s;
    bubble_buoyancy : k_b; surface_level : the phi surface foam is held at;
    h : m, kernel support (the hold moves at most h/2 per step);
    lower, upper : (3,) m, domain box; margin : m; dim : 2 or 3.
    """
    hold_rate = surface_hold
    if dt > 0.0 and surface_hold * dt > 1.0:
        hold_rate = 1.0 / dt  # never more than the whole correction in one substep
    naxes = 2 if dim == 2 else 3
    for f in prange(x.shape[0]):
        t = foam_type[f]
        if t == SPRAY or t == BUBBLE:
            if t == SPRAY:
                k = spray_drag
                sa = 1.0
                target = 0.0
            else:
                k = bubble_drag
                sa = -bubble_buoyancy
                target = 1.0
            small = k * dt < 1e-12
            e = 1.0
            g = dt
            if not small:
                e = math.exp(-k * dt)
                g = -math.expm1(-k * dt) / k
            for c in range(naxes):
                acc = sa * gravity[c]
                v0 = v[f, c]
                uc = target * u[f, c]
                if small:  # second order in k dt; exact for k = 0
                    x[f, c] += v0 * dt + 0.5 * (acc + k * (uc - v0)) * dt * dt
                    v[f, c] = v0 + (acc + k * (uc - v0)) * dt
                else:  # v_inf = u + acc / k; v = v_inf + (v0 - v_inf) e^(-k t)
                    vinf = uc + acc / k
                    x[f, c] += vinf * dt + (v0 - vinf) * g
                    v[f, c] = vinf + (v0 - vinf) * e
        else:
            hx = 0.0
            hy = 0.0
            hz = 0.0
            if t == SURFACE and hold_rate > 0.0:
                gn = grad[f, 0] * grad[f, 0] + grad[f, 1] * grad[f, 1] + grad[f, 2] * grad[f, 2]
                if gn > 0.0:
                    # one Newton step towards phi = surface_level, at most h / 2 long
                    s = (surface_level - frac[f]) / gn
                    length = abs(s) * math.sqrt(gn)
                    if length > 0.5 * h:
                        s *= 0.5 * h / length
                    hx = hold_rate * s * grad[f, 0]
                    hy = hold_rate * s * grad[f, 1]
                    hz = hold_rate * s * grad[f, 2]
            # the hold corrects the position; the velocity stays the water's (motion blur)
            v[f, 0] = u[f, 0]
            v[f, 1] = u[f, 1]
            v[f, 2] = u[f, 2]
            x[f, 0] += (u[f, 0] + hx) * dt
            x[f, 1] += (u[f, 1] + hy) * dt
            if naxes == 3:
                x[f, 2] += (u[f, 2] + hz) * dt
        if dim == 2:
            v[f, 2] = 0.0
        for c in range(naxes):
            lo = lower[c] + margin
            hi = upper[c] - margin
            if x[f, c] < lo:
                x[f, c] = lo
                if v[f, c] < 0.0:
                    v[f, c] = 0.0
            elif x[f, c] > hi:
                x[f, c] = hi
                if v[f, c] > 0.0:
                    v[f, c] = 0.0
