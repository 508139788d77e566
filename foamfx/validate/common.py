"""Shared pieces of the paper's validation experiments (§5.1)."""

import json
from pathlib import Path

import numpy as np

from foamfx.atomic import atomic_path, write_text
from foamfx.scene import LoadedScene, Scene


def scene_from_dict(data, name):
    """A validated in-memory scene (the experiments are defined in code, not files)."""
    return LoadedScene(Scene.model_validate(data), Path(f"<validate {name}>"), None, data)


def orbital_angular_momentum(x, v, mass):
    """z-component of sum m (x - x_cm) x v (kg m^2/s) about the centre of mass."""
    r = x - x.mean(axis=0)
    return float(mass * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]).sum())


def kinetic_energy(v, mass):
    """sum 1/2 m |v|^2 (J) of equal-mass particles."""
    return float(0.5 * mass * np.einsum("ij,ij->", v, v))


def boundary_gap(x, lower, upper):
    """Smallest distance (m) from any point of ``x`` (n, d) to the faces of the box [lower, upper]."""
    if x.shape[0] == 0:
        return float("inf")
    return float(min((x - np.asarray(lower)).min(), (np.asarray(upper) - x).min()))


def write_results(out, name, metrics, figure):
    """``out/NAME.json`` and ``out/NAME.png``, both atomic; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / f"{name}.json"
    write_text(json_path, json.dumps(metrics, indent=2) + "\n")
    png_path = out / f"{name}.png"
    with atomic_path(png_path) as tmp:
        figure.savefig(tmp, dpi=110, format="png")
    return json_path, png_path


def new_figure(ncols=1, width=6.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, 4.2), squeeze=False)
    return fig, axes[0]


def percentiles(values, qs=(50, 90, 99)):
    if values.size == 0:
        return {f"p{q}": 0.0 for q in qs}
    return {f"p{q}": float(np.percentile(values, q)) for q in qs}
