"""The dissolution stage of the foam pass (paper §3.2.3): lifespan, culling, opacity.

Once per frame, after :func:`foamfx.foam.motion.advance`, :func:`dissolve`

1. advances every lifespan by the frame's duration from the particle's
   momentum (the exact rule is in :mod:`foamfx.kernels.foam_dissolve` and
   docs/foam_motion.md): foam that keeps moving keeps living, foam on still
   water loses one second per second and is gone within its lifespan;
2. optionally culls foam where the screen is crowded (Kim and Lee's screen
   density): in each ``screen_cell`` x ``screen_cell`` pixel cell holding more
   than ``screen_density`` particles per pixel, each particle starts fading
   with probability 1 - capacity / count. Culled foam fades out over
   ``fade_out``; it is never deleted outright;
3. removes particles whose lifespan fell below ``threshold``;
4. sets the opacity ramps: in over ``fade_in`` after birth, out over the last
   ``fade_out`` seconds of life. A particle is removed only after a frame at
   opacity below frame_dt / fade_out, and a newborn (age 0) starts at 0, so
   foam never pops in or out between frames.
"""

import numpy as np

from foamfx.io.cache import FOAM_TYPES
from foamfx.core.errors import NumericalError
from foamfx.kernels import foam_dissolve


def _decay(params):
    d = params.dissolution
    by_name = {"spray": d.spray_decay, "surface": d.surface_decay, "fast_surface": d.fast_surface_decay,
               "bubble": d.bubble_decay}
    out = np.zeros(len(FOAM_TYPES))
    for name, code in FOAM_TYPES.items():
        out[code] = by_name[name]
    return out


def initial_lifespan(potential, ctx, rng):
    """Lifespan at birth (s): lifespan_min + potential * U(0, 1) * (lifespan_max - lifespan_min).

    potential : (n,) in [0, 1] (clipped), how strongly the foam was made
    (Ihmsen et al.'s rule, docs/methods.md §2.5); rng : numpy Generator. Returns (n,) float64.
    """
    d = ctx.params.dissolution
    potential = np.clip(np.asarray(potential, dtype=np.float64).reshape(-1), 0.0, 1.0)
    return d.lifespan_min + potential * rng.random(potential.shape[0]) * (d.lifespan_max - d.lifespan_min)


def opacity(age, lifespan, ctx):
    """The opacity ramps for ages and lifespans (s), (n,) float64 in [0, 1]; births call this too."""
    d = ctx.params.dissolution
    age = np.ascontiguousarray(age, dtype=np.float64).reshape(-1)
    lifespan = np.ascontiguousarray(lifespan, dtype=np.float64).reshape(-1)
    out = np.empty_like(age)
    foam_dissolve.opacity_ramps(age, lifespan, float(d.fade_in), float(d.threshold), float(d.fade_out), out)
    return out


def screen_positions(x, camera, width, height):
    """Pixel coordinates (n, 2) of world points (n, 3) m and a mask (n,) of those in view.

    Pixel (0, 0) is the image's top-left corner; x grows right, y down.
    Points behind the camera or outside the image are masked out.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    m = camera.view_projection(width, height)
    clip = x @ m[:3, :3].T + m[:3, 3]
    w = x @ m[3, :3] + m[3, 3]
    front = w > camera.near
    safe = np.where(front, w, 1.0)
    px = (clip[:, 0] / safe + 1.0) * (0.5 * width)
    py = (1.0 - clip[:, 1] / safe) * (0.5 * height)
    inside = front & (px >= 0) & (px < width) & (py >= 0) & (py < height)
    return np.stack([px, py], axis=1), inside


def screen_density_cull(foam, ctx, rng):
    """Start fading foam in crowded screen cells (Kim and Lee); returns how many started (in place)."""
    d = ctx.params.dissolution
    if d.screen_density <= 0.0 or len(foam) == 0:
        return 0
    pix, inside = screen_positions(foam.x, ctx.camera, ctx.width, ctx.height)
    cell = int(d.screen_cell)
    ncx = -(-int(ctx.width) // cell)
    ncy = -(-int(ctx.height) // cell)
    ids = np.full(len(foam), -1, dtype=np.int64)
    ids[inside] = (pix[inside, 1] // cell).astype(np.int64) * ncx + (pix[inside, 0] // cell).astype(np.int64)
    counts = np.bincount(ids[inside], minlength=ncx * ncy)
    capacity = d.screen_density * cell * cell
    crowd = np.zeros(len(foam))
    crowd[inside] = counts[ids[inside]]
    chance = np.where(crowd > capacity, 1.0 - capacity / np.maximum(crowd, 1.0), 0.0)
    fade_start = d.threshold + d.fade_out
    candidates = foam.lifespan > fade_start
    cull = candidates & (rng.random(len(foam)) < chance)
    foam.lifespan[cull] = fade_start
    return int(cull.sum())


def dissolve(foam, ctx, rng):
    """Lifespan, screen-density culling, removal and opacity for one frame (module doc), in place.

    foam : FoamParticles (after motion); ctx : FoamContext; rng : numpy
    Generator (culling only). Returns stats: count before/after, removed by
    cause, culled (started fading), the largest opacity a removed particle had
    on its last frame, mean lifespan and opacity.
    """
    d = ctx.params.dissolution
    n = len(foam)
    dt = float(ctx.frame_dt)
    if n and not np.isfinite(foam.lifespan).all():
        raise NumericalError("foam dissolution: lifespan values are NaN or Inf")
    alive = np.empty(n, dtype=np.bool_)
    foam_dissolve.update_lifespan(foam.lifespan, foam.v, foam.foam_type, _decay(ctx.params), dt,
                                  float(d.threshold), float(d.fade_out), float(d.momentum_speed),
                                  float(d.momentum_gain), float(d.lifespan_max), alive)
    culled = screen_density_cull(foam, ctx, rng)
    removed = ~alive
    last_opacity = float(foam.opacity[removed].max()) if removed.any() else 0.0
    if removed.any():
        foam.keep(alive)
    foam_dissolve.opacity_ramps(foam.age, foam.lifespan, float(d.fade_in), float(d.threshold),
                                float(d.fade_out), foam.opacity)
    return {"count_before": n, "count": len(foam), "removed": {"lifespan": int(removed.sum())},
            "culled": culled, "removed_max_opacity": last_opacity,
            "opacity_bound": dt / d.fade_out if d.fade_out > 0 else 1.0,
            "mean_lifespan": float(foam.lifespan.mean()) if len(foam) else 0.0,
            "mean_opacity": float(foam.opacity.mean()) if len(foam) else 0.0}
