"""Lifespan and opacity of foam particles, once per frame (paper §3.2.3).

The rule (docs/foam_motion.md, "Dissolution"), per frame of dt seconds, with
m = min(|v| / momentum_speed, 1) the particle's momentum per unit mass
relative to the saturation speed and d the decay of its type::

    fading = lifespan <= threshold + fade_out
    not fading:  lifespan += dt d (gain m - 1)   (a gain never lifts it above
                                                   max(lifespan, lifespan_max),
                                                   a loss never below threshold
                                                   + fade_out - dt)
    fading:      lifespan -= dt                   (irreversible, any type)

and a particle whose lifespan falls below ``threshold`` is removed. Opacity::

    opacity = ramp(age / fade_in) * ramp((lifespan - threshold) / fade_out),
    ramp(z) = min(max(z, 0), 1)   (a zero fade time gives 1)
"""

import math

from foamfx.core.jit import njit_inline, njit_parallel, prange


@njit_inline
def ramp(value, length):
    """min(max(value / length, 0), 1); 1 when length is 0 (no ramp)."""
    if length <= 0.0:
        return 1.0
    z = value / length
    if z <= 0.0:
        return 0.0
    return 1.0 if z >= 1.0 else z


@njit_parallel
def update_lifespan(lifespan, v, foam_type, decay, dt, threshold, fade_out, momentum_speed, gain,
                    lifespan_max, alive_out):
    """Advance every lifespan by one frame (module doc), in place.

    lifespan : (n,) float64, s; v : (n, 3) float64, m/s; foam_type : (n,) int32;
    decay : (4,) float64, s/s per type (FOAM_TYPES order); dt : s; threshold,
    fade_out : s; momentum_speed : m/s; gain : s/s; lifespan_max : s.
    alive_out : (n,) bool, lifespan >= threshold afterwards.
    """
    fade_start = threshold + fade_out
    for f in prange(lifespan.shape[0]):
        life = lifespan[f]
        if life <= fade_start:
            life -= dt
        else:
            speed = math.sqrt(v[f, 0] * v[f, 0] + v[f, 1] * v[f, 1] + v[f, 2] * v[f, 2])
            m = min(speed / momentum_speed, 1.0)
            change = dt * decay[foam_type[f]] * (gain * m - 1.0)
            if change > 0.0:
                life = min(life + change, max(life, lifespan_max))
            else:  # a fast decay may reach the fade, never jump over it
                life = max(life + change, fade_start - dt)
        lifespan[f] = life
        alive_out[f] = life >= threshold


@njit_parallel
def opacity_ramps(age, lifespan, fade_in, threshold, fade_out, opacity_out):
    """opacity = ramp(age, fade_in) * ramp(lifespan - threshold, fade_out) (module doc).

    age, lifespan : (n,) float64, s; fade_in, threshold, fade_out : s; opacity_out : (n,) float64.
    """
    for f in prange(age.shape[0]):
        opacity_out[f] = ramp(age[f], fade_in) * ramp(lifespan[f] - threshold, fade_out)
