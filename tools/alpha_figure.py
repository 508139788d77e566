"""Eq. (15)'s alpha against what it does: the saturation figure of docs/foam_motion.md.

Runs the Fig. 9 experiment (foamfx/experiments/fig9.py: foam clumps on a 2D wave
whose water particles spin at random) for a range of alpha and measures, over
the second half of the run:

- alignment: sum omega_pf . omega / sqrt(sum |omega_pf|^2 sum |omega|^2) over
  the foam, how much the foam's own rotation follows the water's;
- rotational energy: sum 1/2 I_f |omega_pf|^2 (J);
- spread: rms distance of the foam from the wave line (m), the look;
- applied: the transfer fraction f = alpha lambda / (1 + alpha lambda) with
  lambda = 2/3 (``foam.motion.transfer_fraction``), the share of the way from
  the base velocity to the fully co-moving one that Eq. (15), solved
  implicitly, goes for an isotropic neighbourhood.

    .venv/bin/python tools/alpha_figure.py --out docs/images/alpha_saturation.png

writes the PNG and a JSON of the numbers next to it.
"""

import argparse
import json
from pathlib import Path

import numpy as np

ALPHAS = [0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0]


def alignment(foam, water):
    """Normalised inner product of omega_pf with the water's omega at the foam (omega)."""
    a, b = foam.omega_pf, foam.omega
    denom = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / denom) if denom > 0 else 0.0


def measure(alpha, frames):
    from foamfx.foam import motion
    from foamfx.experiments import fig9

    rng = np.random.default_rng(fig9.SEED)
    x0 = np.arange(fig9.WATER) * fig9.SPACING
    omega_z = rng.uniform(-fig9.OMEGA_MAX, fig9.OMEGA_MAX, fig9.WATER)
    foam = fig9.initial_foam(x0, rng)
    ctx = fig9.context(alpha)
    water = fig9.wave_frame(1, 0.0, x0, omega_z)
    motion.advance(foam, water, water, ctx)
    rows = []
    for f in range(1, frames + 1):
        nxt = fig9.wave_frame(f + 1, f / fig9.FPS, x0, omega_z)
        motion.advance(foam, water, nxt, ctx)
        water = nxt
        m = fig9.measure(foam, water, ctx)
        m["alignment"] = alignment(foam, water)
        rows.append(m)
    half = rows[len(rows) // 2:]
    return {k: float(np.mean([r[k] for r in half])) for k in ("alignment", "rotational_energy_J", "spread_m")}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images/alpha_saturation.png"))
    parser.add_argument("--frames", type=int, default=30)
    args = parser.parse_args(argv)
    from foamfx.scene.foam import transfer_fraction_of

    rows = []
    for alpha in ALPHAS:
        row = {"alpha": alpha, "transfer_fraction": transfer_fraction_of(alpha), **measure(alpha, args.frames)}
        rows.append(row)
        print(row, flush=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, xkey, xlabel in ((axes[0], "alpha", "alpha (Eq. 15), log scale (0 drawn at 0.03)"),
                             (axes[1], "transfer_fraction", "foam.motion.transfer_fraction f")):
        x = np.array([max(r[xkey], 0.03) if xkey == "alpha" else r[xkey] for r in rows])
        e = np.array([r["rotational_energy_J"] for r in rows])
        ax.plot(x, [r["alignment"] for r in rows], "o-", color="#0072B2", label="alignment of omega_pf with omega")
        ax.plot(x, [r["spread_m"] / max(rr["spread_m"] for rr in rows) for r in rows], "s-", color="#D55E00",
                label="spread from the wave line / max")
        ax.plot(x, e / e.max(), "^-", color="#009E73", label="rotational energy / max")
        if xkey == "alpha":
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="center left")
    axes[0].set_title("saturates past alpha ~ 3")
    axes[1].set_title("f = alpha (2/3) / (1 + alpha (2/3)): spread over its range")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
