"""Follow particles by id from one frame to another and report how their velocity changed.

    python docs/examples/compare_frames.py OUT                 # first and last frame
    python docs/examples/compare_frames.py OUT 10 11 --max-dv 20

Ids are persistent (foamfx.io.cache), so the same id in two frames is the same
particle. Prints how many particles survived, were born or removed, and the
distribution of |v(B) - v(A)| (m/s), with the particle that changed most.

Exit status: 0 all good, 1 a check failed (no particle in common, a
non-finite velocity, or a change above --max-dv), 2 the cache could not be read.
"""

import argparse
import sys

import numpy as np

import foamfx.io.cache
from foamfx.core.errors import FoamfxError


def match_ids(ids_a, ids_b):
    """Indices (ia, ib) with ids_a[ia] == ids_b[ib], for ids unique within each frame."""
    _, ia, ib = np.intersect1d(ids_a, ids_b, assume_unique=True, return_indices=True)
    return ia, ib


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cache", help="OUT, OUT/water or OUT/foam")
    parser.add_argument("frame_a", nargs="?", type=int, help="first frame (default: the first)")
    parser.add_argument("frame_b", nargs="?", type=int, help="second frame (default: the last)")
    parser.add_argument("--max-dv", type=float, help="fail if any |dv| exceeds this (m/s)")
    args = parser.parse_args(argv)
    try:
        cache = foamfx.io.cache.open(args.cache)
        frames = cache.frames
        if not frames:
            raise FoamfxError(f"{cache.folder}: no frames")
        a = cache[args.frame_a if args.frame_a is not None else frames[0]]
        b = cache[args.frame_b if args.frame_b is not None else frames[-1]]
        ids_a, ids_b = np.asarray(a["id"]), np.asarray(b["id"])
        v_a, v_b = np.asarray(a["velocity"], np.float64), np.asarray(b["velocity"], np.float64)
    except FoamfxError as e:
        print(f"compare_frames: {e}", file=sys.stderr)
        return 2
    ia, ib = match_ids(ids_a, ids_b)
    print(f"{cache.folder}: frame {a.frame} ({len(ids_a)} particles) -> frame {b.frame} ({len(ids_b)})")
    print(f"  tracked {len(ia)}, born {len(ids_b) - len(ib)}, removed {len(ids_a) - len(ia)}")
    failures = []
    if len(ia) == 0:
        failures.append("no particle id is in both frames")
    else:
        dv = np.linalg.norm(v_b[ib] - v_a[ia], axis=1)
        finite = np.isfinite(dv)
        if not finite.all():
            failures.append(f"{int((~finite).sum())} tracked particles have a non-finite velocity")
        if finite.any():
            good = dv[finite]
            worst = int(np.flatnonzero(finite)[np.argmax(good)])
            p50, p95, p99 = np.percentile(good, [50, 95, 99])
            print(f"  |dv| m/s: mean {good.mean():.4g}, median {p50:.4g}, p95 {p95:.4g}, p99 {p99:.4g}, "
                  f"max {good.max():.4g} (id {ids_a[ia[worst]]})")
            speed_a = np.linalg.norm(v_a[ia][finite], axis=1).mean()
            speed_b = np.linalg.norm(v_b[ib][finite], axis=1).mean()
            print(f"  mean speed of tracked particles: {speed_a:.4g} -> {speed_b:.4g} m/s")
            if args.max_dv is not None and good.max() > args.max_dv:
                failures.append(f"max |dv| {good.max():.4g} m/s > {args.max_dv}")
    for message in failures:
        print(f"FAIL {message}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
