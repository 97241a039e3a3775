"""What battery life costs in time: the closed loop's step with a wear price against the same loop without
(``controller.energy.wear_price_g_per_ppm``), and the severity KPI against the rest of a run's summary.

Interleaved rounds on one core (``ddp_shev``, energy set, (0.2, 0.8, 0), the first ``--steps`` of UDDS); prints
per-round medians of the per-step time and their ratio, the median of the ratios, and the life KPI's time against
the whole closed loop. Usage::

    python benchmarks/bench_wear.py [--steps 400] [--rounds 5] [--price 1.0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from bench_closed_loop import pin_one_core

from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.control.mompc import MompcController
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.closed_loop import simulate
from pareto_shev.simulation.energy_value import with_energy_price
from pareto_shev.simulation.objectives import battery_life


def scenario(steps: int, price: float):
    return with_energy_price(
        scenario_from_dict(
            {
                "powertrain": "ddp_shev",
                "duration_s": steps,
                "weights": [0.2, 0.8, 0.0],
                "controller": {"objectives": "energy", "energy": {"wear_price_g_per_ppm": price}},
            }
        )
    )


def step_median_s(sc, controller) -> tuple[float, float, object]:
    """The closed loop with a controller built beforehand (its build is not a step): per-step wall time."""
    t0 = time.perf_counter()
    result = simulate(sc, controller=controller)
    wall = time.perf_counter() - t0
    return wall / max(result.summary["steps"], 1), wall, result


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--price", type=float, default=1.0)
    args = ap.parse_args()
    pin_one_core()
    plain, priced = scenario(args.steps, 0.0), scenario(args.steps, args.price)
    ctrl_plain, ctrl_priced = MompcController(plain), MompcController(priced)
    step_median_s(plain, ctrl_plain), step_median_s(priced, ctrl_priced)  # compile and warm the caches
    ratios = []
    for r in range(args.rounds):
        a, _, _ = step_median_s(plain, ctrl_plain)
        b, wall, result = step_median_s(priced, ctrl_priced)
        ratios.append(b / a)
        print(f"round {r + 1}: per step {1e3 * a:.2f} ms without, {1e3 * b:.2f} ms with a price: {b / a:.3f}x")
    print(f"median of the round ratios: {statistics.median(ratios):.3f}x (range {min(ratios):.3f}..{max(ratios):.3f})")
    case = resolve_case(plain)
    traj = result.trajectory
    distance = float(traj["position_m"].iloc[-1] - traj["position_m"].iloc[0])
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        battery_life(traj, case.powertrain, distance)
        times.append(time.perf_counter() - t0)
    kpi = float(np.median(times))
    print(f"severity KPI: {1e3 * kpi:.3f} ms median, {100 * kpi / wall:.4f} % of the closed loop ({wall:.1f} s)")


if __name__ == "__main__":
    main()
