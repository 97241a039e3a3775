"""Closed-loop speed per step on an engine that may stop, against the always-on powertrain, interleaved (one core).

Whole cycles, energy set (0.5, 0.5, 0), SOC 0.6 -> 0.6: ``ddp_shev`` (always on), ``ddp_shev_start_stop`` with
the horizon MIQP (``controller.engine_onoff = "miqp"``, the energy set's default) and with the DP's plan
("dp-plan"). Each configuration's controller is built and its planner's DP done before the rounds (once a run, as
in a sweep); then ``ROUNDS`` closed loops of each, alternately. Per step is the wall time between the closed
loop's step callbacks (controller, plant and bookkeeping). Prints each configuration's median over the rounds of
its per-step median and 95th percentile, the ratios to ``ddp_shev`` (the issue's targets: at most 3.5x, moonshot
1.7x) and p95 / median (at most 3x), and the MIQP's branch-and-bound nodes. Usage::

    python benchmarks/bench_start_stop.py [udds wltc3b]
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import sys
import time

import figures  # benchmarks/figures.py (the script's folder is on the path)
import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.engine.engine_miqp import MiqpEnginePlanner
from pareto_shev.control.mompc import MompcController
from pareto_shev.model.cycles import load_cycle
from pareto_shev.simulation.energy_value import priced_case
from pareto_shev.simulation.evaluation import run

ROUNDS = 5
CONFIGS = (
    ("ddp_shev", "ddp_shev", "auto"),
    ("start-stop miqp", "ddp_shev_start_stop", "miqp"),
    ("start-stop dp-plan", "ddp_shev_start_stop", "dp-plan"),
)


def case_of(powertrain: str, onoff: str, cycle: str):
    base = default_scenario()
    controller = dataclasses.replace(base.controller, objectives="energy", soc_ref=0.6, engine_onoff=onoff)
    return priced_case(
        base.replace(
            powertrain=powertrain, soc_initial=0.6, cycle=cycle, weights=Weights(0.5, 0.5, 0.0), controller=controller
        )
    )


def timed_loop(case, ctrl: MompcController) -> tuple[np.ndarray, list[int]]:
    """Per-step wall times [s] of one closed loop, and the MIQP's nodes per step (empty without one)."""
    marks, nodes = [], []

    def on_step(t, obs, decision, rec):
        marks.append(time.perf_counter())
        if isinstance(ctrl.planner, MiqpEnginePlanner):  # the run's own planner (each run prepares a new one)
            nodes.append(ctrl.planner.miqp.last_nodes)

    t0 = time.perf_counter()
    run(case, controller=ctrl, on_step=on_step, energy_kpi=False)
    return np.diff(np.concatenate([[t0], marks])), nodes


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    args = [a for a in sys.argv[1:] if a != "--record"]
    for cycle in args or ["udds", "wltc3b"]:
        cyc = load_cycle(cycle)
        setups = {}
        for label, powertrain, onoff in CONFIGS:
            case = case_of(powertrain, onoff, cycle)
            ctrl = MompcController(case)
            run(case, controller=ctrl, energy_kpi=False)  # warm: compiled structure, planner's DP, MIQP rows
            setups[label] = (case, ctrl)
        medians = {label: [] for label in setups}
        p95s = {label: [] for label in setups}
        node_counts: list[int] = []
        for _ in range(ROUNDS):
            for label, (case, ctrl) in setups.items():
                steps, nodes = timed_loop(case, ctrl)
                medians[label].append(float(np.median(steps)))
                p95s[label].append(float(np.percentile(steps, 95)))
                node_counts += nodes
        base = statistics.median(medians["ddp_shev"])
        print(
            f"whole {cycle.upper()} ({len(cyc.speed_mps)} samples), energy set, one core, {ROUNDS} interleaved rounds:"
        )
        for label in setups:
            med, p95 = statistics.median(medians[label]), statistics.median(p95s[label])
            print(
                f"  {label:20s} per step median {1e3 * med:.3f} ms (p95 {1e3 * p95:.3f} ms, p95/median "
                f"{p95 / med:.2f}) | {med / base:.2f}x ddp_shev"
            )
        if "--record" in sys.argv:  # the figure the README and docs quote (docs/figures.json)
            ratio = statistics.median(medians["start-stop miqp"]) / base
            figures.record(
                f"start_stop_step_ratio_{cycle}",
                round(ratio, 2),
                "x",
                f"start-stop MIQP step / ddp_shev always-on step, energy set, whole {cycle.upper()}, {ROUNDS} rounds",
                "benchmarks/bench_start_stop.py --record",
            )
        if node_counts:
            print(
                f"  MIQP branch-and-bound nodes per step: median {np.median(node_counts):.0f}, "
                f"p95 {np.percentile(node_counts, 95):.0f}, max {max(node_counts)}"
            )


if __name__ == "__main__":
    main()
