"""Dynamic programming: the fuel-optimal power split for a known speed trace (global optimum).

For a speed trace driven exactly (the cycle, or the speed a run drove), the electric demand of
every step is known. DP over a SOC grid (linear interpolation of the cost-to-go) and an engine
power grid finds the split that minimises total fuel sum (alpha P_e + beta) dt on the same exact
plant (exact battery current, current and SOC limits, friction for any surplus) with a terminal
SOC window |SOC(T) - target| <= tolerance (default target: SOC(0), charge-sustaining), enforced by
a steep penalty outside the window. The forward pass then drives the plant, re-evaluating the
controls at the actual SOC, so the trajectory is exactly feasible.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pareto_shev.baselines.drive import SpeedTrace, check_drivable, drive
from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model import battery as bat
from pareto_shev.model import engine as eng
from pareto_shev.simulation.closed_loop import RunResult

PENALTY_G_PER_SOC = 1e5
"""Cost-to-go slope outside the terminal window [g per unit SOC]."""
INFEASIBLE_G = 1e9
"""Cost of a state with no feasible control (finite, so that interpolation between grid points stays defined)."""


@dataclass(frozen=True, kw_only=True)
class DpSettings:
    """Grid and terminal condition of the DP.

    Attributes
    ----------
    soc_points : SOC grid points between soc_min and soc_max.
    engine_points : engine power grid points between 0 and P_e,max.
    soc_final : target final SOC (None: the initial SOC).
    soc_final_tolerance : half width of the terminal window.
    """

    soc_points: int = 1201
    engine_points: int = 61
    soc_final: float | None = None
    soc_final_tolerance: float = 0.002

    def __post_init__(self) -> None:
        for name in ("soc_points", "engine_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ConfigError(f"dp.{name}: must be an integer >= 2, got {v!r}")
        if not self.soc_final_tolerance > 0:
            raise ConfigError(f"dp.soc_final_tolerance: must be > 0, got {self.soc_final_tolerance!r}")


@dataclass
class DpResult(RunResult):
    """The DP's plant trajectory and summary (a :class:`RunResult`) with its cost-to-go."""

    cost_to_go: np.ndarray  # (T + 1, soc_points) [g]
    soc_grid: np.ndarray
    solve_time_s: float


def _stage(scenario: Scenario, soc: np.ndarray, demand: float, engine: np.ndarray, soc_grid, v_next):
    """Cost of every (soc, engine power) pair at one step: fuel + interpolated cost-to-go."""
    lo, hi = bat.power_bounds_kw_vec(scenario.battery, soc, scenario.controller.dt_s)
    pb_raw = demand - engine[None, :]
    pb = np.maximum(pb_raw, lo[:, None])  # a surplus goes to friction
    feasible = pb_raw <= hi[:, None] + 1e-12
    pb = np.minimum(pb, hi[:, None])
    current = bat.current_a_vec(scenario.battery, pb)
    soc_next = soc[:, None] - current * scenario.controller.dt_s / scenario.battery.capacity_c
    fuel = eng.fuel_rate_gps(scenario.engine, engine[None, :]) * scenario.controller.dt_s
    cost = fuel + np.interp(soc_next.ravel(), soc_grid, v_next).reshape(soc_next.shape)
    return np.where(feasible, cost, INFEASIBLE_G), pb


def solve_dp(scenario: Scenario, trace: SpeedTrace, settings: DpSettings | None = None) -> DpResult:
    """Fuel-optimal split for ``trace`` on ``scenario``'s plant (see module docstring)."""
    settings = settings or DpSettings()
    started = time.perf_counter()
    demand = check_drivable(scenario, trace)
    b = scenario.battery
    target = scenario.soc_initial if settings.soc_final is None else settings.soc_final
    if not b.soc_min <= target <= b.soc_max:
        raise ConfigError(f"dp.soc_final: must lie within the SOC limits, got {target!r}")
    grid = np.linspace(b.soc_min, b.soc_max, settings.soc_points)
    engine = np.linspace(0.0, scenario.engine.power_max_kw, settings.engine_points)
    n = len(demand)
    ctg = np.empty((n + 1, grid.size))
    ctg[n] = PENALTY_G_PER_SOC * np.maximum(0.0, np.abs(grid - target) - settings.soc_final_tolerance)
    for t in range(n - 1, -1, -1):
        cost, _ = _stage(scenario, grid, float(demand[t]), engine, grid, ctg[t + 1])
        ctg[t] = np.minimum(cost.min(axis=1), INFEASIBLE_G)
    solve_time = time.perf_counter() - started

    most = scenario.engine.power_max_kw + scenario.battery.power_max_kw

    def decide(t: int, soc: float, dem: float) -> float:
        cost, pb = _stage(scenario, np.array([soc]), min(dem, most), engine, grid, ctg[t + 1])
        k = int(np.argmin(cost[0]))
        if cost[0, k] >= INFEASIBLE_G / 10:
            raise ConfigError(
                f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal window cannot be met"
            )
        return float(pb[0, k])

    driven = drive(scenario, trace, decide, "dp")
    driven.summary.update(
        {
            "controller": "dp",
            "dp_soc_points": settings.soc_points,
            "dp_engine_points": settings.engine_points,
            "dp_soc_final_target": target,
            "dp_predicted_fuel_g": float(np.interp(scenario.soc_initial, grid, ctg[0])),
            "dp_solve_time_s": solve_time,
        }
    )
    return DpResult(driven.trajectory, driven.summary, ctg, grid, solve_time)
