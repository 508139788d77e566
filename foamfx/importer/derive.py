"""What the solver would have given, derived from a particle sequence alone.

Per frame, by persistent id (docs/import.md):

- ids: kept, or assigned by matching each particle of the previous frame to
  its nearest particle of this frame around where it should be now
  (:func:`match_ids`);
- velocity: kept, or central differences of positions by id (:func:`central_velocity`);
- the frame acceleration d = |v(t_f) - v(t_f-1)| / frame dt and its vector, as
  the solver defines them (paper §3.1.1) (:func:`frame_change`);
- omega and L (paper Eqs. 11-13), by the torque method on the frame's velocity
  change (:func:`torque_step`) or by half the curl of the velocity field
  (:func:`vorticity_omega`);
- the particle spacing from the number density (:func:`estimate_spacing`).

Orchestration only: the loops are kernels in foamfx.kernels.
"""

import math

import numpy as np

from foamfx.kernels import angular as angular_kernels
from foamfx.kernels import hashgrid
from foamfx.kernels.angular_grid import torque_grid
from foamfx.kernels.foam_nearest import nearest_distance
from foamfx.kernels.point_match import best_candidates, neighbour_counts, neighbour_mean
from foamfx.kernels.point_match import frame_change as frame_change_kernel
from foamfx.kernels.vorticity import half_curl_lsq

#: Matching rounds: a particle whose best candidate another one took tries again.
MATCH_ROUNDS = 4
#: Smallest particle spacing (m) an import accepts: a micrometre; below it the points coincide
#: or float32 positions far from the origin lost the digits that told them apart.
MIN_SPACING = 1e-6
#: Queries used for the spacing estimate (a random subsample of a large frame).
SPACING_SAMPLES = 100_000
#: Regularisation of the least-squares gradient's moment matrix (fraction of its trace): B lies in
#: the range of M, so even a one-neighbour M gives a finite gradient; 1e-6 biases omega by 1e-6.
LSQ_EPS = 1e-6


def index_by_id(prev_ids, ids):
    """For each of ``ids`` the row of the same id in ``prev_ids``, -1 where absent. (n,) int64."""
    if prev_ids.shape == ids.shape and np.array_equal(prev_ids, ids):
        return np.arange(ids.shape[0], dtype=np.int64)
    if prev_ids.size == 0:
        return np.full(ids.shape[0], -1, dtype=np.int64)
    sorter = np.argsort(prev_ids, kind="stable")
    pos = np.searchsorted(prev_ids, ids, sorter=sorter)
    pos = np.minimum(pos, prev_ids.shape[0] - 1)
    rows = sorter[pos]
    return np.where(prev_ids[rows] == ids, rows, -1).astype(np.int64)


def estimate_spacing(x, rng_seed=0):
    """Particle spacing s (m): the cube root of the volume per particle inside the liquid.

    The nearest-neighbour distance of jittered seeding is well below the
    spacing, so it only sets the counting radius R = 2.5 x its median; the
    number of neighbours within R of the 90th-percentile (interior, full-sphere)
    particle gives the number density, s = (4/3 pi R^3 / (count + 1))^(1/3).
    Returns a dict with ``spacing`` and the statistics it came from (m).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[0]
    if n < 8:
        raise ValueError("need at least 8 particles to estimate their spacing")
    rng = np.random.default_rng(rng_seed)
    take = np.sort(rng.choice(n, SPACING_SAMPLES, replace=False)) if n > SPACING_SAMPLES else np.arange(n)
    lo, hi = x.min(axis=0), x.max(axis=0)
    guess = float((np.prod(np.maximum(hi - lo, 1e-9)) / n) ** (1.0 / 3.0))
    grid = hashgrid.build(x, guess)
    nn = np.empty(take.shape[0])
    nearest_distance(x[take], take.astype(np.int64), 8, *grid.kernel_args(), nn)
    nn_median = float(np.median(nn[np.isfinite(nn)])) if np.isfinite(nn).any() else 0.0
    if not nn_median > 0:  # coincident points: no spacing (the importer refuses it by name)
        return {"spacing": 0.0, "nearest_median": nn_median, "nearest_p05": 0.0, "nearest_p95": 0.0,
                "count_radius": 0.0, "count_p90": 0.0, "samples": int(take.shape[0])}
    radius = 2.5 * nn_median
    grid = hashgrid.build(x, radius)
    counts = np.empty(take.shape[0], dtype=np.int64)
    neighbour_counts(x[take], radius, grid.rings(radius), *grid.kernel_args(), counts)
    c90 = float(np.percentile(counts, 90))
    spacing = (4.0 / 3.0 * math.pi * radius ** 3 / (c90 + 1.0)) ** (1.0 / 3.0)
    return {"spacing": spacing, "nearest_median": nn_median,
            "nearest_p05": float(np.percentile(nn, 5)), "nearest_p95": float(np.percentile(nn, 95)),
            "count_radius": radius, "count_p90": c90, "samples": int(take.shape[0])}


def _greedy_match(pred_x, pred_v, dt, use_v, tv, grid, radius, n, prev_ids):
    """Rounds of best-candidate matching (kernels.point_match.best_candidates); closest claim wins.

    Returns (ids (n,) int64 with -1 where unmatched, target row per previous particle or -1).
    """
    rings = grid.rings(radius)
    keys = np.empty(pred_x.shape[0], dtype=np.int64)
    hashgrid.point_keys(pred_x + pred_v * dt, grid.origin, 1.0 / grid.cell_size, grid.dims, grid.table_size, keys)
    ids = np.full(n, -1, dtype=np.int64)
    target = np.full(pred_x.shape[0], -1, dtype=np.int64)
    taken = np.zeros(n, dtype=np.bool_)
    todo = np.arange(pred_x.shape[0])
    for _ in range(MATCH_ROUNDS):
        if todo.size == 0:
            break
        best = np.empty(todo.size, dtype=np.int64)
        cost = np.empty(todo.size)
        query_order = np.argsort(keys[todo], kind="stable")
        best_candidates(np.ascontiguousarray(pred_x[todo]), np.ascontiguousarray(pred_v[todo]), float(dt),
                        use_v, tv, taken, float(radius), query_order, rings, *grid.kernel_args(), best, cost)
        found = np.flatnonzero(best >= 0)
        if found.size == 0:
            break
        by_cost = found[np.argsort(cost[found], kind="stable")]
        _, first = np.unique(best[by_cost], return_index=True)
        winners = by_cost[first]
        ids[best[winners]] = prev_ids[todo[winners]]
        target[todo[winners]] = best[winners]
        taken[best[winners]] = True
        lost = np.ones(todo.size, dtype=np.bool_)
        lost[winners] = False
        lost[best < 0] = False  # nothing near it: it left
        todo = todo[lost]
    return ids, target


def match_ids(prev_x, prev_v, prev_ids, x, v, dt, radius, next_id):
    """Ids for this frame's particles from the previous frame's, by nearest-neighbour matching.

    Pass 1: each previous particle p is predicted to x_p + dt v_p and takes the
    untaken particle t of this frame within ``radius`` of it with the smallest
    residual (trapezoid with v_t when ``v`` is given; kernels.point_match); where
    two claim one particle the closer wins and the other tries its next best
    (:data:`MATCH_ROUNDS` rounds). Pass 2: a FLIP solver moves particles with
    the smooth grid velocity, not their own noisy one, so each particle's
    displacement is predicted again as the mean displacement its matched
    neighbours (within 2 ``radius``) had in pass 1, and the matching is redone
    with that prediction. This frame's particles nobody claimed get new ids
    from ``next_id`` on; previous ones left over have left the sequence.

    prev_x, prev_v : (m, 3) float64, m and m/s; prev_ids : (m,) int64;
    x : (n, 3) float64, m; v : (n, 3) float64 m/s or None; dt : s; radius : m.
    Returns (ids (n,) int64, matched count, next_id).
    """
    n = x.shape[0]
    if n == 0 or prev_x.shape[0] == 0:
        return np.arange(next_id, next_id + n, dtype=np.int64), 0, next_id + n
    prev_x = np.ascontiguousarray(prev_x, dtype=np.float64)
    grid = hashgrid.build(x, 2.0 * radius)  # one ring of cells twice the radius: a dense grid, fewer visits
    use_v = v is not None
    tv = np.ascontiguousarray(v, dtype=np.float64) if use_v else np.zeros((1, 3))
    _, target = _greedy_match(prev_x, np.ascontiguousarray(prev_v, dtype=np.float64), dt, use_v, tv, grid,
                              radius, n, prev_ids)
    hit = target >= 0
    moved = np.zeros_like(prev_x)
    moved[hit] = x[target[hit]] - prev_x[hit]
    smooth = np.empty_like(prev_x)
    h = 2.0 * radius
    prev_grid = hashgrid.build(prev_x, h)
    neighbour_mean(prev_x, moved, hit, np.asarray(prev_v, dtype=np.float64) * dt, h, prev_grid.rings(h),
                   *prev_grid.kernel_args(), smooth)
    ids, target = _greedy_match(prev_x, smooth / dt, dt, False, np.zeros((1, 3)), grid, radius, n, prev_ids)
    matched = int((target >= 0).sum())
    new = np.flatnonzero(ids < 0)
    ids[new] = np.arange(next_id, next_id + new.size)
    return ids, matched, next_id + new.size


def difference_velocity(x_a, ids_a, x_b, ids_b, span):
    """(x_b - x_a) / span by id for the particles of b, and a mask of those found in a."""
    rows = index_by_id(ids_a, ids_b)
    hit = rows >= 0
    v = np.zeros_like(x_b)
    v[hit] = (x_b[hit] - x_a[rows[hit]]) / span
    return v, hit


def central_velocity(prev, cur, nxt, dt):
    """Velocity of ``cur`` by central differences of positions by id, one-sided where a side is missing.

    prev, cur, nxt : (x (n, 3) float64 m, ids (n,) int64) or None (the sequence's ends); dt : s.
    Returns (n, 3) float64, m/s (0 for a particle seen in no neighbouring frame).
    """
    x, ids = cur
    v = np.zeros_like(x)
    vb = vf = v
    have_back = have_fwd = np.zeros(x.shape[0], dtype=np.bool_)
    if prev is not None:
        vb, have_back = difference_velocity(prev[0], prev[1], x, ids, dt)
    if nxt is not None:
        rows = index_by_id(nxt[1], ids)
        have_fwd = rows >= 0
        vf = np.zeros_like(x)
        vf[have_fwd] = (nxt[0][rows[have_fwd]] - x[have_fwd]) / dt
    both = have_back & have_fwd
    v[both] = 0.5 * (vb[both] + vf[both])
    back_only = have_back & ~have_fwd
    v[back_only] = vb[back_only]
    fwd_only = have_fwd & ~have_back
    v[fwd_only] = vf[fwd_only]
    return v


def frame_change(v, rows, v_prev, L_prev, gravity, dt):
    """This frame's particles' previous velocity and L by id, and the frame acceleration.

    (v_before, L_before, acceleration_vector, acceleration): d = |v(t_f) - v(t_f-1)| / dt
    as the solver stores it (paper §3.1.1, foamfx.kernels.particles.frame_acceleration);
    0 for a particle new this frame, whose v_before is v - g dt (no force) and L_before 0.
    v : (n, 3) float64, m/s; rows : (n,) int64 (:func:`index_by_id`, -1 = new);
    v_prev, L_prev : the previous frame's (m, 3) float64; gravity : (3,) m/s^2; dt : s.
    """
    n = v.shape[0]
    v_before, L_before, accel = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    d = np.empty(n)
    frame_change_kernel(v, rows, np.ascontiguousarray(v_prev, dtype=np.float64),
                        np.ascontiguousarray(L_prev, dtype=np.float64),
                        np.asarray(gravity, dtype=np.float64) * dt, 1.0 / dt, v_before, L_before, accel, d)
    return v_before, L_before, accel, d


def torque_step(x, v, v_before, L_before, gravity, mass, dt, h, origin, inertia, work):
    """The torque method over one frame: L(t_f) = L(t_f-1) + tau dt (Eqs. 11-12), omega = L / I (Eq. 13).

    The force on each particle is its frame's velocity change less gravity,
    f = m (v - v_before - g dt) / dt; tau is Eq. (11) with the solver's grid
    kernel of support h on a lattice anchored at ``origin``. One step per
    frame where the solver takes one per substep: the torque is linear in f,
    so the sum of the substeps' torques is the torque of their summed force,
    up to how far particles move within the frame.

    x, v, v_before : (n, 3) float64 (m, m/s; v_before = v - g dt for a particle
    new this frame, which then feels no force); L_before : (n, 3) float64,
    kg m^2/s (0 for a new particle); gravity : (3,) m/s^2; mass : kg; dt : s;
    h : m; inertia : kg m^2. Returns (L, omega), (n, 3) float64.
    """
    n = x.shape[0]
    force = angular_kernels.scratch(work, "force", (n, 3))
    dv_ext = (np.asarray(gravity, dtype=np.float64) * dt).reshape(1, 3)
    angular_kernels.substep_force(v_before, v, dv_ext, float(mass), float(dt), force)
    tau = angular_kernels.scratch(work, "tau", (n, 3))
    torque_grid(x, force, h, out=tau, work=work, origin=tuple(float(o) for o in origin))
    L = np.ascontiguousarray(L_before, dtype=np.float64).copy()
    angular_kernels.integrate(L, tau, float(dt), 0.0)
    omega = np.empty_like(L)
    angular_kernels.angular_velocity(L, float(inertia), omega)
    return L, omega


def vorticity_omega(x, v, h, inertia):
    """The vorticity method: omega = 1/2 curl v (least squares within h), L = I omega. (L, omega)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    v = np.ascontiguousarray(v, dtype=np.float64)
    omega = np.empty_like(x)
    if x.shape[0]:
        grid = hashgrid.build(x, 0.5 * h)  # cells of h/2, two rings: 40 % fewer candidates than cells of h
        half_curl_lsq(x, v, float(h), LSQ_EPS, grid.rings(h), *grid.kernel_args(), omega)
    return omega * float(inertia), omega
