"""The closed loop (the paper's Algorithm 1): controller step, plant step, repeat.

:func:`simulate` runs one weight triple (or a weight schedule) over a cycle with the exact plant
in the loop and returns a :class:`RunResult`: the trajectory table (one row per sample
t = 0..T, the input applied over [t, t + dt), NaN inputs on the last row) and the summary of
what the trajectory shows. It runs the closed loop only: the price of charge an objective set
needs before it runs, the behaviour audit and the energy KPI are ``simulation.evaluation``'s
(``run`` composes them).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.interface import Controller, Observation, observation_at
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.preview import Preview, preview_of
from pareto_shev.control.weight_policies import FixedWeights, WeightPolicy
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.plant import Plant, PlantState
from pareto_shev.model.plant_truth import plant_grade
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.simulation.inputs import prepare_cycle
from pareto_shev.simulation.measurement import Sensors
from pareto_shev.simulation.objectives import closed_loop_summary
from pareto_shev.simulation.provenance import versions
from pareto_shev.simulation.recording import TrajectoryRecorder


@dataclass
class RunResult:
    """Trajectory table and summary of one run (a closed loop, or a baseline driving a known trace)."""

    trajectory: pd.DataFrame
    summary: dict[str, Any]

    @property
    def ok(self) -> bool:
        return self.summary.get("status", "ok") == "ok"

    @property
    def fuel_g(self) -> float:
        return float(self.summary["fuel_g"])


def simulate(
    subject: Scenario | Case,
    *,
    cycle: Cycle | None = None,
    policy: WeightPolicy | None = None,
    controller: Controller | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[int, Any, Any, Any], None] | None = None,
) -> RunResult:
    """Run the closed loop of ``scenario`` over its cycle (the closed loop only; see module docstring).

    Parameters
    ----------
    subject
        The scenario (or its resolved case, ``model.scenario_powertrain``); its ``weights`` are used unless ``policy``
        is given.
    cycle
        A cycle to use instead of ``scenario.cycle``.
    policy
        Weights in force at each step (default: ``scenario.weights`` throughout).
    controller
        A controller built for this scenario to reuse (it is reset first); any :class:`Controller`
        (default: a new :class:`MompcController`).
    progress
        Called as ``progress(t, T)`` after every step.
    on_step
        Called as ``on_step(t, observation, decision, plant_record)`` after every step.

    Returns
    -------
    RunResult
        The trajectory (``simulation.recording.TRAJECTORY_COLUMNS``) and the summary (objectives, KPIs, provenance).

    Raises
    ------
    ConfigError
        For an objective set that needs something first (the energy set's price of charge: ``run`` calibrates it).
    """
    started = time.perf_counter()
    case = resolve_case(subject)
    cyc = prepare_cycle(case, cycle)
    policy = policy or FixedWeights(case.scenario.weights)
    ctrl = controller or MompcController(case)
    ctrl.reset()
    preview = preview_of(case.scenario.controller)
    ctrl.prepare(case, preview.planning_cycle(cyc))
    traj, error = _loop(case, cyc, preview, policy, ctrl, progress, on_step)
    summary = closed_loop_summary(traj, case.truth, cycle_name=cyc.name)
    summary["status"] = "ok" if error is None else "failed"
    summary["message"] = error or ""
    summary["wall_time_s"] = time.perf_counter() - started
    summary["versions"] = versions()
    summary.update(_weights_in_force(policy, traj))
    return RunResult(traj, summary)


def _loop(
    case: Case,
    cyc: Cycle,
    preview: Preview,
    policy: WeightPolicy,
    ctrl: Controller,
    progress: Callable[[int, int], None] | None,
    on_step: Callable[[int, Any, Any, Any], None] | None,
) -> tuple[pd.DataFrame, str | None]:
    """The closed loop itself: the trajectory, and why it ended early (None when it did not)."""
    scenario = case.scenario
    plant, sensors, recorder, grade = _loop_parts(case, cyc)
    n_steps = cyc.steps
    n = scenario.controller.horizon_steps
    state = plant.initial_state(scenario)
    ref_pos = cyc.ref_position_m
    error: str | None = None
    for t in range(n_steps + 1):
        recorder.state(t, t * cyc.dt_s, ref_pos[t], cyc.speed_mps[t], state, grade[t])
        soc_seen, speed_seen = sensors.measure(t, state.soc, state.speed_mps)
        recorder.measured(t, (soc_seen, speed_seen))
        if t == n_steps:
            recorder.end(t)
            break
        obs = _observation(cyc, preview, t, n, state, (soc_seen, speed_seen))
        weights = policy.weights_at(t, obs)
        if weights != ctrl.weights:
            ctrl.set_weights(weights)
        decision = ctrl.step(obs)
        try:
            state, rec = plant.step(
                state, decision.accel_mps2, decision.battery_power_kw, float(grade[t]), decision.engine_on
            )
        except (ValueError, ArithmeticError) as exc:  # a physics failure ends the run, recorded
            error = f"plant failed at t={t}: {exc}"
            recorder.end(t, "plant_error")
            break
        recorder.step(
            t,
            rec,
            accel_cmd_mps2=decision.accel_mps2,
            status=decision.status,
            solve_time_s=decision.solve_time_s,
            iterations=decision.iterations,
            fallback=decision.fallback,
            weights=weights.as_tuple(),
        )
        if on_step is not None:
            on_step(t, obs, decision, rec)
        if progress is not None:
            progress(t + 1, n_steps)
    return recorder.frame(), error


def _observation(
    cyc: Cycle, preview: Preview, t: int, n: int, state: PlantState, measured: tuple[float, float]
) -> Observation:
    """What the controller sees at step t: the measured (SOC, speed), the plant's position and engine, the reference
    as ``preview`` predicts it."""
    soc, speed = measured
    e_on, e_steps, e_kw = state.engine_on, state.engine_steps, state.engine_power_kw
    return observation_at(cyc, t, n, speed, state.position_m, soc, e_on, e_steps, e_kw, preview)


def _loop_parts(case: Case, cyc: Cycle) -> tuple[Plant, Sensors, TrajectoryRecorder, np.ndarray]:
    """The plant (the case's truth), what the controller measures, the recorder and the grade the plant drives."""
    scenario = case.scenario
    sensors = Sensors(scenario.measurement, cyc.steps + 1, cyc.dt_s)
    recorder = TrajectoryRecorder(
        cyc.steps, case.powertrain.genset_response.trajectory_columns, sensors.trajectory_columns
    )
    return Plant(case.truth), sensors, recorder, plant_grade(cyc.grade, cyc.dt_s, scenario.plant)


def _weights_in_force(policy: WeightPolicy, traj: pd.DataFrame) -> dict[str, Any]:
    """Where the weights changed during the run (a schedule), what was in force instead of the scenario's."""
    if isinstance(policy, FixedWeights):
        return {}
    inputs = traj.iloc[:-1]
    return {
        "weights": None,
        "weight_policy": policy.to_dict() if hasattr(policy, "to_dict") else repr(policy),
        "weights_mean": {k: float(inputs[k].mean()) for k in ("alpha1", "alpha2", "alpha3")},
    }
