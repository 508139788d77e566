"""numba kernels that turn particles into voxel grids and bounds.

Index space (used by every kernel here and documented in docs/exporting.md):
a voxel ``(i, j, k)`` has its centre at ``translation + (i, j, k) * voxel``
in world space, so a particle at world ``x`` has the continuous index
``u = (x - translation) / voxel`` and lies inside voxel ``round(u)``. Dense
arrays cover the index box ``lo + [0, shape)``: array element ``[a, b, c]``
is voxel ``lo + (a, b, c)``; array axis 0 is x.

Splatting is trilinear (cloud-in-cell): a particle spreads weight
``(1-|du|)(1-|dv|)(1-|dw|)`` to the eight voxel centres around it. The
weights of one particle sum to 1, so grid sums equal particle sums and the
voxel that contains the particle always gets the largest share.

Scatter kernels run in parallel without races and without depending on the
thread count: particles are bucketed by x-slab (:func:`slab_sort`, a stable
counting sort) and the slabs are processed in two phases, even then odd.
Slabs are wider than twice a particle's reach, so two slabs of one phase
never touch the same voxel, and every voxel receives its contributions in
the same order on every run.
"""

import math

import numpy as np

from foamfx.core.jit import REDUCTION_BLOCK, njit, njit_parallel, prange


def slab_width(reach):
    """Slab width (voxels) for particles writing up to ``reach`` voxels beyond their cell pair."""
    return 2 * int(reach) + 2


@njit
def slab_sort(positions, translation, inv_voxel, lo_x, width, nslabs, order, starts):
    """Stable counting sort of particles by x-slab ``floor(u_x - lo_x) // width``.

    positions : (n, 3) float32, m. translation : (3,) float64, m. inv_voxel : 1/m.
    lo_x : int, voxel index of array column 0. width, nslabs : int.
    order : (n,) int64, out: particle indices slab by slab.
    starts : (nslabs + 1,) int64, out: slab s holds order[starts[s]:starts[s+1]].
    """
    n = positions.shape[0]
    slab = np.empty(n, dtype=np.int64)
    starts[:] = 0
    for p in range(n):
        i0 = int(math.floor((positions[p, 0] - translation[0]) * inv_voxel)) - lo_x
        s = min(max(i0 // width, 0), nslabs - 1)
        slab[p] = s
        starts[s + 1] += 1
    for s in range(nslabs):
        starts[s + 1] += starts[s]
    fill = starts[:-1].copy()
    for p in range(n):
        s = slab[p]
        order[fill[s]] = p
        fill[s] += 1


@njit_parallel
def splat_trilinear(positions, particle_weight, velocity, omega, translation, inv_voxel, lo, order, starts,
                    weight, velocity_sum, omega_sum):
    """Trilinear splat of particle counts (or weights) and of two weighted vectors.

    Parameters
    ----------
    positions : (n, 3) float32, m.
    particle_weight : (n,) float32, each particle's weight (foam opacity), or
        (0,) for a weight of 1 each.
    velocity, omega : (n, 3) float32 (m/s, rad/s), or (0, 3) to splat counts only.
    translation : (3,) float64, m. World centre of voxel (0, 0, 0).
    inv_voxel : float64, 1/m.
    lo : (3,) int64. Voxel index of array element [0, 0, 0].
    order, starts : from :func:`slab_sort` with ``slab_width(0)`` or wider.
    weight : (nx, ny, nz) float32, out (accumulated): particles (sum of
        particle weights) per voxel.
    velocity_sum, omega_sum : (nx, ny, nz, 3) float32, out (accumulated):
        sums of weight * value (unused when velocity has no rows).

    Stencil voxels outside the array are skipped; callers size the array
    from the particle bounds so that does not happen.
    """
    nx, ny, nz = weight.shape
    vectors = velocity.shape[0] > 0
    weighted = particle_weight.shape[0] > 0
    nslabs = starts.shape[0] - 1
    for phase in range(2):
        for t in prange((nslabs - phase + 1) // 2):
            s = 2 * t + phase
            for r in range(starts[s], starts[s + 1]):
                p = order[r]
                ux = (positions[p, 0] - translation[0]) * inv_voxel - lo[0]
                uy = (positions[p, 1] - translation[1]) * inv_voxel - lo[1]
                uz = (positions[p, 2] - translation[2]) * inv_voxel - lo[2]
                i0 = int(math.floor(ux))
                j0 = int(math.floor(uy))
                k0 = int(math.floor(uz))
                fx = ux - i0
                fy = uy - j0
                fz = uz - k0
                wp = particle_weight[p] if weighted else 1.0
                for a in range(2):
                    i = i0 + a
                    if i < 0 or i >= nx:
                        continue
                    wx = wp * (fx if a else 1.0 - fx)
                    for b in range(2):
                        j = j0 + b
                        if j < 0 or j >= ny:
                            continue
                        wxy = wx * (fy if b else 1.0 - fy)
                        for c in range(2):
                            m = k0 + c
                            if m < 0 or m >= nz:
                                continue
                            w = wxy * (fz if c else 1.0 - fz)
                            weight[i, j, m] += w
                            if vectors:
                                for q in range(3):
                                    velocity_sum[i, j, m, q] += w * velocity[p, q]
                                    omega_sum[i, j, m, q] += w * omega[p, q]


@njit_parallel
def finish_fields(weight, density_scale, velocity, omega, density):
    """Density and weight-averaged vectors from the splat sums, in place.

    weight : (nx, ny, nz) float32. Particles per voxel.
    density_scale : float64. Particle volume / voxel volume.
    velocity, omega : (nx, ny, nz, 3) float32, in/out: sums in, averages out
        (zero where weight is 0).
    density : (nx, ny, nz) float32, out: weight * density_scale, a volume
        fraction whose integral over the grid is count * particle volume.
    """
    nx, ny, nz = weight.shape
    for i in prange(nx):
        for j in range(ny):
            for m in range(nz):
                w = weight[i, j, m]
                density[i, j, m] = w * density_scale
                inv = 1.0 / w if w > 0.0 else 0.0
                for q in range(3):
                    velocity[i, j, m, q] *= inv
                    omega[i, j, m, q] *= inv


@njit_parallel
def stamp_nearest(positions, translation, voxel, lo, reach, order, starts, d2, nearest):
    """Nearest particle of each voxel centre near the particles.

    Parameters
    ----------
    positions : (n, 3) float32, m.
    translation : (3,) float64, m. voxel : float64, m.
    lo : (3,) int64. Voxel index of array element [0, 0, 0].
    reach : int. Voxels visited on each side of the particle's voxel, per axis.
    order, starts : from :func:`slab_sort` with ``slab_width(reach)``.
    d2 : (nx, ny, nz) float32, m^2, in/out. +inf on entry; lowered to the
        squared distance to the nearest particle whose stencil covers the voxel.
    nearest : (nx, ny, nz) int32, in/out. -1 on entry; that particle's index
        (the first one in slab order on ties).
    """
    nx, ny, nz = d2.shape
    nslabs = starts.shape[0] - 1
    for phase in range(2):
        for t in prange((nslabs - phase + 1) // 2):
            s = 2 * t + phase
            for r in range(starts[s], starts[s + 1]):
                p = order[r]
                x = positions[p, 0]
                y = positions[p, 1]
                z = positions[p, 2]
                ci = int(round((x - translation[0]) / voxel)) - lo[0]
                cj = int(round((y - translation[1]) / voxel)) - lo[1]
                ck = int(round((z - translation[2]) / voxel)) - lo[2]
                for i in range(max(ci - reach, 0), min(ci + reach + 1, nx)):
                    dx = translation[0] + (i + lo[0]) * voxel - x
                    for j in range(max(cj - reach, 0), min(cj + reach + 1, ny)):
                        dy = translation[1] + (j + lo[1]) * voxel - y
                        dxy = dx * dx + dy * dy
                        for m in range(max(ck - reach, 0), min(ck + reach + 1, nz)):
                            dz = translation[2] + (m + lo[2]) * voxel - z
                            d = dxy + dz * dz
                            if d < d2[i, j, m]:
                                d2[i, j, m] = d
                                nearest[i, j, m] = p


@njit_parallel
def sphere_union_seeds(d2, radius, phi):
    """Signed distance seeds of a union of spheres: sqrt(d2) - radius.

    sqrt(d2) - radius is a true distance outside the spheres and within the
    first voxel inside only; deeper inside it stays near -radius. Inside
    voxels with no outside face neighbour therefore become -inf, and
    :func:`sweep_distance` recomputes them from the interface.

    d2 : (nx, ny, nz) float32, m^2 (from stamp_nearest).
    radius : float64, m. phi : (nx, ny, nz) float32, m, out.
    """
    nx, ny, nz = d2.shape
    r2 = radius * radius
    for i in prange(nx):
        for j in range(ny):
            for m in range(nz):
                v = d2[i, j, m]
                if v >= r2 or ((i > 0 and d2[i - 1, j, m] >= r2) or (i < nx - 1 and d2[i + 1, j, m] >= r2)
                               or (j > 0 and d2[i, j - 1, m] >= r2) or (j < ny - 1 and d2[i, j + 1, m] >= r2)
                               or (m > 0 and d2[i, j, m - 1] >= r2) or (m < nz - 1 and d2[i, j, m + 1] >= r2)):
                    phi[i, j, m] = math.sqrt(v) - radius
                else:
                    phi[i, j, m] = -np.inf


@njit
def _relax(phi, nearest, positions, centre, radius, i, j, m, s, voxel, limit):
    """Improve voxel (i, j, m) from its 13 neighbours that come first in sweep direction ``s``.

    Outside: the exact distance to each neighbour's nearest particle (closest
    point propagation). Inside: max(phi, phi_n - |step|) (chamfer). A
    candidate that would flip the sign or reach ``limit`` is ignored.
    Returns whether the voxel now holds a finite value.
    """
    v = phi[i, j, m]
    outside = v >= 0.0
    own = nearest[i, j, m]
    for di in range(-1, 1):
        for dj in range(-1, 2):
            if di == 0 and dj > 0:
                break
            for dk in range(-1, 2):
                if di == 0 and dj == 0 and dk >= 0:
                    break
                ii = i + s * di
                jj = j + s * dj
                mm = m + s * dk
                if outside:
                    p = nearest[ii, jj, mm]
                    if p < 0 or p == own:
                        continue
                    ex = centre[0] - positions[p, 0]
                    ey = centre[1] - positions[p, 1]
                    ez = centre[2] - positions[p, 2]
                    cand = math.sqrt(ex * ex + ey * ey + ez * ez) - radius
                    if cand >= 0.0 and cand < v and cand < limit:
                        v = cand
                        own = p
                else:
                    w = phi[ii, jj, mm]
                    if not math.isfinite(w):
                        continue
                    cand = w - voxel * math.sqrt(di * di + dj * dj + dk * dk)
                    if cand < 0.0 and cand > v and cand > -limit:
                        v = cand
    phi[i, j, m] = v
    nearest[i, j, m] = own
    return math.isfinite(v)


@njit
def _sweep(phi, nearest, positions, translation, voxel, lo, radius, limit, row_lo, row_hi, s):
    """One raster sweep (s = +1 forward, -1 backward) over the rows that can change."""
    nx, ny, nz = phi.shape
    centre = np.empty(3)
    for a in range(1, nx - 1):
        i = a if s > 0 else nx - 1 - a
        centre[0] = translation[0] + (i + lo[0]) * voxel
        for b in range(1, ny - 1):
            j = b if s > 0 else ny - 1 - b
            centre[1] = translation[1] + (j + lo[1]) * voxel
            # rows holding this row's sources: (i-s, j-1..j+1), (i, j-s) and itself
            k0 = row_lo[i, j]
            k1 = row_hi[i, j]
            for dj in range(-1, 2):
                k0 = min(k0, row_lo[i - s, j + dj])
                k1 = max(k1, row_hi[i - s, j + dj])
            k0 = min(k0, row_lo[i, j - s])
            k1 = max(k1, row_hi[i, j - s])
            if k1 < k0:
                continue
            start = max(k0 - 1, 1)
            end = min(k1 + 1, nz - 2)
            m = start if s > 0 else end
            while start <= m <= end:
                centre[2] = translation[2] + (m + lo[2]) * voxel
                if _relax(phi, nearest, positions, centre, radius, i, j, m, s, voxel, limit):
                    row_lo[i, j] = min(row_lo[i, j], m)
                    row_hi[i, j] = max(row_hi[i, j], m)
                    if s > 0 and m == end and end < nz - 2:
                        end += 1  # values travel along the row in sweep direction
                    elif s < 0 and m == start and start > 1:
                        start -= 1
                m += s


@njit
def sweep_distance(phi, nearest, positions, translation, voxel, lo, radius, limit):
    """Spread the union-of-spheres distance from the particles into a narrow band.

    One forward and one backward raster sweep over the 26-neighbourhood.
    Outside voxels inherit their neighbours' nearest particles and keep the
    closest (exact Euclidean distance to that particle minus ``radius``);
    inside voxels use that a distance changes by at most the distance moved,
    phi = max(phi, phi_n - |step|) (a chamfer transform, within a few
    percent of the Euclidean depth). Values stop at ``limit`` (the band
    half-width), so only rows near the surface are visited. Serial: a sweep
    reads its own writes.

    Parameters
    ----------
    phi : (nx, ny, nz) float32, m, in/out. Seeds from sphere_union_seeds;
        +inf / -inf where unknown. The outermost layer is never changed.
    nearest : (nx, ny, nz) int32, in/out. Nearest particle per voxel or -1.
    positions : (n, 3) float32, m. translation : (3,) float64, m.
    voxel : float64, m. lo : (3,) int64. radius, limit : float64, m.
    """
    nx, ny, nz = phi.shape
    row_lo = np.full((nx, ny), nz, dtype=np.int64)
    row_hi = np.full((nx, ny), -1, dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            for m in range(nz):
                if math.isfinite(phi[i, j, m]):
                    row_lo[i, j] = min(row_lo[i, j], m)
                    row_hi[i, j] = m
    _sweep(phi, nearest, positions, translation, voxel, lo, radius, limit, row_lo, row_hi, 1)
    _sweep(phi, nearest, positions, translation, voxel, lo, radius, limit, row_lo, row_hi, -1)


@njit_parallel
def clamp_to_band(phi, half_width, out):
    """Narrow band: values with |phi| < half_width kept, all others +half_width.

    Everything outside the band then equals the grid background, so copying
    the array into a VDB leaves it inactive; signedFloodFill afterwards makes
    the inactive interior -half_width.

    phi : (nx, ny, nz) float32, m. half_width : float64, m.
    out : (nx, ny, nz) float32, out (may be phi itself).
    """
    nx, ny, nz = phi.shape
    for i in prange(nx):
        for j in range(ny):
            for m in range(nz):
                v = phi[i, j, m]
                out[i, j, m] = v if abs(v) < half_width else half_width


@njit_parallel
def instancer_extent(positions, scales, proto_lo, proto_hi, out):
    """Bounds of a point instancer with identity orientations.

    Each instance is the prototype box scaled per axis by ``scales[p]`` and
    moved to ``positions[p]`` (UsdGeomPointInstancer's transform order with
    the identity orientation foamfx writes); the result is their union, the
    same box ``UsdGeomPointInstancer.ComputeExtentAtTime`` returns.

    Parameters
    ----------
    positions : (n, 3) float32, m. scales : (n, 3) float32 (or (0, 3): all 1).
    proto_lo, proto_hi : (3,) float64, m. Prototype extent.
    out : (2, 3) float64, out. [min, max]; +inf / -inf when n == 0.

    Blocked reduction (foamfx.core.jit.REDUCTION_BLOCK): the result does not
    depend on the thread count.
    """
    n = positions.shape[0]
    unit = scales.shape[0] == 0
    blocks = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.empty((blocks, 6))
    for blk in prange(blocks):
        lo0 = lo1 = lo2 = np.inf
        hi0 = hi1 = hi2 = -np.inf
        for p in range(blk * REDUCTION_BLOCK, min(n, (blk + 1) * REDUCTION_BLOCK)):
            s0 = 1.0 if unit else scales[p, 0]
            s1 = 1.0 if unit else scales[p, 1]
            s2 = 1.0 if unit else scales[p, 2]
            a0 = positions[p, 0] + s0 * proto_lo[0]
            b0 = positions[p, 0] + s0 * proto_hi[0]
            a1 = positions[p, 1] + s1 * proto_lo[1]
            b1 = positions[p, 1] + s1 * proto_hi[1]
            a2 = positions[p, 2] + s2 * proto_lo[2]
            b2 = positions[p, 2] + s2 * proto_hi[2]
            lo0 = min(lo0, min(a0, b0))
            hi0 = max(hi0, max(a0, b0))
            lo1 = min(lo1, min(a1, b1))
            hi1 = max(hi1, max(a1, b1))
            lo2 = min(lo2, min(a2, b2))
            hi2 = max(hi2, max(a2, b2))
        partial[blk, 0] = lo0
        partial[blk, 1] = lo1
        partial[blk, 2] = lo2
        partial[blk, 3] = hi0
        partial[blk, 4] = hi1
        partial[blk, 5] = hi2
    for q in range(3):
        out[0, q] = np.inf
        out[1, q] = -np.inf
    for blk in range(blocks):
        for q in range(3):
            out[0, q] = min(out[0, q], partial[blk, q])
            out[1, q] = max(out[1, q], partial[blk, 3 + q])
