"""Check the angular velocity of a cache: nothing non-finite, and where |omega| is strongest.

    python docs/examples/check_omega.py OUT                  # OUT, OUT/water or OUT/foam
    python docs/examples/check_omega.py OUT --max-omega 200  # also fail above 200 rad/s

For every frame it prints the largest |omega| (rad/s), the particle that has
it, and where the strongest 1 % of particles sit (their centre and spread in
metres): the swirling regions that drive the foam (paper Eqs. 12-14).

Exit status: 0 all good, 1 a check failed (NaN/Inf in any float attribute,
or |omega| above --max-omega), 2 the cache could not be read.
"""

import argparse
import sys

import numpy as np

import foamfx.io.cache
from foamfx.core.errors import FoamfxError


def check_frame(frame, max_omega):
    """Print one frame's summary; return a list of failure messages."""
    failures = []
    for name in frame:
        values = np.asarray(frame[name])
        if values.dtype.kind == "f":
            bad = int((~np.isfinite(values)).sum())
            if bad:
                failures.append(f"frame {frame.frame}: {name}: {bad} NaN/Inf values")
    omega = np.asarray(frame["omega"], dtype=np.float64)
    position = np.asarray(frame["position"], dtype=np.float64)
    ok = np.isfinite(omega).all(axis=1) & np.isfinite(position).all(axis=1)
    magnitude = np.linalg.norm(omega[ok], axis=1)
    if magnitude.size == 0:
        print(f"{frame.frame:>6}  (no particles with finite omega)")
        return failures
    strongest = int(np.argmax(magnitude))
    top = magnitude >= np.percentile(magnitude, 99)
    centre = position[ok][top].mean(axis=0)
    spread = position[ok][top].std(axis=0)
    ids = np.asarray(frame["id"])[ok]
    print(f"{frame.frame:>6}  {magnitude.max():>10.4g}  {ids[strongest]:>14}  "
          f"{np.array2string(position[ok][strongest], precision=3):>24}  "
          f"{np.array2string(centre, precision=3):>24}  {np.array2string(spread, precision=3)}")
    if max_omega is not None and magnitude.max() > max_omega:
        failures.append(f"frame {frame.frame}: max |omega| {magnitude.max():.4g} rad/s > {max_omega}")
    return failures


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cache", help="OUT, OUT/water or OUT/foam")
    parser.add_argument("--max-omega", type=float, help="fail if any |omega| exceeds this (rad/s)")
    args = parser.parse_args(argv)
    try:
        cache = foamfx.io.cache.open(args.cache)
        frames = cache.frames
        print(f"{cache.folder}: {len(frames)} frames")
        print(f"{'frame':>6}  {'max|omega|':>10}  {'id':>14}  {'at (m)':>24}  {'top 1% centre':>24}  spread")
        failures = []
        for f in frames:
            failures += check_frame(cache[f], args.max_omega)
    except FoamfxError as e:
        print(f"check_omega: {e}", file=sys.stderr)
        return 2
    for message in failures:
        print(f"FAIL {message}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
