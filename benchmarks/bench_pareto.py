"""Non-dominated filter and 2-D hypervolume on 10^5 and 10^6 random points, one core.

Prints medians over repeats and the ratio 10^6 / 10^5 (n log n predicts about 11.5).
"""

from __future__ import annotations

import os
import time

import numpy as np

from pareto_shev.analysis.pareto import hypervolume, is_nondominated


def median_time(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    rng = np.random.default_rng(0)
    results = {}
    for n in (10**5, 10**6):
        uniform = rng.random((n, 2))
        # points near a front, so that the front is large (the hard case for the sweep)
        t = rng.random(n)
        near_front = np.column_stack([t, 1 - t]) + 0.01 * rng.random((n, 2))
        for label, pts in (("uniform", uniform), ("near-front", near_front)):
            nd = median_time(lambda pts=pts: is_nondominated(pts))
            hv = median_time(lambda pts=pts: hypervolume(pts, np.array([1.1, 1.1])))
            results[(n, label)] = (nd, hv)
            print(f"n = {n:>8}  {label:<10}  is_nondominated median {nd:.3f} s   hypervolume median {hv:.3f} s")
    for label in ("uniform", "near-front"):
        a, b = results[(10**5, label)], results[(10**6, label)]
        print(f"ratio 10^6/10^5 ({label}): filter {b[0] / a[0]:.1f}x, hypervolume {b[1] / a[1]:.1f}x")


if __name__ == "__main__":
    main()
