"""Pressure projection kernels: compact fluid system, ghost-fluid free surface, PCG pieces.

Discretisation (MAC grid, :mod:`foamfx.core.grid`). For every FLUID cell ``c``

    sum over non-Neumann faces f of (p_c - p_nb(f)) = -(rho * dx / dt) * sum_f (u_out,f - u_in,f)

(the unscaled 7-point Laplacian on the left, the divergence in m/s times
``rho dx / dt`` on the right), so ``p`` comes out in Pa. Then each non-Neumann
face gets ``u -= dt / (rho dx) * (p_right - p_left)``, which makes the discrete
divergence of every FLUID cell zero.

- Neumann faces (domain boundary, or touching a SOLID cell): not unknowns, never
  written, their velocity enters the divergence.
- FLUID-FLUID faces: off-diagonal -1.
- FLUID-AIR faces (ghost fluid): the surface sits a fraction
  ``theta = phi_f / (phi_f - phi_a)`` of the way from the fluid centre to the air
  centre, clamped to ``[theta_min, 1]``; ``p = 0`` there, so the air side
  behaves like a ghost value ``p_f (1 - 1/theta)``: the diagonal gets
  ``1/theta`` and the face uses the gradient ``-p_f / (theta dx)``.
- AIR-AIR and AIR-SOLID faces: untouched.

Unknowns are the FLUID cells in C order of ``(i, j, k)`` (``k`` fastest, ``i``
slowest), so the -x, -y, -z neighbours of an unknown have smaller compact
indices (what the MIC(0) sweeps need). ``nbr[c, 2*axis]`` / ``nbr[c, 2*axis+1]``
are the compact indices of the lower / upper neighbour along ``axis`` or -1.

Parallel kernels write one element per iteration; reductions are per-block
partial sums (block ``REDUCTION_BLOCK``) added in block order, so every number
is independent of the thread count. The MIC(0) triangular sweeps are serial.
"""


import numpy as np

from foamfx.core.jit import REDUCTION_BLOCK, njit, njit_inline, njit_parallel, prange
from foamfx.core.grid import AIR, FLUID, SOLID


@njit_inline
def ghost_theta(phi_fluid, phi_air, theta_min):
    """Fraction of the cell spacing from the fluid centre to the surface, in [theta_min, 1]."""
    theta = 1.0
    if phi_fluid < 0.0 and phi_air >= 0.0:
        theta = phi_fluid / (phi_fluid - phi_air)
    if theta < theta_min:
        theta = theta_min
    return theta


@njit_parallel
def fluid_offsets(cell_type, offsets_out):
    """Compact index of the first FLUID cell of every x-slab.

    cell_type : (nx, ny, nz) int8. offsets_out : (nx + 1,) int64, written;
    ``offsets_out[nx]`` is the number of FLUID cells (returned as well).
    """
    nx, ny, nz = cell_type.shape
    for i in prange(nx):
        count = 0
        for j in range(ny):
            for k in range(nz):
                if cell_type[i, j, k] == FLUID:
                    count += 1
        offsets_out[i + 1] = count
    offsets_out[0] = 0
    for i in range(nx):
        offsets_out[i + 1] += offsets_out[i]
    return offsets_out[nx]


@njit_parallel
def index_fluid_cells(cell_type, offsets, fluid_index_out, cells_out):
    """Compact numbering of FLUID cells in C order.

    fluid_index_out : (nx, ny, nz) int32, written: compact index or -1.
    cells_out : (n,) int32, written: flat cell index ``(i*ny + j)*nz + k``.
    """
    nx, ny, nz = cell_type.shape
    for i in prange(nx):
        c = offsets[i]
        for j in range(ny):
            for k in range(nz):
                if cell_type[i, j, k] == FLUID:
                    fluid_index_out[i, j, k] = c
                    cells_out[c] = (i * ny + j) * nz + k
                    c += 1
                else:
                    fluid_index_out[i, j, k] = -1


@njit_parallel
def build_fluid_system(cell_type, phi, fluid_index, cells, theta_min, nbr_out, diag_out, has_air_out):
    """Neighbour lists and diagonal of the ghost-fluid Laplacian (unscaled).

    phi : (nx, ny, nz) float64, m, liquid level set. theta_min : float.
    nbr_out : (n, 6) int32, written. diag_out : (n,) float64, written:
    fluid neighbours + sum of 1/theta over air neighbours.
    has_air_out : (n,) uint8, written: 1 where the cell has an AIR face.
    """
    nx, ny, nz = cell_type.shape
    for c in prange(cells.shape[0]):
        flat = cells[c]
        i = flat // (ny * nz)
        j = (flat // nz) % ny
        k = flat % nz
        diag = 0.0
        air = 0
        for d in range(6):
            axis = d // 2
            step = 2 * (d % 2) - 1
            ii = i + step if axis == 0 else i
            jj = j + step if axis == 1 else j
            kk = k + step if axis == 2 else k
            nbr_out[c, d] = -1
            if ii < 0 or ii >= nx or jj < 0 or jj >= ny or kk < 0 or kk >= nz:
                continue
            t = cell_type[ii, jj, kk]
            if t == FLUID:
                nbr_out[c, d] = fluid_index[ii, jj, kk]
                diag += 1.0
            elif t == AIR:
                diag += 1.0 / ghost_theta(phi[i, j, k], phi[ii, jj, kk], theta_min)
                air = 1
        diag_out[c] = diag
        has_air_out[c] = air


@njit
def label_components(nbr, has_air, label_out):
    """Connected components of the fluid graph (serial flood fill, C order).

    label_out : (n,) int32, written: component of every unknown, numbered by
    first cell. Returns ``singular`` (ncomp,) uint8: 1 for a component with no
    AIR face (pure Neumann: pressure defined up to a constant).
    """
    n = nbr.shape[0]
    for c in range(n):
        label_out[c] = -1
    queue = np.empty(n, dtype=np.int32)
    singular = np.empty(n, dtype=np.uint8)
    ncomp = 0
    for seed in range(n):
        if label_out[seed] >= 0:
            continue
        label_out[seed] = ncomp
        queue[0] = seed
        head = 0
        tail = 1
        air = 0
        while head < tail:
            c = queue[head]
            head += 1
            if has_air[c]:
                air = 1
            for d in range(6):
                m = nbr[c, d]
                if m >= 0 and label_out[m] < 0:
                    label_out[m] = ncomp
                    queue[tail] = m
                    tail += 1
        singular[ncomp] = 1 - air
        ncomp += 1
    return singular[:ncomp].copy()


@njit
def remove_singular_mean(label, singular, vec):
    """Subtract the per-component mean of ``vec`` on pure-Neumann components (serial)."""
    ncomp = singular.shape[0]
    total = np.zeros(ncomp)
    count = np.zeros(ncomp)
    for c in range(vec.shape[0]):
        total[label[c]] += vec[c]
        count[label[c]] += 1.0
    for c in range(vec.shape[0]):
        g = label[c]
        if singular[g]:
            vec[c] -= total[g] / count[g]


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def divergence_rhs(u, v, w, cells, scale, b_out):
    """Right-hand side ``b = -scale * (net outflow of the cell)``, scale = rho dx / dt.

    u, v, w : face velocities, m/s. cells : (n,) int32 flat indices.
    b_out : (n,) float64, Pa, written.
    """
    ny = v.shape[1] - 1
    nz = w.shape[2] - 1
    for c in prange(cells.shape[0]):
        flat = cells[c]
        i = flat // (ny * nz)
        j = (flat // nz) % ny
        k = flat % nz
        div = (u[i + 1, j, k] - u[i, j, k] + v[i, j + 1, k] - v[i, j, k]
               + w[i, j, k + 1] - w[i, j, k])
        b_out[c] = -scale * div


@njit_parallel
def add_cell_source(grid, cells, scale, b):
    """b[c] += scale * grid.flat[cells[c]] (a wanted net outflow added to the right-hand side)."""
    flat = grid.ravel()
    for c in prange(cells.shape[0]):
        b[c] += scale * flat[cells[c]]


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def gather_cells(grid, cells, out):
    """out[c] = grid.flat[cells[c]] (warm start from the previous pressure)."""
    flat = grid.ravel()
    for c in prange(cells.shape[0]):
        out[c] = flat[cells[c]]


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def scatter_cells(values, cells, grid):
    """grid.flat[cells[c]] = values[c]; other cells are left as they are."""
    flat = grid.ravel()
    for c in prange(cells.shape[0]):
        flat[cells[c]] = values[c]


@njit  # serial: the loop is too cheap for a parallel region to pay (docs/performance.md)
def max_abs(vec):
    """max |vec| (blocked; exact, order does not matter for a max)."""
    n = vec.shape[0]
    nblock = (n + REDUCTION_BLOCK - 1) // REDUCTION_BLOCK
    partial = np.zeros(nblock)
    for b in prange(nblock):
        m = 0.0
        for c in range(b * REDUCTION_BLOCK, min(n, (b + 1) * REDUCTION_BLOCK)):
            a = abs(vec[c])
            if a > m:
                m = a
        partial[b] = m
    m = 0.0
    for b in range(nblock):
        if partial[b] > m:
            m = partial[b]
    return m


def apply_pressure_gradient(pressure, cell_type, phi, theta_min, scale, u, v, w, betas=None):
    """Subtract ``scale * beta * grad p`` on every non-Neumann face touching FLUID, scale = dt / (rho dx).

    pressure : (nx, ny, nz) float64, Pa (FLUID cells used). phi : (nx, ny, nz)
    float64, m. u, v, w : face velocities, m/s, updated in place. Ghost-fluid
    faces use the same theta as the matrix. betas : optional (u, v, w)-shaped
    float64 arrays, rho over each face's density (:func:`face_beta`); None: 1.
    """
    unit = np.ones((1, 1, 1))
    for axis, face in enumerate((u, v, w)):
        beta = unit if betas is None else betas[axis]
        subtract_gradient_axis(pressure, cell_type, phi, theta_min, scale, axis, face, beta,
                               betas is not None)


@njit_parallel
def face_beta(den, den_ref, den_min, out):
    """rho / rho_f of each face: ``den_ref / max(den, den_min)``, all face-shaped float64.

    den : P2G's weight sum (particles on the face, weighted); den_ref : the weight sum
    of water at rest density (8 particles per cell); den_min : the floor (dimensionless).
    """
    nx, ny, nz = den.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = den_ref / max(den[i, j, k], den_min)


@njit_parallel
def weighted_coefficients(cell_type, phi, cells, theta_min, beta_u, beta_v, beta_w, coef_out, diag_out):
    """Face coefficients of the variable-density ghost-fluid Laplacian.

    coef_out : (n, 6) float64, written: beta of the face towards each FLUID
    neighbour (0 elsewhere), in :func:`build_fluid_system`'s neighbour order.
    diag_out : (n,) float64, written: the sum of beta over FLUID neighbours plus
    beta / theta over AIR neighbours. beta_* : face-shaped, :func:`face_beta`.
    """
    nx, ny, nz = cell_type.shape
    for c in prange(cells.shape[0]):
        flat = cells[c]
        i = flat // (ny * nz)
        j = (flat // nz) % ny
        k = flat % nz
        diag = 0.0
        for d in range(6):
            axis = d // 2
            up = d % 2
            step = 2 * up - 1
            ii = i + step if axis == 0 else i
            jj = j + step if axis == 1 else j
            kk = k + step if axis == 2 else k
            coef_out[c, d] = 0.0
            if ii < 0 or ii >= nx or jj < 0 or jj >= ny or kk < 0 or kk >= nz:
                continue
            # the face between the cell and its neighbour: index of the upper cell
            fi = i + up if axis == 0 else i
            fj = j + up if axis == 1 else j
            fk = k + up if axis == 2 else k
            beta = beta_u[fi, fj, fk] if axis == 0 else (beta_v[fi, fj, fk] if axis == 1
                                                          else beta_w[fi, fj, fk])
            t = cell_type[ii, jj, kk]
            if t == FLUID:
                coef_out[c, d] = beta
                diag += beta
            elif t == AIR:
                diag += beta / ghost_theta(phi[i, j, k], phi[ii, jj, kk], theta_min)
        diag_out[c] = diag


@njit_parallel
def subtract_gradient_axis(pressure, cell_type, phi, theta_min, scale, axis, face, beta, weighted):
    """One face array of :func:`apply_pressure_gradient` (faces normal to ``axis``);
    ``beta`` is read only when ``weighted``."""
    nx, ny, nz = cell_type.shape
    di = 1 if axis == 0 else 0
    dj = 1 if axis == 1 else 0
    dk = 1 if axis == 2 else 0
    fx, fy, fz = face.shape
    for i in prange(fx):
        for j in range(fy):
            for k in range(fz):
                # The face lies between cell a (low side) and cell b = (i, j, k).
                ia = i - di
                ja = j - dj
                ka = k - dk
                if ia < 0 or ja < 0 or ka < 0 or i >= nx or j >= ny or k >= nz:
                    continue
                ta = cell_type[ia, ja, ka]
                tb = cell_type[i, j, k]
                if ta == SOLID or tb == SOLID:
                    continue
                f = scale * beta[i, j, k] if weighted else scale
                if ta == FLUID and tb == FLUID:
                    face[i, j, k] -= f * (pressure[i, j, k] - pressure[ia, ja, ka])
                elif ta == FLUID and tb == AIR:
                    theta = ghost_theta(phi[ia, ja, ka], phi[i, j, k], theta_min)
                    face[i, j, k] += f * pressure[ia, ja, ka] / theta
                elif ta == AIR and tb == FLUID:
                    theta = ghost_theta(phi[i, j, k], phi[ia, ja, ka], theta_min)
                    face[i, j, k] -= f * pressure[i, j, k] / theta

