"""Images out: 8-bit conversion, PNG frames, MP4, contact sheet, side-by-side labels.

Every file is written atomically (:mod:`foamfx.io.atomic`): a killed render
leaves complete files or none.
"""

import math

import numpy as np

from foamfx.io.atomic import atomic_path
from foamfx.core.errors import FoamfxError


def to_uint8(image, srgb=False):
    """(h, w, 3) float image in 0..1 -> uint8.

    By default the values are written unchanged (``round(255 v)``): the paper's
    colours are display values, so water (0.8, 0.5, 0.3) is stored as
    (204, 128, 77). With ``srgb`` the image is treated as linear light and
    encoded with the sRGB transfer curve first.
    """
    v = np.array(image, dtype=np.float32)
    np.nan_to_num(v, copy=False)
    np.clip(v, 0.0, 1.0, out=v)
    if srgb:
        v = np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1.0 / 2.4) - 0.055).astype(np.float32)
    v *= 255.0
    v += 0.5
    return v.astype(np.uint8)  # truncation of v + 0.5 >= 0: rounds to nearest


def write_png(path, pixels, text=None):
    """Write a uint8 (h, w, 3) array as PNG, atomically; ``text`` {key: value} goes in tEXt chunks."""
    from PIL import Image, PngImagePlugin

    info = None
    if text:
        info = PngImagePlugin.PngInfo()
        for key, value in text.items():
            info.add_text(key, str(value))
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(pixels), "RGB").save(tmp, format="PNG", pnginfo=info)
    return path


def png_text(path):
    """The tEXt chunks of a PNG ({} when it is missing or unreadable)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            return dict(getattr(img, "text", {}) or {})
    except (OSError, UnidentifiedImageError, ValueError):
        return {}


def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


def draw_label(pixels, text, size=None):
    """Return a copy of uint8 ``pixels`` with ``text`` on a dark box at the top left."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(np.ascontiguousarray(pixels), "RGB")
    draw = ImageDraw.Draw(img)
    font = _font(size or max(10, img.height // 24))
    left, top, right, bottom = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((left - 4, top - 3, right + 4, bottom + 3), fill=(0, 0, 0))
    draw.text((6, 4), text, fill=(255, 255, 255), font=font)
    return np.asarray(img)


def _rgb8(color):
    return tuple(int(round(255 * min(max(float(c), 0.0), 1.0))) for c in color)


def _map_color(t):
    """The blue -> green -> red map (colormap.blue_green_red) at t in [0, 1], as 8-bit RGB."""
    return _rgb8((max(2 * t - 1, 0.0), 1.0 - abs(2 * t - 1), max(1 - 2 * t, 0.0)))


def draw_key(pixels, key, size=None):
    """Return a copy of uint8 ``pixels`` with the colour key drawn at the bottom left.

    ``key`` is a :class:`foamfx.render.render.ColorKey`: under its title, a
    swatch and a label per category, or the blue-green-red bar with the
    range's ends. Left out when it would cover more than half the image
    (thumbnail-sized renders).
    """
    from PIL import Image, ImageDraw

    img = Image.fromarray(np.ascontiguousarray(pixels), "RGB")
    draw = ImageDraw.Draw(img)
    size = size or max(10, img.height // 40)
    font = _font(size)
    line = size + 4
    texts = [key.title] + ([label for label, _ in key.entries] if key.entries is not None else [])
    width = max(draw.textlength(t, font=font) for t in texts) + (size + 4 if key.entries is not None else 0)
    if key.entries is not None:
        height = line * len(texts)
    else:
        lo, hi = key.value_range
        ends = (f"{lo:.3g}", f"{hi:.3g}")
        bar = int(max(8 * size, sum(draw.textlength(t, font=font) for t in ends) + size))
        width = max(width, bar)
        height = 3 * line
    if width + 16 > img.width / 2 or height + 16 > img.height / 2:
        return np.asarray(pixels)
    white = (255, 255, 255)
    x, y = 8, img.height - 8 - height
    draw.rectangle((x - 4, y - 4, x + width + 4, y + height + 4), fill=(0, 0, 0))
    draw.text((x, y), key.title, fill=white, font=font)
    y += line
    if key.entries is not None:
        for label, color in key.entries:
            draw.rectangle((x, y + 1, x + size - 2, y + size - 1), fill=_rgb8(color))
            draw.text((x + size + 4, y), label, fill=white, font=font)
            y += line
    else:
        for i in range(bar):
            draw.line((x + i, y + 1, x + i, y + size - 1), fill=_map_color(i / max(bar - 1, 1)))
        y += line
        draw.text((x, y), ends[0], fill=white, font=font)
        draw.text((x + bar - draw.textlength(ends[1], font=font), y), ends[1], fill=white, font=font)
    return np.asarray(img)


def side_by_side(images, labels):
    """Concatenate uint8 images left to right, each with its label; a 2-pixel grey divider between."""
    parts = []
    for i, (img, label) in enumerate(zip(images, labels)):
        if i:
            parts.append(np.full((img.shape[0], 2, 3), 128, np.uint8))
        parts.append(draw_label(img, label))
    return np.concatenate(parts, axis=1)


def thumbnail(pixels, width):
    """Downscale uint8 ``pixels`` to ``width`` pixels wide (aspect kept)."""
    from PIL import Image

    img = Image.fromarray(np.ascontiguousarray(pixels), "RGB")
    height = max(1, round(img.height * width / img.width))
    return np.asarray(img.resize((width, height), Image.Resampling.LANCZOS))


def sheet_frames(frames, limit):
    """At most ``limit`` frames spread evenly over ``frames`` (first and last included)."""
    if len(frames) <= limit:
        return list(frames)
    picks = np.unique(np.round(np.linspace(0, len(frames) - 1, limit)).astype(int))
    return [frames[i] for i in picks]


def contact_sheet(thumbs, frame_numbers, columns=6, gap=4):
    """A grid of equally sized uint8 thumbnails, each labelled with its frame number."""
    if not thumbs:
        raise ValueError("contact sheet needs at least one frame")
    h, w = thumbs[0].shape[:2]
    columns = min(columns, len(thumbs))
    rows = math.ceil(len(thumbs) / columns)
    sheet = np.full((rows * (h + gap) + gap, columns * (w + gap) + gap, 3), 24, np.uint8)
    for i, (thumb, frame) in enumerate(zip(thumbs, frame_numbers)):
        r, c = divmod(i, columns)
        y, x = gap + r * (h + gap), gap + c * (w + gap)
        sheet[y:y + h, x:x + w] = draw_label(thumb, f"{frame}", size=max(10, h // 10))
    return sheet


class VideoWriter:
    """MP4 (H.264, yuv420p) written frame by frame through imageio-ffmpeg, renamed into place on close.

    Frames with an odd width or height are padded by one edge pixel (yuv420p
    needs even sizes).
    """

    def __init__(self, path, fps):
        self.path = path
        self.fps = float(fps)
        self._ctx = None
        self._writer = None
        self.frames = 0

    def __enter__(self):
        import imageio.v2 as imageio

        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        try:
            self._writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=self.fps, codec="libx264",
                                              pixelformat="yuv420p", macro_block_size=1, quality=8,
                                              ffmpeg_log_level="error")
        except Exception as e:  # noqa: BLE001 - a missing ffmpeg binary is bad input, not a bug
            self._ctx.__exit__(type(e), e, e.__traceback__)
            raise FoamfxError(f"{self.path}: cannot start the MP4 writer ({e}); use --no-video") from None
        return self

    def append(self, pixels):
        h, w = pixels.shape[:2]
        pixels = np.pad(pixels, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        self._writer.append_data(np.ascontiguousarray(pixels))
        self.frames += 1

    def __exit__(self, kind, value, tb):
        self._writer.close()
        return self._ctx.__exit__(kind, value, tb)
