"""Ray-splat preview renderer (paper §4, Eq. 16): footprints, compositing order, colours, outputs."""

import math
import subprocess
import sys

import numba
import numpy as np
import pytest
from PIL import Image

from conftest import make_manifest, write_synthetic_cache
from foamfx.io.cache import FOAM_TYPES, WATER_ATTRIBUTES, CacheWriter, open_shot
from foamfx.cli.main import main as foamfx_main
from foamfx.render import colormap, output, render
from foamfx.world.camera import Camera, auto_camera, select_camera
from foamfx.render.render import Layer, RenderOptions, splat_layers

W, H = 21, 15                     # odd sizes: the image centre is a pixel centre
CAM = Camera("test", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 90.0)  # looks down -z, f = 1


def point_at_pixel(col, row, depth, width=W, height=H):
    """World point (camera CAM) that projects onto the centre of pixel (col, row), by hand:
    fov 90 -> ndc_x = x / (depth * aspect), ndc_y = y / depth; pixel x = (ndc_x + 1) W / 2, rows from the top."""
    ndc_x = 2.0 * (col + 0.5) / width - 1.0
    ndc_y = 1.0 - 2.0 * (row + 0.5) / height
    return (ndc_x * depth * width / height, ndc_y * depth, -depth)


def one_layer(points, colors, ids=None, alpha=0.07, radius=None, opacity=None):
    points = np.asarray(points, np.float32).reshape(-1, 3)
    ids = np.arange(len(points), dtype=np.int64) if ids is None else np.asarray(ids, np.int64)
    opacity = None if opacity is None else np.asarray(opacity, np.float32)
    return Layer(points, ids, np.asarray(colors, np.float32), alpha, radius, opacity)


def composite_by_hand(background, colors, alpha):
    """Eq. (16) applied to one pixel for colours listed farthest first."""
    p = np.asarray(background, np.float64)
    for c in colors:
        p = alpha * np.asarray(c, np.float64) + (1.0 - alpha) * p
    return p


def test_single_particle_covers_exactly_its_3x3_footprint_with_eq16_colour():
    background = (0.1, 0.2, 0.3)
    c = colormap.WATER_COLOR
    for col, row in [(10, 7), (3, 4), (0, 0), (W - 1, H - 1)]:
        image = splat_layers([one_layer(point_at_pixel(col, row, 2.0), c)], CAM, W, H, background)
        expected = np.empty((H, W, 3))
        expected[:] = background
        rows, cols = slice(max(row - 1, 0), row + 2), slice(max(col - 1, 0), col + 2)
        expected[rows, cols] = composite_by_hand(background, [c], colormap.ALPHA)
        np.testing.assert_allclose(image, expected, rtol=0, atol=1e-7)
        assert image.dtype == np.float32 and image.shape == (H, W, 3)


def test_k_overlapping_splats_give_one_minus_one_minus_alpha_to_the_k():
    c = np.array([1.0, 0.5, 0.25])
    for k in (1, 2, 5, 40):
        points = [point_at_pixel(10, 7, 2.0 + 0.1 * i) for i in range(k)]
        image = splat_layers([one_layer(points, c)], CAM, W, H)
        expected = c * (1.0 - (1.0 - colormap.ALPHA) ** k)
        np.testing.assert_allclose(image[6:9, 9:12].reshape(-1, 3), np.tile(expected, (9, 1)), rtol=1e-6)
        assert image[:6].max() == 0.0 and image[:, :9].max() == 0.0


def test_depth_order_not_input_order_decides_and_front_dominates():
    rng = np.random.default_rng(3)
    n, alpha = 6, 0.6
    depths = rng.permutation(np.linspace(1.5, 6.0, n))
    colors = rng.uniform(0.0, 1.0, (n, 3)).astype(np.float32)
    points = [point_at_pixel(10, 7, d) for d in depths]
    ids = rng.permutation(n) * 7
    image = splat_layers([one_layer(points, colors, ids, alpha)], CAM, W, H)
    far_to_near = np.argsort(-depths)
    expected = composite_by_hand((0, 0, 0), colors[far_to_near], alpha)
    np.testing.assert_allclose(image[7, 10], expected, rtol=1e-6)
    front = colors[np.argmin(depths)]
    assert np.abs(image[7, 10] - front).max() < np.abs(image[7, 10] - colors[np.argmax(depths)]).max()
    for seed in range(3):
        perm = np.random.default_rng(seed).permutation(n)
        shuffled = splat_layers([one_layer(np.asarray(points)[perm], colors[perm], ids[perm], alpha)], CAM, W, H)
        assert np.array_equal(shuffled, image)


def test_equal_depths_are_ordered_by_layer_then_id():
    alpha, red, green, blue = 0.5, (1, 0, 0), (0, 1, 0), (0, 0, 1)
    p = point_at_pixel(10, 7, 3.0)
    # ids 5 (red) and 3 (green) at the same depth: id 3 is drawn first, red ends on top
    image = splat_layers([one_layer([p, p], [red, green], [5, 3], alpha)], CAM, W, H)
    np.testing.assert_allclose(image[7, 10], composite_by_hand((0, 0, 0), [green, red], alpha), rtol=1e-6)
    # a second layer at the same depth goes over the first, whatever the ids
    layers = [one_layer([p], [blue], [9], alpha), one_layer([p], [red], [0], alpha)]
    image = splat_layers(layers, CAM, W, H)
    np.testing.assert_allclose(image[7, 10], composite_by_hand((0, 0, 0), [blue, red], alpha), rtol=1e-6)


def project_by_hand(positions, view_proj, width, height):
    """(px, py, depth) of the paper's fixed 3 x 3 splats in numpy, independent of the renderer's kernel:
    clip = V P x (term by term in float64, as written), pixel = floor of the NDC mapped to the image
    (row 0 at the top), depth = clip w as float32; depth -1 where culled (clip volume, image)."""
    x, y, z = (positions[:, k].astype(np.float64) for k in range(3))
    cx, cy, cz, cw = (view_proj[r, 0] * x + view_proj[r, 1] * y + view_proj[r, 2] * z + view_proj[r, 3]
                      for r in range(4))
    with np.errstate(divide="ignore", invalid="ignore"):
        px = np.floor((cx / cw + 1.0) * 0.5 * width)
        py = np.floor((1.0 - cy / cw) * 0.5 * height)
        ok = (cw > 0) & (np.abs(cz / cw) <= 1.0)
    ok &= (px + 1 >= 0) & (px - 1 < width) & (py + 1 >= 0) & (py - 1 < height)
    depth = np.where(ok, cw, -1.0).astype(np.float32)
    return np.where(ok, px, 0).astype(np.int64), np.where(ok, py, 0).astype(np.int64), depth


def reference_render(layers, camera, width, height):
    """Serial Eq. (16), one particle at a time in (depth desc, layer, id) order, projected by hand."""
    rows = []
    view_proj = camera.view_projection(width, height)
    for k, layer in enumerate(layers):
        n = len(layer.positions)
        px, py, depth = project_by_hand(np.asarray(layer.positions), view_proj, width, height)
        opacity = np.ones(n, np.float32) if layer.opacity is None else layer.opacity
        colors = np.broadcast_to(layer.colors, (n, 3))
        for i in np.flatnonzero(depth >= 0):
            rows.append((-float(depth[i]), k, int(layer.ids[i]), px[i], py[i], colors[i],
                         layer.alpha * float(opacity[i])))
    image = np.zeros((height, width, 3))
    for _, _, _, x, y, color, alpha in sorted(rows, key=lambda r: r[:3]):
        sub = image[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2]
        sub[:] = alpha * np.asarray(color, np.float64) + (1 - alpha) * sub
    return image


def test_many_particles_over_many_tiles_equal_a_serial_back_to_front_pass():
    rng = np.random.default_rng(0)
    width, height = 97, 70          # several 32-pixel tiles, ragged edges
    camera = Camera("c", (0.5, 0.5, 2.0), (0.5, 0.5, 0.0), (0, 1, 0), 50.0)
    layers = []
    for k in range(3):
        n = 1500
        pos = rng.uniform(-0.2, 1.2, (n, 3)).astype(np.float32)
        pos[:400, 2] = 0.25         # a flat sheet facing the camera: long runs of equal depths
        # layer 0: colour per particle; 1: colour per particle, fading; 2: one colour, fading (as foam)
        colors = rng.uniform(0, 1, (n, 3)) if k < 2 else (1.0, 1.0, 1.0)
        opacity = None if k == 0 else np.where(rng.uniform(size=n) < 0.2, 0.0, rng.uniform(0, 1, n))
        layers.append(one_layer(pos, colors, rng.permutation(n) + 10 * k, 0.3, opacity=opacity))
    image = splat_layers(layers, camera, width, height)
    np.testing.assert_allclose(image, reference_render(layers, camera, width, height), rtol=0, atol=2e-6)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = splat_layers(layers, camera, width, height)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(single, image)


def test_tile_radix_sort_is_a_stable_sort_on_the_depth_key():
    from foamfx.render.splat import radix_argsort_high

    rng = np.random.default_rng(4)
    keys = rng.integers(0, 2**32, 3000, dtype=np.uint64)
    keys[::3] = keys[0]                       # long runs of equal keys
    keys[1::7] = 2**31 + 5                    # keys that share their high digits
    words = (keys << np.uint64(32)) | rng.integers(0, 2**32, 3000, dtype=np.uint64)
    np.testing.assert_array_equal(radix_argsort_high(words), np.argsort(keys, kind="stable"))


def test_radius_footprint_is_round_and_scales_with_the_projected_radius():
    depth = 2.0
    focal = CAM.focal_pixels(H)                  # = H / 2 for a 90 degree fov
    for r_px, expected_count in [(0.4, 9), (2.4, 21), (3.0, 37)]:
        layer = one_layer(point_at_pixel(10, 7, depth), (1, 1, 1), radius=r_px * depth / focal)
        image = splat_layers([layer], CAM, W, H, footprint="radius")
        ys, xs = np.nonzero(image[..., 0])
        h = max(1, int(math.floor(r_px + 0.5)))
        assert len(xs) == expected_count
        assert np.all((xs - 10) ** 2 + (ys - 7) ** 2 <= h * (h + 1))


def test_particles_behind_the_camera_or_non_finite_are_not_drawn():
    points = [(0.0, 0.0, 2.0), (np.nan, 0.0, -2.0), (np.inf, 0.0, -2.0)]
    image = splat_layers([one_layer(points, (1, 1, 1))], CAM, W, H)
    assert image.max() == 0.0


def test_camera_matrices_follow_opengl_conventions():
    cam = Camera("c", (1.0, 2.0, 5.0), (1.0, 2.0, 0.0), (0, 1, 0), 60.0, near=0.5, far=50.0)
    view = cam.view_matrix()
    np.testing.assert_allclose(view @ [1.0, 2.0, 0.0, 1.0], [0, 0, -5, 1], atol=1e-12)
    proj = cam.projection_matrix(2.0)
    for d, z_ndc in [(0.5, -1.0), (50.0, 1.0)]:
        clip = proj @ [0.0, 0.0, -d, 1.0]
        assert clip[3] == pytest.approx(d) and clip[2] / clip[3] == pytest.approx(z_ndc)
    top = proj @ [0.0, math.tan(math.radians(30.0)) * 4.0, -4.0, 1.0]
    assert top[1] / top[3] == pytest.approx(1.0)


def test_manifest_cameras_by_name_and_automatic_framing_of_the_domain():
    manifest = make_manifest("water", [1, 2, 3])
    assert select_camera(manifest).name == "main"
    with pytest.raises(Exception, match=r"cameras: no camera named 'side' \(has: main\)"):
        select_camera(manifest, "side")
    manifest["cameras"] = []
    camera = select_camera(manifest, aspect=16 / 9)
    lower = np.array(manifest["domain"]["origin"])
    upper = lower + manifest["domain"]["size"]
    corners = np.array([[x, y, z, 1.0] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])
                        for z in (lower[2], upper[2])])
    clip = corners @ camera.view_projection(1600, 900).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert np.all(clip[:, 3] > 0) and np.all(np.abs(ndc) <= 1.0)
    assert auto_camera(lower, upper, 1.0, "Z").up == (0.0, 0.0, 1.0)


def test_color_map_end_points_and_middle():
    colors = colormap.blue_green_red([2.0, 4.0, 6.0, 1.0, 9.0], 2.0, 6.0)
    np.testing.assert_array_equal(colors[:3], [[0, 0, 1], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(colors[3:], [[0, 0, 1], [1, 0, 0]])   # clamped outside the range
    np.testing.assert_allclose(colormap.blue_green_red([3.0], 2.0, 6.0), [[0, 0.5, 0.5]])


@pytest.mark.parametrize("color_by", ["omega", "speed", "lifespan", "age"])
def test_color_by_maps_the_frame_range_of_the_attribute_to_the_map_ends(foam_cache, color_by):
    out, water, foam = foam_cache
    shots = [open_shot(out)]
    render.check_color_by(shots, color_by)
    sides, (lo, hi) = render.shot_layers(shots, 3, RenderOptions(color_by=color_by))
    water_layer, foam_layer = sides[0]
    attr = colormap.attribute_name(color_by)
    values, colors = [], []
    for written, layer in ((water[3], water_layer), (foam[3], foam_layer)):
        if attr not in written:          # water has no lifespan / foam_type: paper colour
            np.testing.assert_allclose(layer.colors, colormap.WATER_COLOR, rtol=1e-6)
            continue
        v = written[attr].astype(np.float64)
        values.append(np.linalg.norm(v, axis=1) if v.ndim == 2 else v)
        colors.append(layer.colors)
    values, colors = np.concatenate(values), np.concatenate(colors)
    assert (lo, hi) == (values.min(), values.max())
    np.testing.assert_array_equal(colors[values == lo], np.tile([0, 0, 1], ((values == lo).sum(), 1)))
    np.testing.assert_array_equal(colors[values == hi], np.tile([1, 0, 0], ((values == hi).sum(), 1)))
    middle = np.argmin(np.abs(values - 0.5 * (lo + hi)))
    t = (values[middle] - lo) / (hi - lo)
    np.testing.assert_allclose(colors[middle], [0, 1, 0], atol=2 * abs(t - 0.5) + 1e-6)


def test_opacity_multiplies_the_splat_alpha_and_zero_draws_nothing():
    background, c, alpha = (0.1, 0.2, 0.3), (1.0, 1.0, 1.0), 0.5
    for opacity in (1.0, 0.4, 0.0):
        image = splat_layers([one_layer(point_at_pixel(10, 7, 2.0), c, alpha=alpha, opacity=[opacity])],
                             CAM, W, H, background)
        expected = composite_by_hand(background, [c], alpha * np.float32(opacity))
        np.testing.assert_allclose(image[6:9, 9:12].reshape(-1, 3), np.tile(expected, (9, 1)), rtol=1e-6)
        assert np.all(image[:6] == np.float32(background))
    # the same particle in a layer without opacity is drawn at full c_a
    full = splat_layers([one_layer(point_at_pixel(10, 7, 2.0), c, alpha=alpha)], CAM, W, H, background)
    np.testing.assert_allclose(full[7, 10], composite_by_hand(background, [c], alpha), rtol=1e-6)


def test_fading_foam_fades_in_the_render(foam_cache):
    out, _, foam = foam_cache
    shots = [open_shot(out)]
    (water_layer, foam_layer), = render.shot_layers(shots, 2, RenderOptions())[0]
    assert water_layer.opacity is None
    np.testing.assert_array_equal(foam_layer.opacity, foam[2]["opacity"])
    np.testing.assert_allclose(foam_layer.colors, colormap.FOAM_COLOR)
    # newborn foam (opacity 0) leaves the image exactly as it is without it
    options = RenderOptions(width=96, height=64)
    camera = render.shot_camera(shots, None, options, 2)
    invisible = foam[2]["opacity"] == 0
    assert invisible.any()
    kept = Layer(foam_layer.positions[~invisible], foam_layer.ids[~invisible], foam_layer.colors,
                 foam_layer.alpha, None, foam_layer.opacity[~invisible])
    assert np.array_equal(splat_layers([water_layer, foam_layer], camera, 96, 64),
                          splat_layers([water_layer, kept], camera, 96, 64))


def test_color_by_type_gives_each_foam_type_its_colour(foam_cache):
    out, _, foam = foam_cache
    shots = [open_shot(out)]
    options = RenderOptions(color_by="type")
    sides, lo_hi = render.shot_layers(shots, 3, options)
    water_layer, foam_layer = sides[0]
    assert lo_hi is None
    np.testing.assert_allclose(water_layer.colors, colormap.WATER_COLOR)     # water has no type
    names = {v: k for k, v in FOAM_TYPES.items()}
    expected = np.array([colormap.TYPE_COLORS[names[t]] for t in foam[3]["foam_type"]], np.float32)
    np.testing.assert_array_equal(foam_layer.colors, expected)
    assert len(set(map(tuple, colormap.TYPE_COLORS.values())) | {colormap.WATER_COLOR, colormap.FOAM_COLOR}) == 6
    key = render.color_key(shots, options, lo_hi)
    assert [label for label, _ in key.entries] == ["water", "spray", "surface", "fast_surface", "bubble"]
    np.testing.assert_array_equal(colormap.category_colors("foam_type", [0, 3, 4, -1, 1.5]),
                                  np.array([colormap.TYPE_COLORS["spray"], colormap.TYPE_COLORS["bubble"]]
                                           + [colormap.OTHER_COLOR] * 3, np.float32))


def test_render_cli_draws_the_type_key_and_no_key_leaves_the_render(foam_cache, tmp_path):
    out, _, _ = foam_cache
    args = ["render", str(out), "--size", "320x240", "--color-by", "type", "--frames", "2", "--no-video", "--quiet"]
    assert foamfx_main(args + ["--out", str(tmp_path / "key")]) == 0
    assert foamfx_main(args + ["--out", str(tmp_path / "plain"), "--no-key"]) == 0
    with_key = np.asarray(Image.open(tmp_path / "key" / "frame_000002.png"))
    plain = np.asarray(Image.open(tmp_path / "plain" / "frame_000002.png"))
    shots = [open_shot(out)]
    options = RenderOptions(width=320, height=240, color_by="type")
    (image,) = render.render_frame(shots, 2, render.shot_camera(shots, None, options, 2), options)
    assert np.array_equal(plain, output.to_uint8(image))
    changed = np.argwhere((with_key != plain).any(axis=2))
    assert changed[:, 0].min() > 240 // 2 and changed[:, 1].max() < 320 // 2     # bottom-left corner only
    corner = with_key[120:, :160].reshape(-1, 3)
    for color in list(colormap.TYPE_COLORS.values()) + [colormap.WATER_COLOR]:
        swatch = np.round(255 * np.asarray(color)).astype(np.uint8)
        assert (corner == swatch).all(axis=1).sum() >= 25, color             # a solid swatch of each colour


def test_continuous_key_shows_the_map_and_the_frame_range(foam_cache, tmp_path):
    out, _, foam = foam_cache
    shots = [open_shot(out)]
    options = RenderOptions(width=320, height=240, color_by="lifespan")
    _, key = render.render_frame_with_key(shots, 2, render.shot_camera(shots, None, options, 2), options)
    assert key.title == "lifespan [s]" and key.entries is None
    assert key.value_range == (foam[2]["lifespan"].min(), foam[2]["lifespan"].max())
    assert render.color_key(shots, RenderOptions(color_by="omega"), (0.0, 1.0)).title == "|omega| [rad/s]"
    assert foamfx_main(["render", str(out), "--size", "320x240", "--color-by", "lifespan", "--frames", "2",
                        "--no-video", "--quiet", "--out", str(tmp_path / "k")]) == 0
    corner = np.asarray(Image.open(tmp_path / "k" / "frame_000002.png"))[120:, :160].reshape(-1, 3)
    for end in ((0, 0, 255), (255, 0, 0)):                   # both ends of the bar are drawn
        assert (corner == end).all(axis=1).sum() >= 4, end


def test_range_with_type_is_a_one_line_error(foam_cache, tmp_path, capsys):
    out, _, _ = foam_cache
    code = foamfx_main(["render", str(out), "--out", str(tmp_path / "r"), "--color-by", "type", "--range", "0:3",
                        "--quiet", "--no-video"])
    err = capsys.readouterr().err
    assert code == 2 and "--range: '0:3'" in err and len(err.strip().splitlines()) == 1


def test_fixed_range_maps_lo_to_blue_and_hi_to_red(water_cache):
    out, written = water_cache
    options = RenderOptions(color_by="acceleration", value_range=colormap.parse_range("1:3"))
    (layers,), lo_hi = render.shot_layers([open_shot(out)], 2, options)
    a = written[2]["acceleration"]
    assert lo_hi == (1.0, 3.0)
    np.testing.assert_array_equal(layers[0].colors[a <= 1.0], np.tile([0, 0, 1], (int((a <= 1.0).sum()), 1)))
    np.testing.assert_array_equal(layers[0].colors[a >= 3.0], np.tile([1, 0, 0], (int((a >= 3.0).sum()), 1)))


def test_overlay_comparison_draws_each_cache_in_its_own_colour(tmp_path):
    def single_particle_cache(folder, x):
        writer = CacheWriter(folder, WATER_ATTRIBUTES)
        writer.write_manifest(make_manifest("water", [1]))
        n = 1
        arrays = {name: np.zeros(spec.shape(n)) for name, spec in WATER_ATTRIBUTES.items()}
        writer.write_frame(1, arrays | {"id": [7], "position": [[x, 0.3, 0.5]]})
    single_particle_cache(tmp_path / "with", 0.3)
    single_particle_cache(tmp_path / "without", 0.7)
    shots = [open_shot(tmp_path / "with"), open_shot(tmp_path / "without")]
    options = RenderOptions(width=64, height=36)
    camera = render.shot_camera(shots, None, options, 1)
    (image,) = render.render_frame(shots, 1, camera, options, overlay=True)
    lit = image[image.max(axis=2) > 0]
    colours = {tuple(np.round(c / colormap.ALPHA, 5)) for c in lit}
    assert colours == {(1.0, 1.0, 1.0), (1.0, 0.0, 0.0)} and len(lit) == 18


def test_render_cli_writes_pngs_contact_sheet_and_mp4(water_cache, tmp_path):
    import imageio.v3 as iio

    out, _ = water_cache
    write_synthetic_cache(out / "foam", "foam", count=150, seed=1)
    dest = tmp_path / "preview"
    r = subprocess.run([sys.executable, "-m", "foamfx", "render", str(out), "--out", str(dest), "--size", "64x48",
                        "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    shots = [open_shot(out)]
    options = RenderOptions(width=64, height=48)
    camera = render.shot_camera(shots, None, options, 1)
    for f in (1, 2, 3):
        png = np.asarray(Image.open(dest / f"frame_{f:06d}.png"))
        (image,) = render.render_frame(shots, f, camera, options)
        assert np.array_equal(png, output.to_uint8(image))          # the file is the render
        assert (png.max(axis=2) > 0).sum() > 100
    sheet = Image.open(dest / "contact_sheet.png")
    assert sheet.size[0] > 3 * 32 and sheet.mode == "RGB"
    frames = list(iio.imiter(dest / "preview.mp4", plugin="FFMPEG"))
    assert len(frames) == 3 and frames[0].shape == (48, 64, 3)
    assert not list(dest.glob(".*tmp*"))


def test_side_by_side_comparison_and_frame_range(water_cache, tmp_path):
    out, _ = water_cache
    other = tmp_path / "other"
    write_synthetic_cache(other / "water", "water", seed=5)
    dest = tmp_path / "cmp"
    code = foamfx_main(["render", str(out), "--compare", str(other), "--compare-mode", "side-by-side",
                        "--out", str(dest), "--size", "40x30", "--frames", "2:3", "--no-video", "--quiet",
                        "--color-by", "speed"])
    assert code == 0
    assert sorted(p.name for p in dest.iterdir()) == ["contact_sheet.png", "frame_000002.png", "frame_000003.png"]
    assert Image.open(dest / "frame_000002.png").size == (2 * 40 + 2, 30)


def corrupt_first_frame(folder):
    path = folder / "frame_000001.npz"
    path.write_bytes(path.read_bytes()[:100])
    return path


@pytest.mark.parametrize("case, extra, message", [
    ("missing", [], "no such file or directory"),
    ("camera", ["--camera", "nope"], "cameras: no camera named 'nope'"),
    ("size", ["--size", "640by480"], "--size: '640by480'"),
    ("color", ["--color-by", "vorticity"], "attributes: no 'vorticity' to colour by"),
    ("corrupt", [], "frame_000001.npz: corrupt or truncated"),
])
def test_render_bad_input_is_one_line_and_exit_2(water_cache, tmp_path, capsys, case, extra, message):
    out, _ = water_cache
    if case == "missing":
        out = tmp_path / "nowhere"
    if case == "corrupt":
        corrupt_first_frame(out / "water")
    code = foamfx_main(["render", str(out), "--out", str(tmp_path / "r"), "--quiet", "--no-video"] + extra)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_render_cli_missing_cache_subprocess_exit_status(tmp_path):
    r = subprocess.run([sys.executable, "-m", "foamfx", "render", str(tmp_path), "--out", str(tmp_path / "r")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no foamfx cache here" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""
