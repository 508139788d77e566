"""Angular velocity acting back on the water (the ``feedback`` option, paper Fig. 5a).

The paper's 2D validation lets "all particles move with angular velocity
omega_p". foamfx does that with the same relative-rotation rule the foam pass
uses (Eqs. 14-15), applied between water particles: for particle p and each
neighbour n within h,

    omega_np = ((x_p - x_n) x (v_p - v_n)) / |x_p - x_n|^2          (Eq. 14)
    dv_p     = gain * sum_n W(p, n) (omega_n - omega_np) x (x_p - x_n)   (Eq. 15)

with W Shepard-normalised over the neighbours (the same (1 - r^2/h^2)^3 weight
as the ``exact`` torque). The correction turns the motion of p about each
neighbour toward that neighbour's own spin; a rigid rotation at the particles'
omega is left untouched. ``gain`` in [0, 1] is the fraction corrected this
substep (the solver uses 1 - exp(-rate dt)). Each particle writes its own row,
so the kernel runs in parallel and deterministically.
"""

from foamfx._jit import njit_parallel, prange
from foamfx.kernels.angular import support_weight


@njit_parallel
def relative_spin_correction(x, v, omega, offsets, neighbours, h, gain, dv_out):
    """Velocity change (m/s) that makes each particle co-rotate with its neighbours' omega.

    x, v, omega : (n, 3) float64 (m, m/s, rad/s); offsets (n+1,), neighbours
    (nnz,) int64: CSR neighbour lists within h (self excluded or skipped);
    h : support, m; gain : fraction in [0, 1]; dv_out : (n, 3) float64.
    """
    h2 = h * h
    for p in prange(x.shape[0]):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        wsum = 0.0
        for k in range(offsets[p], offsets[p + 1]):
            q = neighbours[k]
            rx = x[p, 0] - x[q, 0]
            ry = x[p, 1] - x[q, 1]
            rz = x[p, 2] - x[q, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if q == p or r2 <= 1e-24 or r2 >= h2:
                continue
            w = support_weight(r2, h2)
            ux = v[p, 0] - v[q, 0]
            uy = v[p, 1] - v[q, 1]
            uz = v[p, 2] - v[q, 2]
            # Eq. (14): the angular velocity of p about n
            ox = (ry * uz - rz * uy) / r2
            oy = (rz * ux - rx * uz) / r2
            oz = (rx * uy - ry * ux) / r2
            dx_ = omega[q, 0] - ox
            dy_ = omega[q, 1] - oy
            dz_ = omega[q, 2] - oz
            # Eq. (15): (omega_n - omega_np) x (x_p - x_n)
            sx += w * (dy_ * rz - dz_ * ry)
            sy += w * (dz_ * rx - dx_ * rz)
            sz += w * (dx_ * ry - dy_ * rx)
            wsum += w
        inv = gain / wsum if wsum > 0.0 else 0.0
        dv_out[p, 0] = sx * inv
        dv_out[p, 1] = sy * inv
        dv_out[p, 2] = sz * inv
