"""What a plant apart from the controller's model, measurement error and robust sweeps cost in time.

1. Per-step time of a closed loop with every ``[plant]`` and ``[measurement]`` deviation on against the nominal run,
   interleaved in one process pinned to one core (whole UDDS, the paper powertrain and ``ddp_shev``): median
   per-step time per round and the median of the rounds' ratios (the acceptance: at most 1.05x).
2. A robust sweep against a plain list sweep of as many runs (one worker, UDDS cut to ``--duration``): seconds per
   run of each and their ratio (the acceptance: no overhead beyond 5 %).

Usage::

    python benchmarks/bench_deviations.py [--rounds 5] [--duration 200]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

from pareto_shev.config.scenario import scenario_from_dict  # noqa: E402
from pareto_shev.control.mompc import MompcController  # noqa: E402
from pareto_shev.simulation.closed_loop import simulate  # noqa: E402
from pareto_shev.simulation.energy_value import with_energy_price  # noqa: E402
from pareto_shev.studies.sweep import SweepRunner  # noqa: E402
from pareto_shev.studies.sweep_definition import sweep_from_dict  # noqa: E402

DEVIATIONS = {
    "plant": {
        "mass_factor": 1.05,
        "rolling_factor": 1.1,
        "drag_factor": 0.95,
        "aux_load_w": 500.0,
        "grade_noise_std": 0.01,
        "motor_loss_factor": 1.2,
        "genset_fuel_factor": 1.02,
        "battery_resistance_factor": 1.3,
        "battery_capacity_factor": 0.9,
        "ocv_offset_v": -2.0,
        "seed": 3,
    },
    "measurement": {"soc_bias": 0.01, "soc_noise_std": 0.002, "speed_noise_std_mps": 0.05, "seed": 4},
}
CASES = {
    "paper": {},
    "ddp_shev": {"powertrain": "ddp_shev", "soc_initial": 0.6, "controller": {"objectives": "energy", "soc_ref": 0.6}},
}


def per_step_s(scenario, controller) -> float:
    stamps: list[float] = []
    simulate(scenario, controller=controller, on_step=lambda *a: stamps.append(time.perf_counter()))
    return statistics.median(b - a for a, b in zip(stamps, stamps[1:]))


def step_ratios(rounds: int) -> None:
    for name, base in CASES.items():
        nominal = with_energy_price(scenario_from_dict(base))
        deviated = with_energy_price(scenario_from_dict({**base, **DEVIATIONS}))
        ctrl = MompcController(nominal)
        simulate(nominal.replace(duration_s=60), controller=ctrl)  # warm
        nom, dev, ratios = [], [], []
        for r in range(rounds):
            order = [(nominal, nom), (deviated, dev)] if r % 2 == 0 else [(deviated, dev), (nominal, nom)]
            for sc, into in order:
                into.append(per_step_s(sc, ctrl))
            ratios.append(dev[-1] / nom[-1])
        print(
            f"{name}: per-step median nominal {statistics.median(nom) * 1e3:.3f} ms, deviated "
            f"{statistics.median(dev) * 1e3:.3f} ms; median of round ratios {statistics.median(ratios):.3f}x "
            f"(rounds {', '.join(f'{x:.3f}' for x in ratios)})"
        )


def sweep_overhead(duration: float, rounds: int) -> None:
    triples = [[0.5, 0.25, 0.25], [0.1, 0.8, 0.1], [0.3, 0.35, 0.35], [0.05, 0.9, 0.05]]
    samples = 4
    robust = {
        "name": "bench_robust",
        "cycles": ["udds"],
        "duration_s": duration,
        "weights": {"source": "list", "triples": triples},
        "robustness": {"samples": samples, "seed": 1, "plant": {"mass_factor": {"uniform": [0.9, 1.1]}}},
    }
    # as many plain runs: each triple on samples + 1 values of the mass factor, as groups
    plain = {
        "name": "bench_plain",
        "cycles": ["udds"],
        "duration_s": duration,
        "weights": {"source": "list", "triples": triples},
        "scenario": {"plant": {"mass_factor": [1.0, 0.93, 0.97, 1.03, 1.07]}},
    }
    with tempfile.TemporaryDirectory() as tmp:
        times: dict[str, list[float]] = {"plain": [], "robust": []}
        for r in range(rounds):  # interleaved, alternating which goes first; each into a fresh directory
            order = [("plain", plain), ("robust", robust)]
            for name, definition in order if r % 2 == 0 else order[::-1]:
                started = time.perf_counter()
                res = SweepRunner(sweep_from_dict(definition), Path(tmp) / f"{name}{r}", jobs=1).run()
                times[name].append((time.perf_counter() - started) / len(res.table))
        ratios = [b / a for a, b in zip(times["plain"], times["robust"])]
        print(
            f"sweep: {len(triples) * (samples + 1)} runs each, {rounds} rounds; seconds a run: plain "
            f"{statistics.median(times['plain']):.3f}, robust {statistics.median(times['robust']):.3f}; median of "
            f"round ratios robust / plain {statistics.median(ratios):.3f}x "
            f"(rounds {', '.join(f'{x:.3f}' for x in ratios)})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--duration", type=float, default=200.0)
    args = parser.parse_args()
    step_ratios(args.rounds)
    sweep_overhead(args.duration, args.rounds)


if __name__ == "__main__":
    main()
