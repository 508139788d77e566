"""Colours: the paper's particle colours and the blue -> green -> red attribute map.

``--color-by`` maps a per-particle scalar through the map of the paper's
Figure 14: the low end of the range is blue (0, 0, 1), the middle green
(0, 1, 0), the high end red (1, 0, 0), linear in between. Vector attributes
are mapped by their magnitude. ``--color-by type`` is categorical instead:
one fixed colour per foam type (:data:`TYPE_COLORS`).
"""

import numpy as np

from foamfx.io.cache import FOAM_TYPES
from foamfx.core.errors import FoamfxError

#: Paper §4 colours (used as given, see docs/rendering.md) and alpha c_a.
WATER_COLOR = (0.8, 0.5, 0.3)
FOAM_COLOR = (1.0, 1.0, 1.0)
ALPHA = 0.07
#: Figure 15 comparison colours: the cache given first white, --compare red.
COMPARE_COLORS = ((1.0, 1.0, 1.0), (1.0, 0.0, 0.0))

#: The per-particle attribute multiplied into c_a (foam fading in after birth and out before death).
OPACITY = "opacity"

#: ``--color-by type``: one colour per foam type (cache.FOAM_TYPES), from the
#: Okabe-Ito palette, which stays distinct for colour-blind viewers and
#: differs from the orange water and white foam of the paper colours.
TYPE_COLORS = {
    "spray": (0.35, 0.70, 0.90),     # sky blue: airborne droplets
    "surface": (0.95, 0.90, 0.25),   # yellow: foam riding the surface
    "fast_surface": (0.80, 0.40, 0.70),  # reddish purple: surface foam on fast water
    "bubble": (0.0, 0.60, 0.50),     # bluish green: under the surface
}
#: A foam_type value that FOAM_TYPES does not name.
OTHER_COLOR = (0.5, 0.5, 0.5)
#: Attributes coloured by category rather than by the map: name -> {label: colour}, in value order.
CATEGORIES = {"foam_type": {name: TYPE_COLORS.get(name, OTHER_COLOR)
                            for name in sorted(FOAM_TYPES, key=FOAM_TYPES.get)}}

#: --color-by names -> cache attribute (vectors are shown by magnitude).
COLOR_BY = {
    "omega": "omega",
    "angular_momentum": "angular_momentum",
    "lifespan": "lifespan",
    "age": "age",
    "speed": "velocity",
    "type": "foam_type",
    "acceleration": "acceleration",
}

def attribute_name(name):
    """The cache attribute behind a ``--color-by`` name (any cache attribute also works)."""
    return COLOR_BY.get(name, name)


def scalar_values(frame, name):
    """Per-particle float64 scalar of ``name`` in ``frame``: the value, or the magnitude of a vector.

    ``name`` is a ``--color-by`` name or a cache attribute; a wrong shape names the file.
    """
    attr = attribute_name(name)
    values = np.asarray(frame[attr])
    if values.ndim == 1:
        return values.astype(np.float64)
    if values.ndim == 2:
        v = values.astype(np.float64)
        return np.sqrt(np.einsum("ij,ij->i", v, v))
    raise FoamfxError(f"{frame.path}: {attr}: unexpected shape {values.shape}")


def value_range(arrays):
    """(lo, hi) over the finite values of all ``arrays``; (0, 0) when there are none."""
    lo, hi = np.inf, -np.inf
    for a in arrays:
        finite = a[np.isfinite(a)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    return (0.0, 0.0) if lo > hi else (lo, hi)


def blue_green_red(values, lo, hi):
    """(n, 3) float32 colours: ``lo`` -> blue, midpoint -> green, ``hi`` -> red.

    Linear in between (blue..green on the lower half, green..red on the upper);
    values outside [lo, hi] are clamped; a zero-width range and non-finite
    values map to blue.
    """
    values = np.asarray(values, dtype=np.float64)
    t = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
    t[~np.isfinite(t)] = 0.0
    np.clip(t, 0.0, 1.0, out=t)
    colors = np.empty((t.shape[0], 3), np.float32)
    red = np.clip(2.0 * t - 1.0, 0.0, 1.0)
    blue = np.clip(1.0 - 2.0 * t, 0.0, 1.0)
    colors[:, 0], colors[:, 1], colors[:, 2] = red, 1.0 - red - blue, blue
    return colors


def category_colors(attr, values):
    """(n, 3) float32 colours of a categorical attribute: category v gets the v-th colour of
    ``CATEGORIES[attr]``; values it does not name get OTHER_COLOR."""
    table = np.array(list(CATEGORIES[attr].values()) + [OTHER_COLOR], np.float32)
    v = np.asarray(values, dtype=np.float64)
    index = np.full(v.shape, len(table) - 1, dtype=np.int64)
    known = np.isfinite(v) & (v >= 0) & (v < len(table) - 1) & (v == np.round(v))
    index[known] = v[known].astype(np.int64)
    return table[index]


def parse_range(text):
    """``"LO:HI"`` -> (lo, hi) floats, lo < hi."""
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise FoamfxError(f"--range: {text!r} is not LO:HI") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise FoamfxError(f"--range: {text!r}: need finite LO < HI")
    return lo, hi


def parse_color(text, option="--background"):
    """``"R,G,B"`` floats in 0..1 -> tuple."""
    try:
        rgb = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise FoamfxError(f"{option}: {text!r} is not R,G,B") from None
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise FoamfxError(f"{option}: {text!r}: need three numbers in 0..1")
    return rgb
