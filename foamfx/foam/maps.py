"""``--maps``: the birth maps of every frame as colour-mapped PNG and as .npy.

``OUT/foam/maps/<MAP>/frame_NNNNNN.png`` and ``.npy`` for MAP in::

    Z        depth map (Eq. 4) as distance in front of the camera, m (near = red, far = blue)
    D        acceleration map (Eq. 4), m/s^2, 0 .. 2 gamma (gamma in the middle, green)
    F        mean curvature of the flowed depth (Eq. 9), 1/m, -2 beta .. 2 beta
    C        the acceleration region of Eq. (6) (white), water outside it grey
    C_star   the wave region of Eq. (10) (white), the rest of C grey

like the paper's Figures 1 and 4: an artist sees why foam appears where it
does. PNG rows are flipped so the picture is upright as the camera sees it;
the .npy arrays are the maps as computed (float64, or bool for the regions),
row 0 at the *bottom*; background is NaN in Z, D and F, black in the PNGs.
Colours are the renderer's blue -> green -> red map.
"""

from pathlib import Path

import numpy as np

from foamfx.io.atomic import atomic_open
from foamfx.render.colormap import blue_green_red
from foamfx.render.output import to_uint8, write_png

NAMES = ("Z", "D", "F", "C", "C_star")
FOLDER = "maps"


def _colour(values, water, lo, hi):
    rgb = blue_green_red(values.reshape(-1), lo, hi).reshape(values.shape + (3,))
    rgb[~water] = 0.0
    return rgb


def _region(inside, water):
    rgb = np.zeros(inside.shape + (3,), np.float32)
    rgb[water] = 0.3
    rgb[inside] = 1.0
    return rgb


def map_images(maps):
    """{name: (array for .npy, (ny, nx, 3) float image, upright)} of a :class:`BirthMaps`."""
    water = maps.water
    gamma, beta = maps.gamma, maps.beta
    dist = np.where(water, maps.distance, np.nan)
    finite = dist[water]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    out = {
        "Z": (dist, _colour(-np.nan_to_num(dist), water, -hi, -lo)),
        "D": (np.where(water, maps.D, np.nan), _colour(maps.D, water, 0.0, 2.0 * max(gamma, 1e-9))),
        "F": (np.where(water, maps.F, np.nan), _colour(maps.F, water, -2.0 * abs(beta) - 1e-9,
                                                      2.0 * abs(beta) + 1e-9)),
        "C": (maps.C, _region(maps.C, water)),
        "C_star": (maps.C_star, _region(maps.C_star, maps.C)),
    }
    return {k: (a, img[::-1]) for k, (a, img) in out.items()}


def write_maps(folder, frame, maps):
    """Write every map of ``frame`` under ``folder/maps``; returns the paths written."""
    folder = Path(folder) / FOLDER
    paths = []
    for name, (array, image) in map_images(maps).items():
        stem = folder / name / f"frame_{int(frame):06d}"
        stem.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(stem.with_suffix(".npy")) as f:
            np.save(f, array)
        paths += [stem.with_suffix(".npy"), write_png(stem.with_suffix(".png"), to_uint8(image))]
    return paths
