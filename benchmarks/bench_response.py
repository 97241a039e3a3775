"""What a genset that takes time to answer costs in time: the closed loop's step with ``[genset.response]``
(``ramp_lag_s``, FASTSim's ramp) against the same loop without, for the always-on QP (``ddp_shev``) and the
start-stop MIQP (``ddp_shev_start_stop``); and the energy KPI's DP (backward and forward passes at the KPI's grid)
with the response against without, on ``ddp_shev`` over the whole US06 at a current limit of ``--kpi-limit`` A.

Interleaved rounds on one core (energy set, (0.2, 0.8, 0), the first ``--steps`` of US06, controllers built
beforehand); prints per-round median per-step times and their ratio, and the median of the round ratios. Usage::

    python benchmarks/bench_response.py [--steps 300] [--rounds 5] [--lag 6.1] [--kpi-limit 150] [--kpi-lag 12]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy: BLAS threads on one pinned core only wait for each other

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from bench_closed_loop import pin_one_core  # noqa: E402

from pareto_shev.config.scenario import scenario_from_dict  # noqa: E402
from pareto_shev.control.dp.soc_dp import dp_backward  # noqa: E402
from pareto_shev.control.mompc import MompcController  # noqa: E402
from pareto_shev.model.cycles import load_cycle  # noqa: E402
from pareto_shev.model.scenario_powertrain import resolve_case  # noqa: E402
from pareto_shev.model.speed_trace import drivable_trace, electric_demands_kw  # noqa: E402
from pareto_shev.simulation.closed_loop import simulate  # noqa: E402
from pareto_shev.simulation.energy_value import kpi_settings, priced_case  # noqa: E402


def scenario(powertrain: str, steps: int, lag: float | None):
    fields = {"genset.response.ramp_lag_s": lag} if lag else {}
    sc = scenario_from_dict(
        {
            "powertrain": powertrain,
            "cycle": "US06",
            "duration_s": steps,
            "weights": [0.2, 0.8, 0.0],
            "controller": {"objectives": "energy"},
            "powertrain_fields": fields,
        }
    )
    return priced_case(sc, load_cycle("US06"))


def per_step_s(case, controller) -> float:
    """The median time between successive steps of one closed loop (the run's start-up left out)."""
    stamps: list[float] = []
    simulate(case, controller=controller, on_step=lambda *a: stamps.append(time.perf_counter()))
    return statistics.median(b - a for a, b in zip(stamps, stamps[1:]))


def kpi_s(case, demand) -> float:
    """One energy-KPI DP: the backward pass at the KPI's grid and a forward pass from SOC 0.6 [s]."""
    started = time.perf_counter()
    dp_backward(case, demand, kpi_settings(case)).forward(demand, 0.6)
    return time.perf_counter() - started


def kpi_ratio(limit: float, lag: float, rounds: int) -> None:
    """The energy KPI's DP with a response against without, interleaved."""
    fields = (("battery.current_max_a", limit),)
    sc = scenario_from_dict({"powertrain": "ddp_shev", "cycle": "US06", "soc_initial": 0.6})
    instant = resolve_case(sc.replace(powertrain_fields=fields))
    ramped = resolve_case(sc.replace(powertrain_fields=fields + (("genset.response.ramp_lag_s", lag),)))
    demand = electric_demands_kw(instant, drivable_trace(instant, load_cycle("US06")))
    kpi_s(instant, demand), kpi_s(ramped, demand)  # compile
    ratios = []
    for r in range(rounds):
        a, b = kpi_s(instant, demand), kpi_s(ramped, demand)
        ratios.append(b / a)
        print(
            f"energy KPI round {r + 1}: {a:.3f} s instant, {b:.3f} s with a {lag:g} s ramp at {limit:g} A: {b / a:.2f}x"
        )
    print(f"energy KPI: median of the round ratios {statistics.median(ratios):.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--lag", type=float, default=6.1)
    ap.add_argument("--kpi-limit", type=float, default=150.0)
    ap.add_argument("--kpi-lag", type=float, default=12.0)
    args = ap.parse_args()
    pin_one_core()
    kpi_ratio(args.kpi_limit, args.kpi_lag, args.rounds)
    for powertrain, label in (("ddp_shev", "always-on QP"), ("ddp_shev_start_stop", "start-stop MIQP")):
        instant, ramped = scenario(powertrain, args.steps, None), scenario(powertrain, args.steps, args.lag)
        ctrl_i, ctrl_r = MompcController(instant), MompcController(ramped)
        per_step_s(instant, ctrl_i), per_step_s(ramped, ctrl_r)  # compile and warm the caches
        ratios = []
        for r in range(args.rounds):
            a = per_step_s(instant, ctrl_i)
            b = per_step_s(ramped, ctrl_r)
            ratios.append(b / a)
            print(f"{label} round {r + 1}: {1e3 * a:.3f} ms instant, {1e3 * b:.3f} ms with the ramp: {b / a:.3f}x")
        print(
            f"{label}: median of the round ratios {statistics.median(ratios):.3f}x "
            f"(range {min(ratios):.3f}..{max(ratios):.3f})"
        )


if __name__ == "__main__":
    main()
