"""The ramped DP against an independent whole-cycle optimum (#41's acceptance): one NLP over the whole cycle.

For ``ddp_shev`` with a current limit and a genset response, on the cycle as the instant powertrain at that limit can
drive it: the least fuel over every engine-power sequence P_e,0..T-1 (continuous, no grid) with
P_e,k <= P_e,k-1 + P_max dt / lag (P_e,-1 = 0: FASTSim's default initial power is one step's ramp), the exact
battery current (OCV(SOC), R) within its limits, the SOC within its box and ending where the DP's own run ends,
any braking surplus to friction; solved by IPOPT (casadi) from the engine following the demand. Prints the DP's
charge-sustaining fuel (the energy KPI's grid, 501 x 61, its forward run from SOC 0.6), the NLP's at the DP run's
final SOC, and their ratio; the acceptance band is -0.1 % .. +0.3 %.

Run: ``python benchmarks/whole_cycle_optimum.py`` (a few minutes; casadi from the ``nlp`` or ``test`` extra).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp.soc_dp import dp_backward
from pareto_shev.model.cycles import load_cycle
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.model.speed_trace import drivable_trace, electric_demands_kw
from pareto_shev.simulation.energy_value import kpi_settings

SOC0 = 0.6
CASES = (("UDDS", 216.0, 6.1), ("US06", 150.0, 6.1), ("US06", 150.0, 12.0), ("US06", 120.0, 12.0))


def whole_cycle_optimum(case, demand_kw: np.ndarray, lag_s: float | None, soc_end: float) -> tuple[float, str]:
    """The least fuel [g] over the cycle with the end SOC ``soc_end`` (IPOPT), and IPOPT's return status."""
    pt, dt = case.powertrain, case.scenario.controller.dt_s
    b, g = pt.battery, pt.genset
    n = len(demand_kw)
    pe = ca.SX.sym("pe", n)
    pb = ca.SX.sym("pb", n)
    soc = ca.SX.sym("soc", n + 1)  # a variable per step: a sparse problem, not one nested expression
    rows, lo, hi = [soc[0] - SOC0, soc[n] - soc_end], [0.0, 0.0], [0.0, 0.0]
    ramp = g.power_max_kw * dt / lag_s if lag_s is not None else None
    for k in range(n):
        current = b.casadi_current(ca, pb[k], soc[k])
        rows += [current, pe[k] + pb[k] - demand_kw[k], soc[k + 1] - soc[k] + current * dt / b.capacity_c]
        lo += [b.current_min_a, 0.0, 0.0]  # the balance: a surplus (>= 0) goes to friction
        hi += [b.current_max_a, ca.inf, 0.0]
        if ramp is not None:
            rows.append(pe[k] - (pe[k - 1] if k else 0.0))
            lo.append(-ca.inf)
            hi.append(ramp)
    fuel = sum(g.casadi_fuel(ca, pe[k]) for k in range(n)) * dt
    solver = ca.nlpsol(
        "whole_cycle",
        "ipopt",
        {"x": ca.vertcat(pe, pb, soc), "f": fuel, "g": ca.vertcat(*rows)},
        {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.tol": 1e-10, "ipopt.max_iter": 3000},
    )
    start_pe = np.clip(demand_kw, 0.0, g.power_max_kw)
    if ramp is not None:  # a start within the ramp
        for k in range(n):
            start_pe[k] = min(start_pe[k], (start_pe[k - 1] if k else 0.0) + ramp)
    x0 = np.concatenate([start_pe, demand_kw - start_pe, np.full(n + 1, SOC0)])
    bounds_x = (
        np.concatenate([np.zeros(n), np.full(n, -ca.inf), np.full(n + 1, b.soc_min)]),
        np.concatenate([np.full(n, g.power_max_kw), np.full(n, ca.inf), np.full(n + 1, b.soc_max)]),
    )
    out = solver(x0=x0, lbx=bounds_x[0], ubx=bounds_x[1], lbg=lo, ubg=hi)
    return float(out["f"]), solver.stats()["return_status"]


def main() -> None:
    print("cycle  limit  lag   DP g (end SOC)          NLP g      DP/NLP - 1   status  (DP s, NLP s)")
    for cycle, limit, lag in CASES:
        sc = default_scenario().replace(
            powertrain="ddp_shev",
            cycle=cycle,
            soc_initial=SOC0,
            powertrain_fields=(("battery.current_max_a", limit),),
        )
        instant = resolve_case(sc)
        cyc = load_cycle(cycle).resampled(1.0)
        trace = drivable_trace(instant, cyc)
        demand = electric_demands_kw(instant, trace)
        ramped = resolve_case(
            sc.replace(powertrain_fields=sc.powertrain_fields + (("genset.response.ramp_lag_s", lag),))
        )
        settings = kpi_settings(ramped)
        settings = type(settings)(
            soc_points=settings.soc_points,
            engine_points=settings.engine_points,
            soc_final=SOC0,
            soc_final_tolerance=settings.soc_final_tolerance,
        )
        t0 = time.perf_counter()
        dp_fuel, dp_end = dp_backward(ramped, demand, settings).forward(demand, SOC0)
        t1 = time.perf_counter()
        nlp_fuel, status = whole_cycle_optimum(ramped, demand, lag, dp_end)
        t2 = time.perf_counter()
        print(
            f"{cycle:5s}  {limit:5.0f}  {lag:4.1f}  {dp_fuel:8.2f} ({dp_end:.4f})  {nlp_fuel:10.2f}  "
            f"{100 * (dp_fuel / nlp_fuel - 1):+9.3f} %   {status}  ({t1 - t0:.1f}, {t2 - t1:.1f})",
            flush=True,
        )


if __name__ == "__main__":
    main()
