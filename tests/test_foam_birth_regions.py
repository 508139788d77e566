"""Candidate regions (Eqs. 6, 10) and marching squares: areas, empty maps, saddles, tiling."""

import numpy as np
import pytest

from foamfx.foam import regions


def _centre_in_c(D, gamma):
    """(ny - 1, nx - 1) bool: whether C joins a saddle cell's diagonal (the cell's mean d > gamma)."""
    return 0.25 * (D[:-1, :-1] + D[:-1, 1:] + D[1:, :-1] + D[1:, 1:]) > gamma


def coverage(tri_xy, shape, samples=4):
    """How many triangles cover each of ``samples``^2 points per cell (ny - 1, nx - 1, samples^2)."""
    ny, nx = shape
    # sample points off every cell edge, midpoint line and diagonal (x and y offsets differ)
    oy, ox = np.meshgrid((np.arange(samples) + 0.41) / samples, (np.arange(samples) + 0.63) / samples,
                         indexing="ij")
    jy, ix = np.mgrid[0:ny - 1, 0:nx - 1]
    px = (ix[..., None] + ox.reshape(-1)).reshape(-1)
    py = (jy[..., None] + oy.reshape(-1)).reshape(-1)
    count = np.zeros(px.shape, dtype=np.int64)
    cell_of = (np.floor(py).astype(np.int64) * (nx - 1) + np.floor(px).astype(np.int64))
    by_cell = np.argsort(cell_of, kind="stable")
    starts = np.searchsorted(cell_of[by_cell], np.arange((ny - 1) * (nx - 1) + 1))
    for a, b, c in tri_xy:  # a triangle lies in one cell: test only that cell's points
        cell = int(np.floor((a[1] + b[1] + c[1]) / 3.0)) * (nx - 1) + int(np.floor((a[0] + b[0] + c[0]) / 3.0))
        idx = by_cell[starts[cell]:starts[cell + 1]]
        x, y = px[idx], py[idx]

        def side(p, q):
            return (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])
        count[idx] += (side(a, b) > 1e-12) & (side(b, c) > 1e-12) & (side(c, a) > 1e-12)
    return count


def disk(shape, centre, radius):
    j, i = np.mgrid[0:shape[0], 0:shape[1]]
    inside = (i - centre[0]) ** 2 + (j - centre[1]) ** 2 < radius ** 2
    jc, ic = np.mgrid[0:shape[0] - 1, 0:shape[1] - 1]
    centre_in = (ic + 0.5 - centre[0]) ** 2 + (jc + 0.5 - centre[1]) ** 2 < radius ** 2
    return inside, centre_in


@pytest.mark.parametrize("radius", [12.0, 40.3, 97.0])
def test_disk_mask_area_is_pi_r_squared(radius):
    inside, centre_in = disk((300, 400), (200.3, 150.6), radius)
    tri_xy, tri_node = regions.triangulate(inside, centre_in)
    areas = regions.triangle_areas(tri_xy)
    assert np.all(areas > 0)  # counter-clockwise, non-degenerate
    assert areas.sum() == pytest.approx(np.pi * radius ** 2, rel=0.02)
    # every vertex takes its depth and water from a node inside the region
    assert inside.reshape(-1)[tri_node].all()


def test_empty_and_full_masks():
    xy, node = regions.triangulate(np.zeros((30, 40), bool), np.zeros((29, 39), bool))
    assert xy.shape == (0, 3, 2) and node.shape == (0, 3)
    xy, _ = regions.triangulate(np.ones((30, 40), bool), np.ones((29, 39), bool))
    assert len(xy) == 2 * 29 * 39 and regions.triangle_areas(xy).sum() == pytest.approx(29 * 39)


@pytest.mark.parametrize("centre_in", [True, False])
def test_saddles_give_no_overlapping_triangles(centre_in):
    j, i = np.mgrid[0:9, 0:9]
    checker = (i + j) % 2 == 0  # every cell is a saddle
    xy, _ = regions.triangulate(checker, np.full((8, 8), centre_in))
    cover = coverage(xy, checker.shape)
    assert cover.max() == 1
    # joined: a hexagon of 3/4 of the cell; split: two corner triangles of 1/8 each
    assert regions.triangle_areas(xy).sum() == pytest.approx(64 * (0.75 if centre_in else 0.25))


def smooth_field(shape, seed, scale):
    rng = np.random.default_rng(seed)
    j, i = np.mgrid[0:shape[0], 0:shape[1]]
    field = np.zeros(shape)
    for _ in range(6):
        kx, ky, phase = rng.normal(0, 1.0 / scale), rng.normal(0, 1.0 / scale), rng.uniform(0, 2 * np.pi)
        field += np.cos(kx * i + ky * j + phase)
    return field


@pytest.mark.parametrize("noise", [False, True])
def test_wave_and_surface_regions_never_overlap_and_fill_c(noise):
    shape = (60, 80)
    if noise:  # the worst case: labels change at every node
        rng = np.random.default_rng(0)
        D, F = rng.uniform(0.0, 10.0, shape), rng.normal(0.0, 10.0, shape)
    else:  # maps as the water gives them: regions many nodes wide
        D, F = 5.0 + 3.0 * smooth_field(shape, 1, 8.0), 4.0 * smooth_field(shape, 2, 6.0)
    gamma, beta = 4.0, 2.0
    labels = regions.region_labels(D, F, gamma, beta)
    assert set(np.unique(labels)) == {regions.OUTSIDE, regions.IN_C, regions.IN_C_STAR}
    # Eq. (10): C* is the part of C where f > beta
    assert np.all(D[labels == regions.IN_C_STAR] > gamma) and np.all(F[labels == regions.IN_C_STAR] > beta)
    joins = regions.saddle_centres(labels, D, F, gamma, beta)
    wave, _ = regions.triangulate(labels == regions.IN_C_STAR, joins[regions.IN_C_STAR])
    surface, _ = regions.triangulate(labels == regions.IN_C, joins[regions.IN_C])
    both = coverage(np.concatenate([wave, surface]), shape)
    assert both.max() == 1  # the two never overlap, saddles of either kind included
    c_tri, _ = regions.triangulate(labels != regions.OUTSIDE, _centre_in_c(D, gamma))
    c_cover = coverage(c_tri, shape)
    assert np.all(both <= c_cover)  # and lie in C's own triangles
    # they fill them except in cells where all three labels meet (no binary mask can split those)
    corners = np.stack([labels[:-1, :-1], labels[:-1, 1:], labels[1:, 1:], labels[1:, :-1]], -1)
    three = np.stack([(corners == k).any(-1) for k in (0, 1, 2)], -1).all(-1)
    missed = (both < c_cover).reshape(shape[0] - 1, shape[1] - 1, -1).any(-1)
    assert not np.any(missed & ~three)
    a_parts = regions.triangle_areas(wave).sum() + regions.triangle_areas(surface).sum()
    a_c = regions.triangle_areas(c_tri).sum()
    assert a_parts <= a_c * (1 + 1e-12)
    if not noise:
        assert a_parts >= 0.99 * a_c


def test_unproject_inverts_a_known_projection():
    P = np.array([[1.5, 0.0, 0.0, 0.1], [0.0, 2.0, 0.0, -0.2], [0.0, 0.0, -1.001, -0.02],
                  [0.0, 0.0, -1.0, 0.0]])
    Q = np.linalg.inv(P)
    x = np.array([[0.3, -0.2, -2.0], [1.0, 0.5, -7.0]])
    clip = np.c_[x, np.ones(2)] @ P.T
    xp = 800 * (0.5 + 0.5 * clip[:, 0] / clip[:, 3])
    yp = 600 * (0.5 + 0.5 * clip[:, 1] / clip[:, 3])
    np.testing.assert_allclose(regions.unproject(Q, 800, 600, xp, yp, clip[:, 2]), x, rtol=1e-12)
