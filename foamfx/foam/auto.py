"""Automatic thresholds: gamma and beta from the shot's own d and f (a query pass).

Thresholds that suit one scene give no foam in another (a different scale,
fps or substep count: FLIP Fluids #373, #516, #526; mantaflow's #36). Like
SPlisHSPlasH's FoamGenerator, which sets its potential limits from a pass over
the whole sequence, the automatic mode first builds the maps of
``auto_frames`` frames spread evenly over the shot, then sets

    gamma = max(quantile of d over every water node, auto_gamma_min)
    beta  = quantile of f over the nodes of C = {d > gamma}

(quantiles ``auto_gamma_quantile``, ``auto_beta_quantile``; default: the more
accelerated half of the water the camera sees is C, the most curved tenth of C
is C*; on the dam break that gives gamma 4.6-8.5 m/s^2 and beta 10.7-12.9 1/m
from 16^3 to 64^3, next to the fixed defaults 4 and 10). The floor ``auto_gamma_min`` (m/s^2) keeps still water foam-free: its d
is ~0 everywhere, and a quantile of nothing but noise would otherwise make all
of it a candidate. The first frame of a shot is skipped when others exist
(the water cache has no frame before it, so its d is 0 by definition).
"""

import numpy as np

from foamfx.foam.water import WaterFrame


def sample_frames(frames, count):
    """``count`` frames spread evenly over ``frames`` (all of them when fewer), first frame skipped."""
    frames = list(frames)
    if len(frames) > 1:
        frames = frames[1:]
    if len(frames) <= count:
        return frames
    picks = np.linspace(0, len(frames) - 1, count).round().astype(int)
    return [frames[i] for i in sorted(set(picks.tolist()))]


def choose_thresholds(water, frames, ctx, birth, progress=None, gamma=None, beta=None):
    """{"gamma", "beta", "frames", ...} from a query pass over ``frames`` of cache ``water``.

    ``birth`` is a :class:`foamfx.foam.birth.Birth` (its maps are used, its
    thresholds are not); ``progress`` is called once per frame. A ``gamma`` or
    ``beta`` given (``--gamma``, ``--beta``) is kept and only the other chosen.
    """
    p = ctx.params.birth
    chosen = sample_frames(frames, p.auto_frames)
    given = {"gamma_given": gamma is not None, "beta_given": beta is not None}
    maps_kept = []
    for f in chosen:
        maps = birth.maps(WaterFrame.from_cache_frame(water[f]), ctx)
        maps_kept.append((maps.D[maps.water], maps.F[maps.water]))
        if progress is not None:
            progress()
    d_all = np.concatenate([d for d, _ in maps_kept]) if maps_kept else np.zeros(0)
    gamma_quantile = float(np.quantile(d_all, p.auto_gamma_quantile)) if d_all.size else 0.0
    gamma = max(gamma_quantile, p.auto_gamma_min) if gamma is None else float(gamma)
    f_in_c = np.concatenate([f[d > gamma] for d, f in maps_kept]) if maps_kept else np.zeros(0)
    if beta is None:
        beta = float(np.quantile(f_in_c, p.auto_beta_quantile)) if f_in_c.size else float(p.beta)
    return {"gamma": gamma, "beta": float(beta), "frames": chosen, "water_nodes": int(d_all.size),
            "C_nodes": int(f_in_c.size), "gamma_quantile_value": gamma_quantile,
            "gamma_quantile": p.auto_gamma_quantile, "beta_quantile": p.auto_beta_quantile,
            "gamma_min": p.auto_gamma_min, **given}
