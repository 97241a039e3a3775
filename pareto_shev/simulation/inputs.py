"""Turning user input into what a run needs: the scenario (defaults, file, options) and its cycle."""

from __future__ import annotations

import warnings
from pathlib import Path

from pareto_shev.config.scenario import Scenario, load_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.dp.engine_dp import check_engine_states
from pareto_shev.control.engine.engine_planner import PLANNER_DP
from pareto_shev.model.cycles import Cycle, check_speed_limit, load_cycle
from pareto_shev.model.plant_truth import grade_from_file, plant_grade
from pareto_shev.model.scenario_powertrain import Case, resolve_case


def build_scenario(
    scenario_file: str | Path | None = None,
    *,
    cycle: str | None = None,
    weights: str | Weights | None = None,
    duration_s: float | None = None,
    powertrain: str | None = None,
) -> Scenario:
    """The paper's scenario, overridden by a TOML file and then by explicit arguments.

    The powertrain and the cycle are loaded once here so that a bad name or file fails before any work starts.
    """
    sc = load_scenario(scenario_file)
    changes: dict = {}
    if powertrain is not None:
        changes["powertrain"] = powertrain
    if cycle is not None:
        changes["cycle"] = cycle
    if weights is not None:
        changes["weights"] = Weights.parse(weights) if isinstance(weights, str) else weights
    if duration_s is not None:
        changes["duration_s"] = float(duration_s)
    sc = sc.replace(**changes) if changes else sc
    prepare_cycle(resolve_case(sc))
    c = sc.controller
    for name, _ in c.objective_settings:
        if name != c.objectives:  # kept (a scenario may carry them for another run), but this run ignores them
            warnings.warn(
                f"controller.{name}: the {name!r} objective set's settings are ignored: "
                f"controller.objectives is {c.objectives!r}",
                stacklevel=2,
            )
    return sc


def prepare_cycle(subject: Scenario | Case, cycle: Cycle | None = None) -> Cycle:
    """The scenario's cycle (or ``cycle``), resampled to dt and truncated to ``duration_s``.

    Raises
    ------
    CycleError
        When the cycle asks more than the powertrain's top speed (naming the row), unless the scenario's
        ``drive_overspeed_cycle`` is set.
    """
    case = resolve_case(subject)
    scenario = case.scenario
    cyc = cycle if cycle is not None else load_cycle(scenario.cycle)
    cyc = cyc.resampled(scenario.controller.dt_s).truncated(scenario.duration_s)
    if not scenario.drive_overspeed_cycle:
        check_speed_limit(cyc, case.powertrain.speed_limit_mps)
    soc_points = max(case.powertrain.genset.convex_fuel().dp_grid_points[0], PLANNER_DP.soc_points)
    check_engine_states(case.powertrain, scenario.controller.dt_s, len(cyc.speed_mps) - 1, soc_points)
    if scenario.plant.grade_file:  # a bad grade file fails here, before any step
        grade_from_file(scenario.plant.grade_file, len(cyc.grade), cyc.dt_s)
    return cyc


def plant_cycle(subject: Scenario | Case, cycle: Cycle | None = None) -> Cycle:
    """The scenario's cycle as the plant drives it: :func:`prepare_cycle`'s, its grade the plant's
    (``model.plant_truth.plant_grade``: the cycle's unless ``[plant]`` adds a seeded grade or gives a file's)."""
    case = resolve_case(subject)
    cyc = prepare_cycle(case, cycle)
    grade = plant_grade(cyc.grade, cyc.dt_s, case.scenario.plant)
    return cyc if grade is cyc.grade else Cycle(cyc.name, cyc.dt_s, cyc.speed_mps, grade)
