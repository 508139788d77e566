"""Numba kernels of the ray-splat preview: project, depth-sort, bin, composite.

The paper (§4) projects every particle with the camera's 4x4 matrix and
updates the pixels of a small footprint around the projection with Eq. (16)::

    p <- c_a c + (1 - c_a) p        (per channel; c the particle colour, c_a its alpha)

A layer may carry a per-particle opacity in [0, 1] (foam fading in after
birth and out before death); its particles then use c_a * opacity.

Eq. (16) is an "over" operator, so the order matters: particles are composited
back to front (farthest first). The order is a total one -- depth descending,
then layer, then particle id -- so an image never depends on the order of the
particles on disk or on the thread count.

Pipeline (arrays in, preallocated arrays out; Python glue in ``render.py``)::

    project_points      -> pixel_x, pixel_y, half_width, depth   (parallel per particle)
    count_tile_entries, fill_tile_entries
                        -> every visible particle copied into the lists of the
                           square screen tiles its footprint touches
    sort_tiles          -> each tile's list sorted back to front (parallel per tile)
    composite_tiles     -> Eq. (16) per tile, one tile per parallel iteration

Only the per-pixel order matters for Eq. (16). Every tile is sorted by the same
total order, so each pixel sees exactly the result of one serial pass over all
particles sorted far to near. Tiles keep the work cache-resident: the
particles are read in their input order, never gathered at random.
"""

import math

import numpy as np

from foamfx.core.jit import njit, njit_inline, njit_parallel, prange

#: Depth written for particles that cannot touch the image.
CULLED = np.float32(-1.0)
#: Largest footprint half-width in pixels (footprint (2h+1)^2) in radius mode.
MAX_HALF_WIDTH = 32
#: Edge of the square screen tiles composited in parallel, pixels.
TILE = 32


@njit_parallel
def project_points(positions, view_proj, width, height, radius_focal, max_half_width,
                   pixel_x, pixel_y, half_width, depth):
    """Project particles to pixels (paper §4, OpenGL conventions).

    positions : (n, 3) float32, m, world space
    view_proj : (4, 4) float64, world -> clip (``P @ V``)
    width, height : image size, pixels
    radius_focal : particle radius (m) x focal length (pixels); 0 gives the
        paper's fixed 3 x 3 footprint, else half-width = round(radius_focal / depth)
        clamped to [1, max_half_width]
    pixel_x, pixel_y : (n,) int32 out, the pixel containing the projection
        (column from the left, row from the top)
    half_width : (n,) int32 out, footprint half-width h: (2h + 1)^2 pixels
    depth : (n,) float32 out, clip w = distance in front of the camera along the
        view axis, m; ``CULLED`` for particles outside the clip volume, with
        non-finite coordinates, or whose footprint misses the image
    """
    n = positions.shape[0]
    for i in prange(n):
        x = np.float64(positions[i, 0])
        y = np.float64(positions[i, 1])
        z = np.float64(positions[i, 2])
        cx = view_proj[0, 0] * x + view_proj[0, 1] * y + view_proj[0, 2] * z + view_proj[0, 3]
        cy = view_proj[1, 0] * x + view_proj[1, 1] * y + view_proj[1, 2] * z + view_proj[1, 3]
        cz = view_proj[2, 0] * x + view_proj[2, 1] * y + view_proj[2, 2] * z + view_proj[2, 3]
        cw = view_proj[3, 0] * x + view_proj[3, 1] * y + view_proj[3, 2] * z + view_proj[3, 3]
        depth[i] = CULLED
        pixel_x[i] = 0
        pixel_y[i] = 0
        half_width[i] = 1
        if not (cw > 0.0) or not math.isfinite(cx + cy + cz + cw):
            continue
        ndc_z = cz / cw
        if ndc_z < -1.0 or ndc_z > 1.0:
            continue
        h = 1
        if radius_focal > 0.0:
            h = int(math.floor(radius_focal / cw + 0.5))
            h = min(max(h, 1), max_half_width)
        px = (cx / cw + 1.0) * 0.5 * width
        py = (1.0 - cy / cw) * 0.5 * height
        if px < -h - 1.0 or px > width + h + 1.0 or py < -h - 1.0 or py > height + h + 1.0:
            continue
        ix = int(math.floor(px))
        iy = int(math.floor(py))
        if ix + h < 0 or ix - h >= width or iy + h < 0 or iy - h >= height:
            continue
        pixel_x[i] = ix
        pixel_y[i] = iy
        half_width[i] = h
        depth[i] = np.float32(cw)


@njit_inline
def footprint_tiles(px, py, h, width, height, tile):
    """First and last tile column and row (tx0, tx1, ty0, ty1) a footprint of half-width h touches."""
    return (max(px - h, 0) // tile, min(px + h, width - 1) // tile,
            max(py - h, 0) // tile, min(py + h, height - 1) // tile)


@njit_parallel
def count_tile_entries(pixel_x, pixel_y, half_width, depth, width, height, tile, nchunks, counts):
    """Count, per chunk of the particles (input order), the footprints touching each screen tile.

    pixel_x, pixel_y, half_width : (n,) int32, depth : (n,) float32 from ``project_points``
    tile : tile edge, pixels;  counts : (nchunks, tiles_y * tiles_x) int64 out
    """
    n = pixel_x.shape[0]
    tiles_x = (width + tile - 1) // tile
    chunk = (n + nchunks - 1) // nchunks
    for c in prange(nchunks):
        for t in range(counts.shape[1]):
            counts[c, t] = 0
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            if depth[i] < 0.0:
                continue
            h = half_width[i]
            tx0, tx1, ty0, ty1 = footprint_tiles(pixel_x[i], pixel_y[i], h, width, height, tile)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    counts[c, ty * tiles_x + tx] += 1


@njit
def pack_pixel(ix, iy, h, layer):
    """One int64 holding a footprint: x, y (int16 range), half-width (< 256), layer (< 2^23)."""
    return (np.int64(ix) + 32768) | ((np.int64(iy) + 32768) << 16) | (np.int64(h) << 32) | (np.int64(layer) << 40)


@njit
def unpack_pixel(word):
    """Inverse of :func:`pack_pixel`: (ix, iy, h, layer) int64."""
    return (word & 0xFFFF) - 32768, ((word >> 16) & 0xFFFF) - 32768, (word >> 32) & 0xFF, word >> 40


@njit_parallel
def fill_tile_entries(pixel_x, pixel_y, half_width, depth_bits, layer, particle_color, layer_uniform,
                      particle_opacity, layer_fading, width, height, tile, nchunks, offsets,
                      entry_word, entry_pixel, entry_color, entry_opacity):
    """Copy every visible particle into the list of each tile its footprint touches.

    depth_bits : (n,) uint32, the float32 depths viewed as integers (positive
        floats order like their bit patterns; ``CULLED`` has the sign bit set)
    layer : (n,) int32;  particle_color : (n, 3) float32, read only for
        particles of layers whose ``layer_uniform`` (layers,) bool is false
    particle_opacity : (n,) float32 in [0, 1], read only for particles of
        layers whose ``layer_fading`` (layers,) bool is true; None when no
        layer fades (numba then compiles the opacity code away)
    offsets : (nchunks, tiles) int64, first slot of each (chunk, tile) run, consumed
    entry_word : (total,) uint64 out, ``key << 32 | particle index`` with the
        back-to-front key ``0xFFFFFFFF - depth_bits`` (ascending = farthest first)
    entry_pixel : (total,) int64 out, :func:`pack_pixel` of the footprint
    entry_color : (total, 3) float32 out, written for non-uniform layers only
    entry_opacity : (total,) float32 out, written for fading layers only (None with particle_opacity)
    Inside a tile the entries keep the input order (chunks are consecutive).
    """
    n = pixel_x.shape[0]
    tiles_x = (width + tile - 1) // tile
    chunk = (n + nchunks - 1) // nchunks
    for c in prange(nchunks):
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            if depth_bits[i] >= np.uint32(0x80000000):
                continue
            h = half_width[i]
            tx0, tx1, ty0, ty1 = footprint_tiles(pixel_x[i], pixel_y[i], h, width, height, tile)
            word = (np.uint64(np.uint32(0xFFFFFFFF) - depth_bits[i]) << np.uint64(32)) | np.uint64(i)
            packed = pack_pixel(pixel_x[i], pixel_y[i], h, layer[i])
            uniform = layer_uniform[layer[i]]
            fading = False if entry_opacity is None else layer_fading[layer[i]]
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = ty * tiles_x + tx
                    e = offsets[c, t]
                    offsets[c, t] = e + 1
                    entry_word[e] = word
                    entry_pixel[e] = packed
                    if not uniform:
                        entry_color[e, 0] = particle_color[i, 0]
                        entry_color[e, 1] = particle_color[i, 1]
                        entry_color[e, 2] = particle_color[i, 2]
                    if entry_opacity is not None and fading:
                        entry_opacity[e] = particle_opacity[i]


@njit
def radix_argsort_high(words):
    """Stable ascending argsort of (k,) uint64 ``words`` by their high 32 bits: LSD radix, 8-bit digits.

    Returns (k,) int64. Digits that every key shares (the high bits of the
    depths inside one tile mostly are) are skipped.
    """
    k = words.shape[0]
    order = np.arange(k)
    other = np.empty(k, dtype=np.int64)
    counts = np.empty(256, dtype=np.int64)
    for shift in range(32, 64, 8):
        counts[:] = 0
        for j in range(k):
            counts[np.int64(words[j] >> np.uint64(shift)) & 255] += 1
        if counts.max() == k:
            continue
        run = 0
        for d in range(256):
            c = counts[d]
            counts[d] = run
            run += c
        for j in range(k):
            o = order[j]
            d = np.int64(words[o] >> np.uint64(shift)) & 255
            other[counts[d]] = o
            counts[d] += 1
        order, other = other, order
    return order


@njit
def break_depth_ties(order, words, layer, ids):
    """Reorder each run of equal depth keys in ``order`` by (layer, id), ascending.

    order : (k,) int64 indices into ``words`` sorted by key, permuted in place
    words : (k,) uint64 ``key << 32 | particle``;  layer : (n,) int32, ids : (n,) int64
    Short runs use an insertion sort, long ones (a flat sheet facing the
    camera) a stable merge sort, so the cost stays O(k log k).
    """
    k = order.shape[0]
    low = np.uint64(0xFFFFFFFF)
    a = 0
    while a < k:
        key = words[order[a]] >> np.uint64(32)
        b = a + 1
        while b < k and words[order[b]] >> np.uint64(32) == key:
            b += 1
        if b - a <= 16:
            for j in range(a + 1, b):
                o = order[j]
                p = np.int64(words[o] & low)
                q = j
                while q > a:
                    r = np.int64(words[order[q - 1]] & low)
                    if not (layer[p] < layer[r] or (layer[p] == layer[r] and ids[p] < ids[r])):
                        break
                    order[q] = order[q - 1]
                    q -= 1
                order[q] = o
        else:
            _merge_sort_by_layer_id(order[a:b], words, layer, ids)
        a = b


@njit
def _merge_sort_by_layer_id(run, words, layer, ids):
    """Stable sort of ``run`` (indices into ``words``, in place) by (layer, id) ascending.

    A bottom-up merge sort in plain loops: numba's ``np.argsort(kind="mergesort")``
    did the same in two passes but cost about 10 s of compilation of its own.
    """
    n = run.shape[0]
    low = np.uint64(0xFFFFFFFF)
    src = run.copy()
    dst = np.empty_like(src)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, o = lo, mid, lo
            while i < mid and j < hi:
                p = np.int64(words[src[j]] & low)
                q = np.int64(words[src[i]] & low)
                if layer[p] < layer[q] or (layer[p] == layer[q] and ids[p] < ids[q]):
                    dst[o] = src[j]  # the right one only when strictly smaller: stable
                    j += 1
                else:
                    dst[o] = src[i]
                    i += 1
                o += 1
            while i < mid:
                dst[o] = src[i]
                i += 1
                o += 1
            while j < hi:
                dst[o] = src[j]
                j += 1
                o += 1
        src, dst = dst, src
        width *= 2
    run[:] = src


@njit_parallel
def sort_tiles(tile_start, entry_word, layer, ids, entry_order):
    """Back-to-front order of every tile's entries: depth descending, then layer, then id.

    tile_start : (tiles + 1,) int64, tile t owns entries [tile_start[t], tile_start[t + 1])
    entry_word : (total,) uint64 from ``fill_tile_entries``;  layer : (n,) int32, ids : (n,) int64
    entry_order : (total,) int64 out, entry indices; each tile's range sorted
    The order is total, so it is the same whatever order the particles came in.
    """
    tiles = tile_start.shape[0] - 1
    for t in prange(tiles):
        s = tile_start[t]
        e = tile_start[t + 1]
        if e == s:
            continue
        words = entry_word[s:e]
        order = radix_argsort_high(words)
        break_depth_ties(order, words, layer, ids)
        for j in range(e - s):
            entry_order[s + j] = s + order[j]


@njit_parallel
def composite_tiles(tile_start, entry_order, entry_pixel, entry_color, layer_color, layer_uniform, layer_alpha,
                    entry_opacity, layer_fading, round_footprint, background, tile, image):
    """Eq. (16) over every tile's sorted entries, back to front.

    entry_order : (total,) int64 from ``sort_tiles``;  entry_pixel : (total,) int64 packed footprints
    entry_color : (total, 3) float32 colours of non-uniform layers; layer_color
        (layers, 3) float32 the colour of uniform layers (``layer_uniform`` (layers,) bool)
    layer_alpha : (layers,) float64, alpha c_a of each layer
    entry_opacity : (total,) float32, per-particle opacity of fading layers
        (``layer_fading`` (layers,) bool): their alpha is c_a * opacity; None
        when no layer fades
    round_footprint : if true, drop the corners of footprints wider than 3 x 3
        (keep offsets with dx^2 + dy^2 <= h (h + 1)); a 3 x 3 footprint is always full
    background : (3,) float64, the colour the image starts from
    image : (height, width, 3) float32 out
    Pixels accumulate in float64; each tile is written by one iteration.
    """
    height, width = image.shape[0], image.shape[1]
    tiles_x = (width + tile - 1) // tile
    tiles = tile_start.shape[0] - 1
    for t in prange(tiles):
        x0 = (t % tiles_x) * tile
        y0 = (t // tiles_x) * tile
        x1 = min(x0 + tile, width)
        y1 = min(y0 + tile, height)
        buf = np.empty((tile, tile, 3), dtype=np.float64)
        for yy in range(y1 - y0):
            for xx in range(x1 - x0):
                for k in range(3):
                    buf[yy, xx, k] = background[k]
        for j in range(tile_start[t], tile_start[t + 1]):
            e = entry_order[j]
            ix, iy, h, k = unpack_pixel(entry_pixel[e])
            a = layer_alpha[k]
            if entry_opacity is not None and layer_fading[k]:
                a *= entry_opacity[e]
            if layer_uniform[k]:
                cr, cg, cb = layer_color[k, 0], layer_color[k, 1], layer_color[k, 2]
            else:
                cr, cg, cb = entry_color[e, 0], entry_color[e, 1], entry_color[e, 2]
            ar = a * cr
            ag = a * cg
            ab = a * cb
            keep = 1.0 - a
            limit = h * (h + 1)
            for yy in range(max(iy - h, y0), min(iy + h + 1, y1)):
                dy = yy - iy
                for xx in range(max(ix - h, x0), min(ix + h + 1, x1)):
                    dx = xx - ix
                    if round_footprint and dx * dx + dy * dy > limit:
                        continue
                    buf[yy - y0, xx - x0, 0] = ar + keep * buf[yy - y0, xx - x0, 0]
                    buf[yy - y0, xx - x0, 1] = ag + keep * buf[yy - y0, xx - x0, 1]
                    buf[yy - y0, xx - x0, 2] = ab + keep * buf[yy - y0, xx - x0, 2]
        for yy in range(y1 - y0):
            for xx in range(x1 - x0):
                for k in range(3):
                    image[y0 + yy, x0 + xx, k] = np.float32(buf[yy, xx, k])
