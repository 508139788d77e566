"""Angular-momentum transfer to foam (paper §3.2.2, Eqs. 14-15).

The per-particle work happens in :func:`foamfx.kernels.foam_sample.sample_water`
(one fused pass with base advection). This module holds

- :func:`omega_pf` and :func:`transfer_explicit` / :func:`transfer_implicit`:
  Eqs. (14)-(15) for one foam particle and an explicit list of water
  particles, in plain numpy, for scripts, tests and docs;
- :func:`velocity_change_bound`: the documented stability bound;
- :func:`sample`: the kernel call with the scene's settings, returning a
  :class:`Sample`.

Eq. (14):  omega_pf = (x_f - x_p) x (v_f - v_p) / |x_f - x_p|^2
Eq. (15):  v_f = v_f* + alpha sum_p (omega_p - omega_pf) x (x_f - x_p) W_pf

foamfx evaluates Eq. (15) with omega_pf taken at the new velocity (backward
in alpha), which is stable for every alpha >= 0 (docs/foam_motion.md).
"""

from dataclasses import dataclass

import numpy as np

from foamfx.kernels import foam_sample

#: Eq. (14)'s |r|^2 is floored at (EPS_FRACTION h)^2 in the attribute omega_pf.
EPS_FRACTION = 0.05


def omega_pf(x_f, v_f, x_p, v_p):
    """Eq. (14): relative angular velocity of foam f about each water particle p (rad/s).

    x_f, v_f : (3,) m, m/s; x_p, v_p : (m, 3). Returns (m, 3).
    """
    r = np.asarray(x_f, dtype=np.float64) - np.asarray(x_p, dtype=np.float64).reshape(-1, 3)
    u = np.asarray(v_f, dtype=np.float64) - np.asarray(v_p, dtype=np.float64).reshape(-1, 3)
    return np.cross(r, u) / (r * r).sum(axis=1, keepdims=True)


def _weights(x_f, x_p, h, presence=None):
    r = np.asarray(x_f, dtype=np.float64) - np.asarray(x_p, dtype=np.float64).reshape(-1, 3)
    r2 = (r * r).sum(axis=1)
    w = np.where(r2 < h * h, (1.0 - r2 / (h * h)) ** 3, 0.0)
    if presence is not None:
        w = w * presence
    return r, w / w.sum()


def transfer_explicit(x_f, v_star, x_p, v_p, omega_p, alpha, h):
    """The paper's Eq. (15) as printed: v* + alpha sum_p W_pf (omega_p - omega_pf(v*)) x r (m/s)."""
    r, W = _weights(x_f, x_p, h)
    om = np.asarray(omega_p, dtype=np.float64).reshape(-1, 3) - omega_pf(x_f, v_star, x_p, v_p)
    return np.asarray(v_star, dtype=np.float64) + alpha * (W[:, None] * np.cross(om, r)).sum(axis=0)


def transfer_implicit(x_f, v_star, x_p, v_p, omega_p, alpha, h):
    """Eq. (15) backward in alpha, as foamfx moves foam: (I + alpha P) v_f = v* + alpha b (m/s).

    P = sum_p W_pf (I - r r^T / |r|^2), b = sum_p W_pf P_r (v_p + omega_p x r).
    """
    r, W = _weights(x_f, x_p, h)
    rhat = r / np.linalg.norm(r, axis=1, keepdims=True)
    proj = np.eye(3)[None] - rhat[:, :, None] * rhat[:, None, :]
    g = np.asarray(v_p, dtype=np.float64).reshape(-1, 3) + np.cross(
        np.asarray(omega_p, dtype=np.float64).reshape(-1, 3), r)
    P = (W[:, None, None] * proj).sum(axis=0)
    b = (W[:, None] * np.einsum("pij,pj->pi", proj, g)).sum(axis=0)
    return np.linalg.solve(np.eye(3) + alpha * P, np.asarray(v_star, dtype=np.float64) + alpha * b)


def velocity_change_bound(alpha):
    """|v_f - v*| <= this * D (D: rms perpendicular mismatch, docs/foam_motion.md): sqrt(alpha) / 2."""
    return 0.5 * float(np.sqrt(alpha))


def speed_ratio_bound(alpha):
    """|v_f| <= this * U_loc for surface and fast-surface foam, U_loc = max_p |v_p| + h |omega_p|: 1 + sqrt(alpha)."""
    return 1.0 + float(np.sqrt(alpha))


@dataclass
class Sample:
    """What the water tells each foam particle (one row per particle; kernel outputs).

    u : (n, 3) m/s, base velocity with Eq. (15); foam_type : (n,) int32;
    frac : (n,) neighbour fraction phi; grad : (n, 3) 1/m; local_speed : (n,) m/s;
    omega, omega_pf : (n, 3) rad/s (zeros unless sampled with attributes).
    """

    u: np.ndarray
    foam_type: np.ndarray
    frac: np.ndarray
    grad: np.ndarray
    local_speed: np.ndarray
    omega: np.ndarray
    omega_pf: np.ndarray

    @classmethod
    def empty(cls, n):
        return cls(np.zeros((n, 3)), np.zeros(n, dtype=np.int32), np.zeros(n), np.zeros((n, 3)),
                   np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)))


def sample(x, v, field, params, w_full, visit=None, attributes=False, out=None, criterion=None):
    """Run the foam-water pass for foam at ``x`` (n, 3) with velocities ``v`` over ``field``.

    criterion : (n,) int32 birth_criterion of each particle (needed with
    ``params.wave_only``: Eq. 15 then acts on wave foam, born in C*, only).

    field : foamfx.foam.water_field.WaterField; params : MotionSection;
    w_full : full-neighbourhood weight (foamfx.foam.types.full_weight);
    visit : (m,) int64, the rows to sample, in processing order (default: all,
    field.visit_order(x)); rows not in ``visit`` keep their values in ``out``.
    Returns a :class:`Sample` (``out`` reused when given).
    """
    n = x.shape[0]
    out = Sample.empty(n) if out is None else out
    if n == 0:
        return out
    if visit is None:
        visit = field.visit_order(x)
    g = field.grid
    h = field.h
    if not g.cell_size >= h:
        raise ValueError(f"foam sample: the water grid's cell ({g.cell_size} m) is smaller than h ({h} m)")
    if criterion is None:
        if params.wave_only:
            raise ValueError("foam sample: wave_only needs each particle's birth_criterion")
        criterion = np.zeros(n, dtype=np.int32)
    foam_sample.sample_water(
        x, v, np.ascontiguousarray(criterion, dtype=np.int32), visit, h, g.cell_start, g.origin,
        1.0 / g.cell_size, g.dims, g.table_size,
        field.water, float(w_full), float(params.alpha), bool(params.wave_only),
        bool(params.tangential_surface), float(params.spray_fraction), float(params.bubble_fraction),
        float(params.fast_speed), (EPS_FRACTION * h) ** 2, bool(attributes),
        out.u, out.foam_type, out.frac, out.grad, out.local_speed, out.omega, out.omega_pf)
    return out
