"""Our convexified controller against warm-started IPOPT on the same exact horizon problems.

For states along a UDDS closed loop (and every launch), compares the controller's step time
(all its SQP solves) with one IPOPT solve of the ORIGINAL problem warm-started from our plan,
and the relative cost gap of our applied move (IPOPT from four starts, pinned first move).
Target: ours at least 4x faster, gap under 1e-3.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.model.cycles import load_cycle
from pareto_shev.studies.nlp_check import check_times, gap_study, warm_ipopt_times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--until", type=int, default=600)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    sc = default_scenario().replace(cycle=args.cycle)
    times = check_times(load_cycle(args.cycle).speed_mps, args.count, args.until)
    rows = warm_ipopt_times(sc, times)
    ours = np.array([r[1] for r in rows])
    ipopt = np.array([r[2] for r in rows])
    print(f"{len(rows)} states along {args.cycle} (first {args.until} s, launches included)")
    print(
        f"  ours (whole step, SQP):   median {1e3 * np.median(ours):.3f} ms, p95 {1e3 * np.percentile(ours, 95):.3f} ms"
    )
    print(
        f"  IPOPT, warm from our plan: median {1e3 * np.median(ipopt):.3f} ms, "
        f"p95 {1e3 * np.percentile(ipopt, 95):.3f} ms"
    )
    print(f"  ratio IPOPT / ours (medians): {np.median(ipopt) / np.median(ours):.1f}x")
    gaps = [g.relative_gap for g in gap_study(sc, times)]
    print(f"  relative cost gap of the applied move: median {np.median(gaps):.2e}, max {np.max(gaps):.2e}")


if __name__ == "__main__":
    main()
