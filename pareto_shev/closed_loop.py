"""The closed loop (the paper's Algorithm 1): controller step, plant step, repeat.

:func:`simulate` runs one weight triple (or a weight schedule) over a cycle with the exact plant
in the loop and returns a :class:`RunResult`: the trajectory table (one row per sample
t = 0..T, the input applied over [t, t + dt), NaN inputs on the last row) and the summary.
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd

from pareto_shev import __version__
from pareto_shev.controller import MompcController, observation_at
from pareto_shev.cycles import Cycle, load_cycle
from pareto_shev.objectives import closed_loop_summary
from pareto_shev.params import Scenario
from pareto_shev.plant import Plant, PlantState
from pareto_shev.weights import Weights

TRAJECTORY_COLUMNS = (
    "time_s", "ref_position_m", "ref_speed_mps", "position_m", "speed_mps", "accel_mps2",
    "power_request_kw", "engine_power_kw", "battery_power_kw", "brake_power_kw",
    "battery_current_a", "soc", "fuel_rate_gps", "engine_speed_radps", "engine_torque_nm",
    "alpha1", "alpha2", "alpha3", "solve_time_s", "solver_status",
    "wheel_power_kw", "motor_power_kw", "accel_cmd_mps2", "grade", "sqp_iterations",
    "fallback", "accel_cut",
)  # fmt: skip


PLANT_RECORD_COLUMNS = (
    "accel_mps2", "power_request_kw", "engine_power_kw", "battery_power_kw", "brake_power_kw",
    "battery_current_a", "fuel_rate_gps", "engine_speed_radps", "engine_torque_nm",
    "wheel_power_kw", "motor_power_kw", "accel_cut",
)  # fmt: skip
"""Trajectory columns copied from the plant's StepRecord of the same name."""


def trajectory_frame(rows: np.ndarray, statuses: list[str]) -> pd.DataFrame:
    """The trajectory table from its numeric rows (``TRAJECTORY_COLUMNS`` order) and solver statuses."""
    traj = pd.DataFrame(rows, columns=list(TRAJECTORY_COLUMNS))
    traj["solver_status"] = statuses[: len(traj)]
    for name in ("fallback", "accel_cut"):
        traj[name] = traj[name].map(lambda x: bool(x) if not math.isnan(x) else pd.NA).astype("boolean")
    traj["sqp_iterations"] = traj["sqp_iterations"].astype("Int64")
    return traj


class WeightPolicy(Protocol):
    """Something that gives the weights in force at step t (a fixed triple or a schedule)."""

    def weights_at(self, t: int, observation: Any) -> Weights: ...


@dataclass(frozen=True)
class FixedWeights:
    """The same weights at every step."""

    weights: Weights

    def weights_at(self, t: int, observation: Any) -> Weights:
        return self.weights


@dataclass
class RunResult:
    """Trajectory table and summary of one closed-loop run."""

    trajectory: pd.DataFrame
    summary: dict[str, Any]

    @property
    def ok(self) -> bool:
        return self.summary["status"] == "ok"


def prepare_cycle(scenario: Scenario, cycle: Cycle | None = None) -> Cycle:
    """The scenario's cycle, resampled to dt and truncated to ``duration_s``."""
    cyc = cycle if cycle is not None else load_cycle(scenario.cycle)
    return cyc.resampled(scenario.controller.dt_s).truncated(scenario.duration_s)


def simulate(
    scenario: Scenario,
    *,
    cycle: Cycle | None = None,
    policy: WeightPolicy | None = None,
    controller: MompcController | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[int, Any, Any, Any], None] | None = None,
) -> RunResult:
    """Run the closed loop of ``scenario`` over its cycle.

    Parameters
    ----------
    scenario
        The scenario; its ``weights`` are used unless ``policy`` is given.
    cycle
        A cycle to use instead of ``scenario.cycle``.
    policy
        Weights in force at each step (default: ``scenario.weights`` throughout).
    controller
        A controller built for this scenario to reuse (it is reset first).
    progress
        Called as ``progress(t, T)`` after every step.
    on_step
        Called as ``on_step(t, observation, decision, plant_record)`` after every step.

    Returns
    -------
    RunResult
        The trajectory (``TRAJECTORY_COLUMNS``) and the summary (objectives, KPIs, provenance).
    """
    started = time.perf_counter()
    cyc = prepare_cycle(scenario, cycle)
    policy = policy or FixedWeights(scenario.weights)
    ctrl = controller or MompcController(scenario)
    ctrl.reset()
    plant = Plant(scenario)
    n_steps = cyc.steps
    n = scenario.controller.horizon_steps
    rows = np.full((n_steps + 1, len(TRAJECTORY_COLUMNS)), np.nan)
    col = {name: i for i, name in enumerate(TRAJECTORY_COLUMNS)}
    statuses: list[str] = []
    state = PlantState(scenario.position_initial_m, scenario.speed_initial_mps, scenario.soc_initial)
    ref_pos = cyc.ref_position_m
    error: str | None = None
    for t in range(n_steps + 1):
        r = rows[t]
        r[col["time_s"]] = t * cyc.dt_s
        r[col["ref_position_m"]] = ref_pos[t]
        r[col["ref_speed_mps"]] = cyc.speed_mps[t]
        r[col["position_m"]] = state.position_m
        r[col["speed_mps"]] = state.speed_mps
        r[col["soc"]] = state.soc
        r[col["grade"]] = cyc.grade[t]
        if t == n_steps:
            statuses.append("")
            break
        obs = observation_at(cyc, t, n, state.speed_mps, state.position_m, state.soc)
        weights = policy.weights_at(t, obs)
        if weights != ctrl.weights:
            ctrl.set_weights(weights)
        decision = ctrl.step(obs)
        try:
            state, rec = plant.step(state, decision.accel_mps2, decision.battery_power_kw, float(cyc.grade[t]))
        except (ValueError, ArithmeticError) as exc:  # a physics failure ends the run, recorded
            error = f"plant failed at t={t}: {exc}"
            statuses.append("plant_error")
            rows = rows[: t + 1]
            break
        r[col["alpha1"]], r[col["alpha2"]], r[col["alpha3"]] = weights.as_tuple()
        r[col["accel_cmd_mps2"]] = decision.accel_mps2
        r[col["solve_time_s"]] = decision.solve_time_s
        r[col["sqp_iterations"]] = decision.iterations
        r[col["fallback"]] = decision.fallback
        for name in PLANT_RECORD_COLUMNS:
            r[col[name]] = getattr(rec, name)
        statuses.append(decision.status)
        if on_step is not None:
            on_step(t, obs, decision, rec)
        if progress is not None:
            progress(t + 1, n_steps)
    traj = trajectory_frame(rows, statuses)
    summary = closed_loop_summary(traj, scenario, cycle_name=cyc.name)
    summary["status"] = "ok" if error is None else "failed"
    summary["message"] = error or ""
    summary["wall_time_s"] = time.perf_counter() - started
    summary["versions"] = versions()
    if not isinstance(policy, FixedWeights):
        # the scenario's weights were not the ones in force: say what was
        summary["weights"] = None
        summary["weight_policy"] = policy.to_dict() if hasattr(policy, "to_dict") else repr(policy)
        inputs = traj.iloc[:-1]
        summary["weights_mean"] = {k: float(inputs[k].mean()) for k in ("alpha1", "alpha2", "alpha3")}
    return RunResult(traj, summary)


def versions() -> dict[str, str]:
    """Versions of the package, Python and the numerical stack."""
    import clarabel
    import cvxpy

    return {
        "pareto_shev": __version__,
        "python": platform.python_version(),
        "cvxpy": cvxpy.__version__,
        "clarabel": getattr(clarabel, "__version__", "unknown"),
        "numpy": np.__version__,
        "pandas": pd.__version__,
    }
