"""The fuel-optimal power split for a known speed trace (global optimum), driven on the exact plant.

The backward pass is ``control.dp.soc_dp`` (DP over SOC); here it drives the trace, re-evaluating the
optimal command at the actual SOC, so the trajectory is exactly feasible.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pareto_shev.baselines.drive import drive
from pareto_shev.config.scenario import Scenario
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.model.plant_truth import plant_grade
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.model.speed_trace import SpeedTrace, check_drivable
from pareto_shev.simulation.closed_loop import RunResult


@dataclass
class DpResult(RunResult):
    """The DP's plant trajectory and summary (a :class:`RunResult`) with its cost-to-go."""

    cost_to_go: np.ndarray  # (T + 1, soc_points) [g]
    soc_grid: np.ndarray
    solve_time_s: float


def solve_dp(subject: Scenario | Case, trace: SpeedTrace, settings: DpSettings | None = None) -> DpResult:
    """Fuel-optimal split for ``trace`` on the scenario's plant (see module docstring)."""
    settings = settings or DpSettings()
    case = resolve_case(subject).truth  # the optimum knows the plant: its powertrain and the grade it drives
    scenario = case.scenario
    seen = dataclasses.replace(trace, grade=plant_grade(trace.grade, trace.dt_s, scenario.plant))
    policy = dp_backward(case, check_drivable(case, seen), settings)
    driven = drive(case, trace, policy.command, "dp")
    driven.summary.update(
        {
            "controller": "dp",
            "dp_soc_points": settings.soc_points,
            "dp_engine_points": settings.engine_points,
            "dp_soc_final_target": policy.target_soc,
            # the cost-to-go less its end condition's cost where the drive ended (0 inside a window)
            "dp_predicted_fuel_g": float(policy.fuel_to_go_g(0, scenario.soc_initial))
            - float(policy.end.cost_g(np.array([driven.summary["soc_final"]]), policy.target_soc, case.powertrain)[0]),
            "dp_solve_time_s": policy.solve_time_s,
        }
    )
    return DpResult(driven.trajectory, driven.summary, policy.cost_to_go, policy.soc_grid, policy.solve_time_s)
