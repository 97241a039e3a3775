"""Which engine planner a run's controller gets (``control.engine.engine_planner``, ``control.engine.engine_miqp``)."""

from __future__ import annotations

from dataclasses import dataclass

from pareto_shev.cache import MemoryCache
from pareto_shev.control.engine.engine_miqp import MiqpEnginePlanner
from pareto_shev.control.engine.engine_planner import AlwaysOnPlanner, DpEnginePlanner, EnginePlanner, HorizonOnlyPlan
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.engine_rules import EngineRule
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import UNKNOWN_TO_CONTROLLER, Case, content_parts

PLANNERS: MemoryCache[DpEnginePlanner] = MemoryCache("engine-planner", size=8)
"""Planners of this process, keyed by the scenario's content but its weights, and the cycle's samples: the runs of
a sweep that differ in their weights share one DP."""


def engine_planner(case: Case, cycle: Cycle | None) -> EnginePlanner:
    """The planner for the powertrain's engine rule: always on for an engine of one state; for one that may stop,
    the on/off as binaries of the horizon QP (``control.engine.engine_miqp``) where ``controller.engine_onoff`` says so
    (by default where the objective set prices the on/off), else the DP's plan on ``cycle``. ``cycle`` None: the
    controller knows nothing beyond its horizon (``control.preview``): the MIQP valued without the cycle."""
    return case.powertrain.engine.choose(_Planners(case, cycle))


@dataclass(frozen=True)
class _Planners:
    """The planner for each way the engine may behave (``engine_rules.RuleCases``)."""

    case: Case
    cycle: Cycle | None

    def always_on(self) -> EnginePlanner:
        return AlwaysOnPlanner()  # nothing to decide

    def may_stop(self, rule: EngineRule) -> EnginePlanner:
        case, cycle = self.case, self.cycle
        if cycle is None:  # nothing known beyond the horizon (control.preview)
            if onoff_method(case) != "miqp":
                raise ConfigError(
                    "controller.engine_onoff: 'dp-plan' plans the on/off on the cycle's future, which controller."
                    f"preview = {case.scenario.controller.preview!r} does not know (use 'miqp' or 'auto')"
                )
            return MiqpEnginePlanner(case, HorizonOnlyPlan(case))
        parts = content_parts(case, exclude=("weights", *UNKNOWN_TO_CONTROLLER))
        key = PLANNERS.key(parts, cycle.speed_mps, cycle.grade, cycle.dt_s)
        planned = PLANNERS.get_or_build(key, lambda: DpEnginePlanner(case, cycle))
        if onoff_method(case) == "miqp":
            return MiqpEnginePlanner(case, planned)
        return planned


def onoff_method(case: Case) -> str:
    """ "miqp" or "dp-plan": ``controller.engine_onoff``, "auto" resolved (the MIQP where the objective set's horizon
    cost has on/off terms).

    Raises
    ------
    ConfigError
        "miqp" asked for an objective set whose horizon cost has no on/off terms.
    """
    c = case.scenario.controller
    priced = objective_set(c.objectives).prices_onoff
    if c.engine_onoff == "miqp" and not priced:
        raise ConfigError(
            f"controller.engine_onoff = 'miqp': the {c.objectives!r} objective set's horizon cost has no "
            "on/off terms (use 'dp-plan' or 'auto')"
        )
    if c.engine_onoff == "auto":
        return "miqp" if priced else "dp-plan"
    return c.engine_onoff
