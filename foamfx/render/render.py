"""Preview rendering of particle caches: layers in, float image out.

A *layer* is one set of particles with colours and one alpha (the water of a
frame, its foam, or a comparison cache). :func:`splat_layers` composites any
number of layers together in one back-to-front order with Eq. (16); the rest
of this module turns cache frames into layers (paper colours, ``--color-by``,
comparison colours). Reads caches only, through :func:`foamfx.io.cache.open`.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from foamfx.io import cache as cache_io
from foamfx.core.errors import FoamfxError
from foamfx.render import colormap, splat
from foamfx.world.camera import select_camera


@dataclass
class Layer:
    """Particles drawn with Eq. (16).

    positions : (n, 3) float32, m;  ids : (n,) int64 (ties in depth are broken by id)
    colors : (n, 3) float32 per particle, or one (3,) colour for all
    alpha : c_a in (0, 1];  radius : particle radius in m for the radius footprint, or None
    opacity : (n,) float32 in [0, 1] multiplied into c_a per particle (foam
        fading in and out), or None for c_a everywhere
    """

    positions: np.ndarray
    ids: np.ndarray
    colors: np.ndarray
    alpha: float = colormap.ALPHA
    radius: float = None
    opacity: np.ndarray = None


@dataclass
class RenderOptions:
    """What ``foamfx render`` sets: image size (pixels), colours (0..1), footprint."""

    width: int = 1280
    height: int = 720
    background: tuple = (0.0, 0.0, 0.0)
    alpha: float = colormap.ALPHA
    color_by: str = None
    value_range: tuple = None
    footprint: str = "fixed"            # "fixed": 3 x 3 pixels (paper); "radius": projected radius
    radius: float = None                # metres; overrides manifest["particle_radius"]
    timings: dict = field(default_factory=dict)
    workspace: "Workspace" = field(default_factory=lambda: Workspace())


class Workspace:
    """Scratch arrays reused from frame to frame.

    Fresh memory costs a page fault per 4 KiB on first touch, a good part of
    the binning time of a 5 M particle frame; a render keeps one workspace.
    """

    def __init__(self):
        self._arrays = {}

    def array(self, name, shape, dtype):
        """An uninitialised C-contiguous array of ``shape`` (grown with 25 % slack as needed)."""
        shape = (int(shape),) if np.isscalar(shape) else tuple(int(x) for x in shape)
        size = int(np.prod(shape))
        a = self._arrays.get(name)
        if a is None or a.dtype != np.dtype(dtype) or a.size < size:
            a = self._arrays[name] = np.empty(size + size // 4 + 1, dtype)
        return a[:size].reshape(shape)


class _Clock:
    """Adds wall seconds per stage to ``timings[name]`` and process CPU seconds to ``timings[name + "_cpu"]``."""

    def __init__(self, timings):
        self.timings = timings
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def stage(self, name):
        wall, cpu = time.perf_counter(), time.process_time()
        self.timings[name] = self.timings.get(name, 0.0) + wall - self.wall
        self.timings[name + "_cpu"] = self.timings.get(name + "_cpu", 0.0) + cpu - self.cpu
        self.wall, self.cpu = wall, cpu


def _nchunks(n):
    return int(min(64, max(1, n // 32768)))


def splat_layers(layers, camera, width, height, background=(0.0, 0.0, 0.0), footprint="fixed", timings=None,
                 workspace=None):
    """Composite ``layers`` into a (height, width, 3) float32 image, back to front (Eq. 16).

    ``footprint="fixed"`` gives every particle the paper's 3 x 3 pixels around
    the pixel containing its projection; ``"radius"`` scales a round footprint
    with each layer's projected ``radius`` (never smaller than 3 x 3). Stage
    times are added to ``timings``: wall seconds under project, bin, sort,
    splat, process CPU seconds (all threads) under project_cpu, ... Pass the
    same :class:`Workspace` for every frame of a sequence to reuse scratch memory.
    """
    timings = {} if timings is None else timings
    clock = _Clock(timings)
    sizes = [len(layer.positions) for layer in layers]
    n = int(sum(sizes))
    work = Workspace() if workspace is None else workspace
    pixel_x, pixel_y = work.array("pixel_x", n, np.int32), work.array("pixel_y", n, np.int32)
    half_width, depth = work.array("half_width", n, np.int32), work.array("depth", n, np.float32)
    layer_index = work.array("layer", n, np.int32)
    uniform = np.array([np.ndim(layer.colors) == 1 for layer in layers] or [True])
    layer_color = np.zeros((max(1, len(layers)), 3), np.float32)
    particle_color = work.array("color", (0 if uniform.all() else n, 3), np.float32)
    fading = np.array([layer.opacity is not None for layer in layers] or [False])
    particle_opacity = work.array("opacity", n, np.float32) if fading.any() else None
    if len(layers) == 1:
        ids = np.ascontiguousarray(layers[0].ids, dtype=np.int64).reshape(-1)
    else:
        ids = np.concatenate([np.asarray(layer.ids, np.int64).reshape(-1) for layer in layers]
                             or [np.empty(0, np.int64)])
    if ids.shape != (n,):
        raise ValueError(f"ids: {ids.shape[0]} for {n} particles")
    view_proj = np.ascontiguousarray(camera.view_projection(width, height))
    focal = camera.focal_pixels(height)
    start = 0
    for k, layer in enumerate(layers):
        end = start + sizes[k]
        radius_focal = 0.0
        if footprint == "radius":
            if layer.radius is None or not layer.radius > 0:
                raise FoamfxError("particle_radius: needed for the radius footprint (pass --radius)")
            radius_focal = float(layer.radius) * focal
        positions = np.ascontiguousarray(layer.positions, dtype=np.float32).reshape(-1, 3)
        splat.project_points(positions, view_proj, width, height, radius_focal, splat.MAX_HALF_WIDTH,
                             pixel_x[start:end], pixel_y[start:end], half_width[start:end], depth[start:end])
        layer_index[start:end] = k
        if uniform[k]:
            layer_color[k] = layer.colors
        else:
            particle_color[start:end] = layer.colors
        if fading[k]:
            opacity = particle_opacity[start:end]
            opacity[:] = np.reshape(layer.opacity, -1)
            np.clip(opacity, 0.0, 1.0, out=opacity)
            depth[start:end][~(opacity > 0.0)] = splat.CULLED  # alpha 0 (and NaN) leaves every pixel as it is
        start = end
    clock.stage("project")

    tile = splat.TILE
    tiles = ((width + tile - 1) // tile) * ((height + tile - 1) // tile)
    chunks = _nchunks(n)
    counts = np.empty((chunks, tiles), np.int64)
    splat.count_tile_entries(pixel_x, pixel_y, half_width, depth, width, height, tile, chunks, counts)
    starts = np.zeros(tiles * chunks + 1, np.int64)
    np.cumsum(counts.T.ravel(), out=starts[1:])  # tile-major, chunk-minor: input order inside a tile
    offsets = starts[:-1].reshape(tiles, chunks).T.copy()  # consumed by fill_tile_entries
    tile_start = starts[::chunks].copy()
    total = int(starts[-1])
    entry_word, entry_pixel = work.array("entry_word", total, np.uint64), work.array("entry_pixel", total, np.int64)
    entry_color = work.array("entry_color", (0 if uniform.all() else total, 3), np.float32)
    entry_opacity = work.array("entry_opacity", total, np.float32) if fading.any() else None
    splat.fill_tile_entries(pixel_x, pixel_y, half_width, depth.view(np.uint32), layer_index, particle_color,
                            uniform, particle_opacity, fading, width, height, tile, chunks, offsets, entry_word,
                            entry_pixel, entry_color, entry_opacity)
    clock.stage("bin")

    entry_order = work.array("entry_order", total, np.int64)
    splat.sort_tiles(tile_start, entry_word, layer_index, ids, entry_order)
    clock.stage("sort")

    image = np.empty((height, width, 3), np.float32)
    layer_alpha = np.array([float(layer.alpha) for layer in layers] or [0.0], dtype=np.float64)
    splat.composite_tiles(tile_start, entry_order, entry_pixel, entry_color, layer_color, uniform, layer_alpha,
                          entry_opacity, fading, footprint == "radius", np.asarray(background, dtype=np.float64),
                          tile, image)
    clock.stage("splat")
    return image


# --- caches -> layers ---------------------------------------------------------------------------

def shot_frames(caches):
    """Sorted frame numbers present in any of ``caches``."""
    return sorted(set().union(*(c.frames for c in caches)))


def check_color_by(shots, color_by):
    """Refuse a ``--color-by`` name that no cache of ``shots`` has (names the manifest)."""
    attr = colormap.attribute_name(color_by)
    caches = [c for shot in shots for c in shot]
    if any(attr in c.attributes for c in caches):
        return attr
    c = caches[0]
    known = ", ".join(sorted(set(colormap.COLOR_BY) | set(c.attributes)))
    raise FoamfxError(f"{c.folder / cache_io.MANIFEST}: attributes: no {attr!r} to colour by "
                      f"(--color-by {color_by!r}; try one of {known})")


def _is_foam(c):
    return c.kind == "foam" or "foam_type" in c.attributes


@dataclass
class Particles:
    """One cache frame as the renderer needs it; ``values`` and ``opacity`` may be None."""

    positions: np.ndarray
    ids: np.ndarray
    values: np.ndarray = None
    opacity: np.ndarray = None


def read_particles(c, frame_number, value_name=None):
    """:class:`Particles` of one frame: positions, ids, the ``value_name`` scalar and the
    ``opacity`` attribute when the cache has them; shapes checked, errors name the file."""
    frame = c[frame_number]
    positions, ids = np.asarray(frame["position"]), np.asarray(frame["id"])
    n = len(ids)
    if positions.shape != (n, 3):
        raise FoamfxError(f"{frame.path}: position: shape {positions.shape}, expected ({n}, 3)")
    values = opacity = None
    if value_name is not None and colormap.attribute_name(value_name) in c.attributes:
        values = colormap.scalar_values(frame, value_name)
        if values.shape != (n,):
            raise FoamfxError(f"{frame.path}: {colormap.attribute_name(value_name)}: {len(values)} values "
                              f"for {n} particles")
    if colormap.OPACITY in c.attributes:
        opacity = np.asarray(frame[colormap.OPACITY], dtype=np.float32)
        if opacity.shape != (n,):
            raise FoamfxError(f"{frame.path}: {colormap.OPACITY}: shape {opacity.shape}, expected ({n},)")
    return Particles(positions, ids, values, opacity)


def _radius(c, options):
    return options.radius if options.radius is not None else c.manifest.get("particle_radius")


def _categorical(options):
    return options.color_by is not None and colormap.attribute_name(options.color_by) in colormap.CATEGORIES


def shot_layers(shots, frame_number, options, overlay=False):
    """Layers of ``frame_number``, one list per shot (sides of a comparison), and the colour range.

    Colours: the paper's water/foam colours; with ``options.color_by`` the
    blue-green-red map over the range shared by all shots (caches without the
    attribute keep the paper colours), or for ``type`` one colour per foam
    type (range None); with ``overlay`` the Figure 15 colours, one per shot.
    A cache's ``opacity`` multiplies the alpha of its particles. Caches that
    lack the frame contribute nothing.
    """
    loaded = []
    for shot in shots:
        loaded.append([(c, read_particles(c, frame_number, options.color_by)) for c in shot
                       if c.has_frame(frame_number)])
    categorical = _categorical(options)
    lo_hi = options.value_range
    if options.color_by and lo_hi is None and not categorical:
        lo_hi = colormap.value_range([p.values for side in loaded for _, p in side if p.values is not None])
    sides = []
    for s, side in enumerate(loaded):
        layers = []
        for c, p in side:
            if overlay:
                color = np.asarray(colormap.COMPARE_COLORS[s % 2], np.float32)
            elif p.values is not None and categorical:
                color = colormap.category_colors(colormap.attribute_name(options.color_by), p.values)
            elif p.values is not None:
                color = colormap.blue_green_red(p.values, *lo_hi)
            else:
                color = np.asarray(colormap.FOAM_COLOR if _is_foam(c) else colormap.WATER_COLOR, np.float32)
            layers.append(Layer(p.positions, p.ids, color, options.alpha, _radius(c, options), p.opacity))
        sides.append(layers)
    return sides, (None if categorical else lo_hi)


@dataclass
class ColorKey:
    """What the colours of an image mean, for the legend drawn on it.

    ``entries`` [(label, (r, g, b))] for categories (``--color-by type``), or
    ``value_range`` (lo, hi) of the blue-green-red map, with a ``title``.
    """

    title: str
    entries: list = None
    value_range: tuple = None


def color_key(shots, options, lo_hi):
    """The :class:`ColorKey` of a render with ``options.color_by`` (None for the paper colours)."""
    if not options.color_by:
        return None
    attr = colormap.attribute_name(options.color_by)
    caches = [c for shot in shots for c in shot]
    if attr in colormap.CATEGORIES:
        entries = [("water", colormap.WATER_COLOR)] if any(attr not in c.attributes for c in caches) else []
        return ColorKey(options.color_by, entries + list(colormap.CATEGORIES[attr].items()))
    spec = next(c.attributes[attr] for c in caches if attr in c.attributes)
    title = (f"|{options.color_by}|" if spec.components > 1 else options.color_by) + (
        f" [{spec.units}]" if spec.units else "")
    return ColorKey(title, value_range=lo_hi)


def shot_camera(shots, name, options, first_frame):
    """The camera for a render: from the first manifest with cameras, else the automatic one."""
    aspect = options.width / options.height
    caches = [c for shot in shots for c in shot]
    with_cameras = [c for c in caches if c.manifest.get("cameras")]
    c = with_cameras[0] if with_cameras else caches[0]
    bounds = None
    if not with_cameras and "domain" not in c.manifest:
        positions = read_particles(c, first_frame if c.has_frame(first_frame) else c.frames[0]).positions
        finite = positions[np.isfinite(positions).all(axis=1)]
        bounds = (finite.min(axis=0), finite.max(axis=0)) if len(finite) else (np.zeros(3), np.ones(3))
    return select_camera(c.manifest, name, aspect, c.folder / cache_io.MANIFEST, bounds)


def render_frame_with_key(shots, frame_number, camera, options, overlay=False):
    """(images, :class:`ColorKey` or None) for ``frame_number``: one image per side (one when ``overlay``)."""
    sides, lo_hi = shot_layers(shots, frame_number, options, overlay)
    if overlay:
        sides = [[layer for side in sides for layer in side]]
    images = [splat_layers(layers, camera, options.width, options.height, options.background,
                           options.footprint, options.timings, options.workspace) for layers in sides]
    return images, (None if overlay else color_key(shots, options, lo_hi))


def render_frame(shots, frame_number, camera, options, overlay=False):
    """One float image per side for ``frame_number`` (one image when ``overlay``)."""
    return render_frame_with_key(shots, frame_number, camera, options, overlay)[0]
