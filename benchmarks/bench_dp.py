"""DP time on the whole of UDDS (one core) and convergence of the optimal fuel with the grid.

The speed trace is the one the default MOMPC run drove (the cycle itself asks more power than
the powertrain has at t = 193 s). Target: under 10 s at a grid where fuel has converged to 0.5 %.
"""

from __future__ import annotations

import os
import time

from pareto_shev.baselines.dp import solve_dp
from pareto_shev.baselines.drive import trace_from_trajectory
from pareto_shev.baselines.rules import Ecms
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp.soc_dp import DpSettings
from pareto_shev.simulation.evaluation import run as run_loop


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    sc = default_scenario()
    trace = trace_from_trajectory(sc, run_loop(sc).trajectory)
    ecms = Ecms().run(sc, trace).summary
    print(f"ECMS (charge-sustaining): fuel {ecms['fuel_g']:.2f} g, SOC-corrected {ecms['fuel_corrected_g']:.2f} g")
    previous = None
    for soc_points in (201, 401, 801, 1201, 1601):
        t0 = time.perf_counter()
        res = solve_dp(sc, trace, DpSettings(soc_points=soc_points, soc_final_tolerance=0.0005))
        elapsed = time.perf_counter() - t0
        fuel = res.summary["fuel_corrected_g"]
        change = "" if previous is None else f", change {100 * (fuel - previous) / previous:+.2f} %"
        print(
            f"DP {soc_points:5d} SOC points x 61 engine points: {elapsed:5.2f} s (backward pass "
            f"{res.solve_time_s:.2f} s), SOC-corrected fuel {fuel:.2f} g{change}"
        )
        previous = fuel


if __name__ == "__main__":
    main()
