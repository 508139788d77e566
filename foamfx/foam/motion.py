"""The motion stage of the foam pass: one cached frame of foam advection (paper §3.2.2).

:func:`advance` moves the living foam from one water frame to the next in
substeps. Each substep, at frame fraction s_k = k / n:

1. ``sample``: one fused foam-water pass at the substep's start: base
   velocity, neighbour fraction, type, Eq. (15) (:mod:`foamfx.kernels.foam_sample`);
2. ``interpolate`` + ``grid``: the water at s_(k+1), merged by id
   (:mod:`foamfx.foam.water_field`), and the shared hash grid over it;
3. with ``integrator = "heun"`` (default): an Euler predictor, a second
   ``sample`` there, and the mean of both ends' carrier velocities (second
   order: foam orbiting a vortex keeps its radius, where Euler spirals out by
   a factor sqrt(1 + (omega dt)^2) per substep). The predictor's sample is
   also the next substep's start (the corrected point lies O(dt^2) from the
   predicted one, which keeps the scheme second order; particles the
   corrector or a solid moved farther than REUSE_TOLERANCE h are sampled
   anew), so Heun costs one sample per substep, as Euler does;
4. ``integrate``: every type moves by dt (:mod:`foamfx.kernels.foam_integrate`),
   inside the domain box;
5. ``solids``: pushed out of the colliders at the substep's end time.

The end-of-substep water is the next substep's start. After the last
substep one more pass at s = 1 (no motion) sets what the frame stores: types,
the foam velocities, omega, L = I_f omega and omega_pf at the particles' final
positions. ``age`` grows by the frame's duration. Samples per frame: n + 2
with Heun, n + 1 with Euler.
"""

import time
from dataclasses import dataclass

import numpy as np

from foamfx.core.errors import NumericalError
from foamfx.foam import spin_transfer as transfer, types
from foamfx.foam.water_field import WaterBetween, substep_count
from foamfx.kernels import foam_substep, particles
from foamfx.core.constants import PAPER_INERTIA_FACTOR

#: Speed ratios |v_f| / U_loc are taken where U_loc exceeds this (m/s): still water has none.
RATIO_FLOOR = 1e-3
#: Heun: a substep starts from the sample taken at the previous predictor's points unless the
#: particle ended farther than this many h from its prediction (then it is sampled anew).
REUSE_TOLERANCE = 0.25


def kernel_support(ctx):
    """h = support * dx (m), the foam-water kernel radius."""
    return float(ctx.params.motion.support) * float(ctx.dx)


def foam_inertia(ctx):
    """I_f, kg m^2: a foam particle carries the moment of inertia of one water particle.

    By default the water cache's own ``particle_inertia`` (the I of Eq. 13 the
    solver used, resolution-independent with ``angular.inertia = "scaled"``),
    so L = I_f omega of foam and water are on one scale; ``motion.inertia_factor``
    k gives the paper's I_f = k m instead (and is used for caches without one).
    """
    k = ctx.params.motion.inertia_factor
    if k is None and ctx.particle_inertia is not None:
        return float(ctx.particle_inertia)
    return float(PAPER_INERTIA_FACTOR if k is None else k) * float(ctx.particle_mass)


@dataclass
class MovingRows:
    """The foam arrays the motion reads and moves (FoamParticles' dtypes and shapes), rows in the
    frame's work order; every other array of the foam is written once, after the substeps."""

    x: np.ndarray
    v: np.ndarray
    foam_type: np.ndarray
    age: np.ndarray
    birth_criterion: np.ndarray

    #: the arrays the motion changes, put back into the caller's rows at the end
    MOVED = ("x", "v", "foam_type", "age")

    def __len__(self):
        return self.x.shape[0]

    @classmethod
    def of(cls, foam, order=None, scratch=None):
        """``foam``'s arrays themselves (order None: writes go through) or copies in ``order``, kept in
        ``scratch`` from frame to frame (fresh memory for 2-3 M rows costs its page faults)."""
        names = cls.__dataclass_fields__
        if order is None:
            return cls(**{name: getattr(foam, name) for name in names})
        return cls(**{name: particles.permute_into(getattr(foam, name), order, particles.scratch(
            scratch, f"moving_{name}", getattr(foam, name).shape, getattr(foam, name).dtype)) for name in names})


def permute_rows(foam, order):
    """Rows of every FoamParticles array put in ``order`` (in place)."""
    for name, array in foam.arrays().items():
        setattr(foam, name, particles.permute(array, order))


def _add(timings, **seconds):
    for name, value in seconds.items():
        timings[name] = timings.get(name, 0.0) + value


def _check_finite(foam, where):
    for name in ("x", "v"):
        a = getattr(foam, name)
        if a.size and not np.isfinite(a).all():
            bad = int((~np.isfinite(a).all(axis=1)).sum())
            raise NumericalError(f"foam motion: {bad} foam particle {name} values are NaN or Inf {where}")


#: ctx.scratch key of (water frame, WaterBetween, field at that frame) the last frame's motion
#: ended on, for the frame's diagnostics.
LAST_FIELD = "motion_last_field"


def sample_over(between, field, x, v, params, w_full, visit, attributes, out, timings=None, built_for=False,
                criterion=None):
    """transfer.sample of the rows ``visit`` of ``x`` over ``field`` (a field of ``between``); the
    points it does not serve (moved away from where it was built for) over a field of their own.
    built_for : the field was built near exactly these points (nothing to check); criterion :
    the rows' birth_criterion (foamfx.foam.spin_transfer.sample)."""
    t0 = time.perf_counter()
    if visit.size and field.reach is not None and not built_for:
        ok = field.served(x[visit])
        if not ok.all():
            rest = visit[~ok]
            extra = between.field(field.s, timings, near=x[rest])
            t0 = time.perf_counter()
            transfer.sample(x, v, extra, params, w_full, visit=rest, attributes=attributes, out=out,
                            criterion=criterion)
            visit = visit[ok]
    transfer.sample(x, v, field, params, w_full, visit=visit, attributes=attributes, out=out, criterion=criterion)
    if timings is not None:
        _add(timings, sample=time.perf_counter() - t0)


def _rows(obj, a, b):
    """A FoamParticles or transfer.Sample of the rows a..b of ``obj`` (views: writes go through)."""
    return type(obj)(**{name: getattr(obj, name)[a:b] for name in obj.__dataclass_fields__})


def _copy_rows(dst, src):
    for name in dst.__dataclass_fields__:
        np.copyto(getattr(dst, name), getattr(src, name))


def group_counts(levels, frame_count):
    """Per-particle substep counts rounded up to a power of two, at most ``frame_count``: never fewer
    than a particle needs, and at most four groups of rows for the usual counts up to 8 (every
    group builds its own fields: many small groups cost more than their substeps save)."""
    levels = np.asarray(levels, dtype=np.int64)
    rounded = np.left_shift(1, np.ceil(np.log2(np.maximum(levels, 1))).astype(np.int64))
    return np.minimum(rounded, max(int(frame_count), 1))


def advance(foam, water_prev, water_next, ctx, rng=None, restrict=True):
    """Move ``foam`` (FoamParticles, in place) from ``water_prev.time`` to ``water_next.time``.

    water_prev, water_next : foamfx.foam.water.WaterFrame; ctx : FoamContext;
    rng : unused (the motion is deterministic), accepted for the stage interface.
    restrict : build each substep's water from only the rows that can come near the foam
    (foamfx.foam.water_field.WaterBetween.field with ``near``: the same result, less work
    where foam covers part of the water; False: all of it).
    The rows keep their order and ``foam``'s arrays are written in place (the frame works on
    copies of the arrays it moves, in grid-cell order, and writes them back).
    Updates x, v, foam_type, omega, L, omega_pf and age.

    With ``motion.substeps = "per_particle"`` (default) each particle takes the
    substeps the water it can meet needs (WaterBetween.substep_levels), and the
    particles of one count move together as a group; ``"frame"``: every particle
    the frame-wide count. A particle of n substeps gets the same bits either way
    when the frame-wide count is n.

    Returns stats: counts by type, substeps (the most any particle took),
    substep_groups ({n: particles}), mean_substeps, max_speed_ratio (largest
    |v_f| / U_loc of surface and fast-surface foam over the substeps, U_loc = max over
    the water neighbours of |v_p| + h |omega_p|; bounded by 1 + sqrt(alpha)),
    water ids matched / removed / born, water_sampled (rows in the frame's last
    water field) and seconds per sub-stage (``fields``: how many were built).
    """
    p = ctx.params.motion
    h = kernel_support(ctx)
    w_full = types.full_weight(h, ctx.dx, ctx.dim)
    timings = {}
    n = len(foam)
    _check_finite(foam, "before motion")
    speeds = np.sqrt((foam.v ** 2).sum(axis=1)) if n else np.zeros(0)
    foam_speed = float(speeds.max()) if n else 0.0
    ctx.scratch.pop(LAST_FIELD, None)  # its buffers are about to be written
    between = WaterBetween(water_prev, water_next, h, scratch=ctx.scratch)
    timings["match"] = between.match_seconds
    duration = between.duration
    substeps = substep_count(max(between.max_speed(), foam_speed), duration, ctx.dx, p)
    moving = duration > 0.0

    def water_at(s, x):
        """The water at frame fraction s for the points x (reused buffers: the last field is gone)."""
        return between.field(s, timings, near=x if restrict else None, scratch=True)

    field = water_at(0.0 if moving else 1.0, foam.x)
    t0 = time.perf_counter()
    # rows in half-cell order for the frame (near-sequential memory access in every pass), by
    # substep group first; the caller's order is restored at the end. Each later sample visits
    # the rows in the half-cell order of the points it samples at: foam that moved into another
    # half-cell would otherwise split its neighbours' runs (2.2x the sample's cost over a frame)
    order = field.visit_order(foam.x) if n else np.zeros(0, dtype=np.int64)
    if moving and p.substeps == "per_particle" and n:
        t1 = time.perf_counter()
        levels = group_counts(between.substep_levels(foam.x, speeds, ctx.dx, p), substeps)
        _add(timings, levels=time.perf_counter() - t1)
        order = order[np.argsort(levels[order], kind="stable")]
        levels = levels[order]
    else:
        levels = np.full(n, substeps if moving else 0, dtype=np.int64)
    reordered = n > 1 and bool((order[1:] < order[:-1]).any())
    work = MovingRows.of(foam, order if reordered else None, ctx.scratch)
    _add(timings, order=time.perf_counter() - t0)
    out = transfer.Sample.empty(n)
    sample_over(between, field, work.x, work.v, p, w_full, field.visit_order(work.x), not moving, out, timings,
                built_for=True, criterion=work.birth_criterion)
    max_ratio = 0.0
    groups = {}
    if moving and n:
        # one group per substep count: contiguous rows (the order above); the largest group last, so
        # the frame ends on the field near most of the foam (the diagnostics sample over it)
        counts, starts = np.unique(levels, return_index=True)
        ends = np.append(starts[1:], n)
        sizes = ends - starts
        for g in np.argsort(sizes, kind="stable"):
            a, b, steps = int(starts[g]), int(ends[g]), int(counts[g])
            groups[steps] = b - a
            sub, sub_out = _rows(work, a, b), _rows(out, a, b)
            field, final, ratio = _substeps(sub, sub_out, steps, between, ctx, p, h, w_full, water_at, timings)
            if final is not sub_out:
                _copy_rows(sub_out, final)
            max_ratio = max(max_ratio, ratio)
    types.integrate(work.x, work.v, work.foam_type, out, 0.0, ctx, h)  # the frame's types and foam v
    if reordered:
        t0 = time.perf_counter()
        for name in MovingRows.MOVED:
            particles.unpermute_into(getattr(work, name), order, getattr(foam, name))
        particles.unpermute_into(out.omega, order, foam.omega)
        particles.unpermute_into(out.omega_pf, order, foam.omega_pf)
        _add(timings, order=time.perf_counter() - t0)
    else:
        foam.omega[...] = out.omega
        foam.omega_pf[...] = out.omega_pf
    foam.L[...] = foam_inertia(ctx) * foam.omega
    _check_finite(foam, "after motion")
    ctx.scratch[LAST_FIELD] = (water_next, between, field)
    most = max(groups) if groups else 0
    mean = float(sum(k * v for k, v in groups.items()) / n) if groups else 0.0
    return {"count": n, "types": types.counts_by_type(foam.foam_type), "substeps": most,
            "frame_substeps": substeps if moving else 0, "substep_groups": {str(k): v for k, v in groups.items()},
            "mean_substeps": mean, "dt": duration / most if most else 0.0, "max_speed_ratio": max_ratio,
            "speed_ratio_bound": transfer.speed_ratio_bound(p.alpha),
            "water": dict(between.counts), "water_sampled": len(field), "seconds": timings}


def _substeps(foam, out, substeps, between, ctx, p, h, w_full, water_at, timings):
    """Move the rows ``foam`` (MovingRows views) over the frame in ``substeps`` equal substeps.

    out : their transfer.Sample at the frame's start (views). Returns (the last field, the Sample
    at the frame's end with attributes (``out`` or a buffer of the same shape), max speed ratio).
    """
    n = len(foam)
    dt = between.duration / substeps

    def sample(x, v, field, visit, attributes, into, built_for=False):
        sample_over(between, field, x, v, p, w_full, visit, attributes, into, timings, built_for,
                    criterion=foam.birth_criterion)

    heun = p.integrator == "heun"
    if heun:
        ahead = transfer.Sample.empty(n)
        x_pred = np.empty_like(foam.x)
        v_pred = np.empty_like(foam.v)
        type_pred = np.empty_like(foam.foam_type)
        off = np.empty(n, dtype=np.bool_)
    max_ratio = 0.0
    field = None
    for k in range(substeps):
        s_end = (k + 1) / substeps  # the end of this substep
        final = k == substeps - 1
        if heun:
            # predictor: an Euler step; corrector: the mean of the carrier velocities at both ends
            t0 = time.perf_counter()
            x_pred[...] = foam.x
            v_pred[...] = foam.v
            types.integrate(x_pred, v_pred, type_pred, out, dt, ctx, h)
            _add(timings, integrate=time.perf_counter() - t0)
            field = water_at(s_end, x_pred)
            sample(x_pred, v_pred, field, field.visit_order(x_pred), False, ahead, built_for=True)
            # the mean of both ends' velocities, bounded by the larger speed scale of the two; where
            # the predicted point sees no water, the start's velocity (Euler)
            foam_substep.heun_mean(out.u, out.local_speed, ahead.u, ahead.local_speed, ahead.frac)
        t0 = time.perf_counter()
        types.integrate(foam.x, foam.v, foam.foam_type, out, dt, ctx, h)
        t1 = time.perf_counter()
        types.keep_out_of_solids(foam, ctx, between.time0 + (k + 1) * dt)
        foam.age += dt
        max_ratio = max(max_ratio, foam_substep.max_speed_ratio(foam.v, foam.foam_type, out.local_speed,
                                                                RATIO_FLOOR))
        _add(timings, integrate=t1 - t0, solids=time.perf_counter() - t1)
        # the water at the start of the next substep
        if heun and not final:
            # the predicted points' sample serves, except where the corrector or a solid
            # moved a particle more than REUSE_TOLERANCE h away from its prediction
            out, ahead = ahead, out
            if foam_substep.moved_from(foam.x, x_pred, (REUSE_TOLERANCE * h) ** 2, off):
                rest = np.flatnonzero(off)
                sample(foam.x, foam.v, field, rest[field.visit_order(foam.x[rest])], False, out)
        else:
            if not heun:
                field = water_at(s_end, foam.x)
            sample(foam.x, foam.v, field, field.visit_order(foam.x), final, out, built_for=not heun)
    return field, out, max_ratio
