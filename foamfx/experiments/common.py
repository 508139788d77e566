"""Shared pieces of the paper's validation experiments (§5.1)."""

import json
from pathlib import Path

import numpy as np

from foamfx.io.atomic import atomic_path, write_text
from foamfx.scene.model import LoadedScene, Scene


def scene_from_dict(data, name):
    """A validated in-memory scene (the experiments are defined in code, not files)."""
    return LoadedScene(Scene.model_validate(data), Path(f"<validate {name}>"), None, data)


def orbital_angular_momentum(x, v, mass):
    """z-component of sum m (x - x_cm) x v (kg m^2/s) about the centre of mass."""
    r = x - x.mean(axis=0)
    return float(mass * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]).sum())


def affine_angular_momentum(x, C, origin, dx, mass):
    """z-component of APIC's sub-cell angular momentum (kg m^2/s) of equal-mass particles.

    An APIC particle carries the affine field v_p + C (x - x_p); P2G puts
    sum m (x_p x v_p) plus, per velocity component a, m (D_a c_a) x e_a on the
    grid, with D_a the second moment of component a's trilinear stencil about
    x_p, diag(f (1 - f)) dx^2 (f the particle's fraction in that staggered
    grid; Jiang et al. 2015, Eq. 23 with B = C D). In the xy plane that is
    m (D_v,xx C[1, 0] - D_u,yy C[0, 1]). x : (n, 3) m; C : (n, 3, 3) 1/s;
    origin : (3,) m; dx : m. Zero for a solver that keeps no C.
    """
    gx = (x[:, 0] - origin[0]) / dx - 0.5  # v is cell-centred in x
    gy = (x[:, 1] - origin[1]) / dx - 0.5  # u is cell-centred in y
    fx = gx - np.floor(gx)
    fy = gy - np.floor(gy)
    d_v_xx = fx * (1.0 - fx) * dx * dx
    d_u_yy = fy * (1.0 - fy) * dx * dx
    return float(mass * (d_v_xx * C[:, 1, 0] - d_u_yy * C[:, 0, 1]).sum())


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
