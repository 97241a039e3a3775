"""The energy KPI's time on whole runs: start-stop against always on, interleaved in one process (one core).

For each cycle, one closed loop of ``ddp_shev`` and one of ``ddp_shev_start_stop`` (energy set, (0.5, 0.5, 0),
SOC 0.6 -> 0.6); then ``energy_kpi`` of each, alternately, ``ROUNDS`` times. Prints the medians and their ratio
(the issue's target: start-stop at most 2x always on with zero minimum times).
"""

from __future__ import annotations

import os
import statistics
import sys
import time

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.energy_value import energy_kpi
from pareto_shev.simulation.evaluation import run

ROUNDS = 5


def case_of(powertrain: str, cycle: str):
    base = default_scenario()
    controller = base.controller.__class__(**{**base.controller.__dict__, "objectives": "energy", "soc_ref": 0.6})
    sc = base.replace(
        powertrain=powertrain, soc_initial=0.6, cycle=cycle, weights=Weights(0.5, 0.5, 0.0), controller=controller
    )
    return resolve_case(sc)


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cycles = sys.argv[1:] or ["udds", "wltc3b"]
    for cycle in cycles:
        runs = {}
        for pt in ("ddp_shev", "ddp_shev_start_stop"):
            case = case_of(pt, cycle)
            runs[pt] = (case, run(case, energy_kpi=False).trajectory)
            energy_kpi(*runs[pt])  # compile and warm up
        times: dict[str, list[float]] = {pt: [] for pt in runs}
        for _ in range(ROUNDS):
            for pt, (case, traj) in runs.items():
                t0 = time.perf_counter()
                energy_kpi(case, traj)
                times[pt].append(time.perf_counter() - t0)
        on, ss = (statistics.median(times[pt]) for pt in ("ddp_shev", "ddp_shev_start_stop"))
        print(f"{cycle}: energy KPI median always on {on:.3f} s, start-stop {ss:.3f} s, ratio {ss / on:.2f}")


if __name__ == "__main__":
    main()
