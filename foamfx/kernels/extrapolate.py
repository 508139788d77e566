"""Velocity extrapolation from the liquid into air and solid faces (after projection).

FLIP particles near the surface, and particles advected a little past it,
sample face velocities outside the liquid. Those faces get values by layered
averaging (Bridson's breadth-first extrapolation): in each layer every invalid
face with at least one valid neighbour (+-1 along x, y or z in the same face
array) takes the mean of its valid neighbours and becomes valid for the next
layer. A layer only ever reads faces that were valid before it started (faces
filled in the current layer carry the layer's marker in the mask), so the
result does not depend on visiting order or thread count, and it runs in
place. Each (i, j) row of faces is only scanned over the k range next to
already valid faces, so a layer costs about the size of the liquid's
neighbourhood, not of the grid.

Masks are uint8 arrays of the face array's shape (1 = valid).
"""

import numpy as np

from foamfx.core.jit import njit_parallel, prange
from foamfx.core.grid import FLUID


@njit_parallel
def valid_faces(cell_type, axis, valid_out):
    """Faces normal to ``axis`` that touch at least one FLUID cell.

    cell_type : (nx, ny, nz) int8. axis : 0, 1, 2 (u, v, w faces).
    valid_out : face-shaped uint8 ((nx+1, ny, nz) for axis 0, ...), written.
    """
    nx, ny, nz = cell_type.shape
    di = 1 if axis == 0 else 0
    dj = 1 if axis == 1 else 0
    dk = 1 if axis == 2 else 0
    fx, fy, fz = valid_out.shape
    for i in prange(fx):
        for j in range(fy):
            for k in range(fz):
                ok = 0
                if i < nx and j < ny and k < nz and cell_type[i, j, k] == FLUID:
                    ok = 1
                ia = i - di
                ja = j - dj
                ka = k - dk
                if ia >= 0 and ja >= 0 and ka >= 0 and cell_type[ia, ja, ka] == FLUID:
                    ok = 1
                valid_out[i, j, k] = ok


@njit_parallel
def valid_row_extent(valid, kmin_out, kmax_out):
    """First and last k of a non-zero mask entry in every (i, j) row (fz, -1 when none).

    valid : face-shaped uint8. kmin_out, kmax_out : (fx, fy) int64, written.
    """
    fx, fy, fz = valid.shape
    for i in prange(fx):
        for j in range(fy):
            lo = fz
            hi = -1
            for k in range(fz):
                if valid[i, j, k] != 0:
                    if lo == fz:
                        lo = k
                    hi = k
            kmin_out[i, j] = lo
            kmax_out[i, j] = hi


@njit_parallel
def extrapolate_layer(field, valid, marker, kmin, kmax, kmin_out, kmax_out):
    """One layer, in place: invalid faces with valid neighbours get their mean.

    field : face-shaped float64, m/s. valid : same shape uint8: 0 invalid,
    1 .. marker-1 valid (earlier layers). Faces filled now get ``valid = marker``
    and count as invalid for the rest of this layer, so every new value is a
    mean of values from before the layer (no dependence on visiting order), and
    a face that is being written is never read.
    kmin, kmax : (fx, fy) int64, valid extent of every row before the layer
    (see :func:`valid_row_extent`); only k within one face of the extents of a
    row and its four neighbour rows is visited. kmin_out, kmax_out : written,
    the extents after the layer. Returns the faces filled.
    """
    fx, fy, fz = field.shape
    filled = 0
    for i in prange(fx):
        for j in range(fy):
            lo = kmin[i, j]
            hi = kmax[i, j]
            if i > 0:
                lo = min(lo, kmin[i - 1, j])
                hi = max(hi, kmax[i - 1, j])
            if i + 1 < fx:
                lo = min(lo, kmin[i + 1, j])
                hi = max(hi, kmax[i + 1, j])
            if j > 0:
                lo = min(lo, kmin[i, j - 1])
                hi = max(hi, kmax[i, j - 1])
            if j + 1 < fy:
                lo = min(lo, kmin[i, j + 1])
                hi = max(hi, kmax[i, j + 1])
            new_lo = kmin[i, j]
            new_hi = kmax[i, j]
            for k in range(max(lo - 1, 0), min(hi + 2, fz)):
                if valid[i, j, k] != 0:
                    continue
                total = 0.0
                count = 0
                if i > 0 and 0 < valid[i - 1, j, k] < marker:
                    total += field[i - 1, j, k]
                    count += 1
                if i + 1 < fx and 0 < valid[i + 1, j, k] < marker:
                    total += field[i + 1, j, k]
                    count += 1
                if j > 0 and 0 < valid[i, j - 1, k] < marker:
                    total += field[i, j - 1, k]
                    count += 1
                if j + 1 < fy and 0 < valid[i, j + 1, k] < marker:
                    total += field[i, j + 1, k]
                    count += 1
                if k > 0 and 0 < valid[i, j, k - 1] < marker:
                    total += field[i, j, k - 1]
                    count += 1
                if k + 1 < fz and 0 < valid[i, j, k + 1] < marker:
                    total += field[i, j, k + 1]
                    count += 1
                if count > 0:
                    field[i, j, k] = total / count
                    valid[i, j, k] = marker
                    filled += 1
                    new_lo = min(new_lo, k)
                    new_hi = max(new_hi, k)
            kmin_out[i, j] = new_lo
            kmax_out[i, j] = new_hi
    return filled


@njit_parallel
def normalise_mask(valid):
    """valid = 1 wherever it is non-zero."""
    flat = valid.ravel()
    for q in prange(flat.shape[0]):
        if flat[q] != 0:
            flat[q] = 1


#: Most layers one call can add (markers are uint8 values 2 .. 255).
MAX_LAYERS = 254


def extrapolate_velocity(field, valid, layers):
    """Extend ``field`` from its valid faces by ``layers`` layers (in place).

    field : face-shaped C-contiguous float64 (u, v or w), m/s, updated in place.
    valid : same shape uint8 mask with values 0/1 (e.g. from :func:`valid_faces`),
    updated in place to 1 on every face that has a value afterwards.
    layers : int, 0 .. MAX_LAYERS (the solver uses ceil(CFL) + 2).
    Faces farther than ``layers`` from any valid face keep their value and stay 0.
    Returns the number of faces filled.
    """
    if valid.dtype != np.uint8 or valid.shape != field.shape:
        raise ValueError(f"extrapolate: valid must be uint8 {field.shape}, got {valid.dtype} {valid.shape}")
    layers = int(layers)
    if not 0 <= layers <= MAX_LAYERS:
        raise ValueError(f"extrapolate: layers must be in 0..{MAX_LAYERS}, got {layers}")
    filled = 0
    if layers == 0:
        return filled
    rows = field.shape[:2]
    kmin, kmax = np.empty(rows, dtype=np.int64), np.empty(rows, dtype=np.int64)
    kmin_next, kmax_next = np.empty_like(kmin), np.empty_like(kmax)
    valid_row_extent(valid, kmin, kmax)
    for layer in range(layers):
        new = extrapolate_layer(field, valid, layer + 2, kmin, kmax, kmin_next, kmax_next)
        kmin, kmin_next, kmax, kmax_next = kmin_next, kmin, kmax_next, kmax
        filled += new
        if new == 0:
            break
    if filled:
        normalise_mask(valid)
    return filled
