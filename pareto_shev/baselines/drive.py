"""Driving a known speed trace on the exact plant with a rule for the power split: what every baseline
(the thermostat and ECMS of ``baselines.rules``, the DP of ``baselines.dp``) shares. Each returns the
closed loop's :class:`~pareto_shev.simulation.closed_loop.RunResult`.

Each drives a given speed trace (by default the cycle itself, tracked exactly: accel(t) =
(v(t+1) - v(t)) / dt) and decide only the power split, through the plant's power manager
(the engine takes demand - P_b,cmd within its limits, the battery the rest, friction any braking
surplus). Their trajectories have the same columns as a closed-loop run.
"""

from __future__ import annotations

from collections.abc import Callable

import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.plant import Plant, PlantState
from pareto_shev.model.plant_truth import plant_grade
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.model.speed_trace import SpeedTrace
from pareto_shev.simulation.closed_loop import RunResult
from pareto_shev.simulation.evaluation import evaluate
from pareto_shev.simulation.inputs import prepare_cycle
from pareto_shev.simulation.objectives import closed_loop_summary
from pareto_shev.simulation.recording import TrajectoryRecorder

BatteryDecision = Callable[[int, float, float, bool], tuple[float, bool]]
"""(t, soc, electric demand [kW], engine on in the last step) -> (battery power command [kW], engine on)."""


def trace_from_cycle(scenario: Scenario, cycle: Cycle | None = None) -> SpeedTrace:
    cyc = prepare_cycle(scenario, cycle)
    return SpeedTrace(cyc.name, cyc.dt_s, cyc.speed_mps.copy(), cyc.grade.copy(), cyc)


def trace_from_trajectory(scenario: Scenario, trajectory: pd.DataFrame) -> SpeedTrace:
    """The speed a run actually drove (so a baseline moves exactly as that run did)."""
    cyc = prepare_cycle(scenario)
    n = len(trajectory)
    if n != len(cyc.speed_mps):
        raise ConfigError(f"trajectory: {n} rows do not match the scenario's cycle ({len(cyc.speed_mps)} samples)")
    return SpeedTrace(cyc.name, cyc.dt_s, trajectory.speed_mps.to_numpy(float), cyc.grade.copy(), cyc)


def drive(subject: Scenario | Case, trace: SpeedTrace, decide: BatteryDecision, label: str) -> RunResult:
    """Drive ``trace`` on the plant with battery commands from ``decide``."""
    case = resolve_case(subject)
    scenario = case.scenario
    plant = Plant(case.truth)  # a scenario's [plant] deviations drive the baselines too
    grade = plant_grade(trace.grade, trace.dt_s, scenario.plant)
    n = len(trace.speed_mps) - 1
    recorder = TrajectoryRecorder(n, case.powertrain.genset_response.trajectory_columns)
    ref_pos = trace.ref.ref_position_m
    start = plant.initial_state(scenario)
    state = PlantState(start.position_m, float(trace.speed_mps[0]), start.soc, start.engine_on, start.engine_steps)
    accel = trace.accel
    for t in range(n + 1):
        recorder.state(t, t * trace.dt_s, ref_pos[t], trace.ref.speed_mps[t], state, grade[t])
        if t == n:
            recorder.end(t)
            break
        demand = plant.electric_demand_kw(accel[t], state.speed_mps, grade[t])
        cmd, engine_on = decide(t, state.soc, demand, state.engine_on)
        state, rec = plant.step(state, accel[t], cmd, float(grade[t]), engine_on)
        recorder.step(t, rec, accel_cmd_mps2=accel[t], status=label)
    traj = recorder.frame()
    result = evaluate(
        case, RunResult(traj, closed_loop_summary(traj, case.truth, cycle_name=trace.name)), energy_kpi_on=False
    )
    result.summary["controller"] = label
    return result
