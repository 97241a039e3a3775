"""Per-step cost of a weight schedule vs fixed weights (whole UDDS, one core, same run).

The schedule changes the weights every step, so the quadratic term of the solver data is
rebuilt and updated every step; target: within 1.3x of the fixed-weight case.
"""

from __future__ import annotations

import os
import time

import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.simulation.evaluation import run as run_loop


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    sc = default_scenario()
    ctrl = MompcController(sc)
    schedule = LogisticSchedule(steepness=2.0, midpoint=0.5, alpha1_low=0.2, alpha1_high=0.9, fuel_share=0.5)
    fixed_t, sched_t, changes = [], [], 0
    for _ in range(5):
        t0 = time.perf_counter()
        run_loop(sc, controller=ctrl)
        fixed_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = run_loop(sc, controller=ctrl, policy=schedule)
        sched_t.append(time.perf_counter() - t0)
        changes = int((res.trajectory.alpha1.diff().abs() > 0).sum())
    steps = len(res.trajectory) - 1
    f, s = np.median(fixed_t), np.median(sched_t)
    print(
        f"whole UDDS ({steps} steps), median of 5: fixed weights {f:.3f} s ({1e3 * f / steps:.3f} ms/step), "
        f"schedule {s:.3f} s ({1e3 * s / steps:.3f} ms/step; weights changed on {changes} steps)"
    )
    print(f"ratio schedule / fixed: {s / f:.2f}x (target <= 1.3x)")


if __name__ == "__main__":
    main()
