"""Who decides the engine's on/off over the controller's horizon.

:class:`AlwaysOnPlanner` (an engine that cannot stop): on at every step, nothing to compute.
:class:`DpEnginePlanner` (an engine that may switch off): the engine-state DP (``control.dp.engine_dp``) on the
reference cycle made drivable, charge-sustaining to SOC_r, decides e_k for the horizon's steps from the measured
SOC and engine state (e_0 by its policy at the measured state, the later steps as its own run along the reference
has them); the horizon QP then optimises the powers with the engine power bounded by P_max e_k. Where a planned
stop makes the horizon problem infeasible (the run off the reference), the engine may run on every step.

This is an approximate method (``controller.engine_onoff = "dp-plan"``, or an objective set whose cost has no
on/off terms): the on/off pattern comes from the DP on the reference, not from the controller's own problem. Its
loss is bounded by the run's DP gap against the start-stop DP on its own trace (``dp_gap_pct``), measured in
docs/powertrain.md. The exact on/off of the controller's own problem, a mixed-integer QP: ``control.engine.engine_miqp``
(the default for both shipped sets; it uses this planner's DP for its terminal value). Which one a run gets:
``control.engine.engine_choice``.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from pareto_shev.control.dp.engine_dp import EngineDpPolicy
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.control.interface import Observation
from pareto_shev.control.solvers.solvers import HorizonSolver, SolveResult
from pareto_shev.model.components.engine_rules import ENGINE_MAX
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import Case

PLANNER_DP = DpSettings(soc_points=501, engine_points=61, soc_final_tolerance=0.002)
"""The planner's DP grid (the energy KPI's for a curved genset) and its end condition, the engine-state DP's own
(the final charge priced; with a window the plan on UDDS started the engine a second time at t = 1335 to end in
it, priced it starts once, and the runs came 0.2 to 2.2 g closer to the DP on their own traces)."""


class AlwaysOnPlanner:
    """The engine on at every step of the horizon."""

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        """Set the horizon's engine bounds for this step (nothing to set); whether the engine runs now."""
        return True

    def release(self, values: StepValues, power_max_kw: float) -> bool:
        """Lift the pattern (every step may run the engine) after a failed solve; whether anything changed."""
        return False

    def solve(self, solver: HorizonSolver, values: StepValues, obs: Observation, bar: dict) -> SolveResult:
        """One solve of the horizon problem at ``values`` (linearised at ``bar``): the QP as set."""
        return solver.solve(values)


class DpEnginePlanner:
    """The engine-state DP's on/off on the reference cycle (see module docstring)."""

    def __init__(self, case: Case, cycle: Cycle) -> None:
        from pareto_shev.model.speed_trace import check_drivable, drivable_trace

        scenario, pt = case.scenario, case.powertrain
        trace = drivable_trace(case, cycle)
        self.demand = check_drivable(case, trace)
        level = min(max(scenario.controller.soc_ref, pt.battery.soc_min + 0.01), pt.battery.soc_max - 0.01)
        policy = dp_backward(case, self.demand, dataclasses.replace(PLANNER_DP, soc_final=level))
        assert isinstance(policy, EngineDpPolicy)
        self.policy: EngineDpPolicy = policy
        self.pt = pt
        self.dt = scenario.controller.dt_s
        self.nominal = self._nominal(scenario.soc_initial, scenario.engine_on_initial)

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        """Set the engine's bound P_max e_k over the horizon; whether the engine runs now (e_0)."""
        e = self.pattern(obs, horizon)
        values[ENGINE_MAX] = power_max_kw * e
        return bool(e[0] > 0.5)

    def release(self, values: StepValues, power_max_kw: float) -> bool:
        """Every step may run the engine (after the pattern made the horizon problem infeasible)."""
        if np.all(values[ENGINE_MAX] >= power_max_kw):
            return False
        values[ENGINE_MAX] = np.full_like(values[ENGINE_MAX], power_max_kw)
        return True

    def solve(self, solver: HorizonSolver, values: StepValues, obs: Observation, bar: dict) -> SolveResult:
        """One solve of the horizon problem at ``values``: the QP at the planned sequence."""
        return solver.solve(values)

    def terminal_value(self, t: int, soc: float) -> float:
        """V(SOC, on) - V(SOC, off) at step ``t`` (clipped to the cycle) [g]: the DP's value of having the engine on
        rather than off there (between minus a start's fuel and 0)."""
        policy = self.policy
        st = policy.states
        k = min(t, policy.cost_to_go.shape[1] - 1)
        on, off = policy.cost_to_go[st.on(st.m_on), k], policy.cost_to_go[st.off(st.m_off), k]
        return float(np.interp(soc, policy.soc_grid, on) - np.interp(soc, policy.soc_grid, off))

    def pattern(self, obs: Observation, horizon: int) -> np.ndarray:
        """e_k (1 on, 0 off) for k = 0 .. horizon-1 from step ``obs.t``: e_0 by the DP's policy at the measured SOC
        and engine state, the rest as the DP's own run along the reference has it (one policy evaluation a step,
        not one per horizon step)."""
        st = self.policy.states
        state = st.on(obs.engine_steps) if obs.engine_on else st.off(obs.engine_steps)  # its age: minimum times
        last = len(self.demand) - 1
        t = min(obs.t, last)
        soc = min(max(obs.soc, self.pt.battery.soc_min), self.pt.battery.soc_max)
        out = self.nominal[np.minimum(np.arange(t, t + horizon), last)].astype(float)
        try:
            now, _, _, _ = self.policy.decide(t, soc, float(self.demand[t]), state)
            out[0] = 1.0 if st.is_on(now) else 0.0
        except Exception:  # noqa: BLE001 - off the DP's reachable set: the engine runs
            out[0] = 1.0
        return out

    def _nominal(self, soc: float, engine_on: bool) -> np.ndarray:
        """The DP's own engine states along the reference from the run's start (1 on, 0 off)."""
        st, b = self.policy.states, self.pt.battery
        state = st.on(st.m_on) if engine_on else st.off(st.m_off)
        out = np.ones(len(self.demand), dtype=bool)
        for t, demand in enumerate(self.demand):
            try:
                state, pb, _, _ = self.policy.decide(t, soc, float(demand), state)
            except Exception:  # noqa: BLE001 - off the reachable set: on from here
                break
            out[t] = st.is_on(state)
            soc = min(max(soc - float(b.current_a(pb, soc)) * self.dt / b.capacity_c, b.soc_min), b.soc_max)
        return out


class HorizonOnlyPlan:
    """What the start-stop MIQP (``control.engine.engine_miqp``) reads of a plan where the controller knows nothing
    beyond its horizon (``control.preview``): no sequence (where the MIQP has no solution every step may run the
    engine) and the value of ending the horizon with the engine on at half a start's fuel, the middle of the DP's
    range [-start fuel, 0]: as likely to need the engine again soon as not."""

    def __init__(self, case: Case) -> None:
        self.start_fuel_g = case.powertrain.engine.start_fuel_g

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        """Every step may run the engine."""
        values[ENGINE_MAX] = np.full_like(values[ENGINE_MAX], power_max_kw)
        return True

    def release(self, values: StepValues, power_max_kw: float) -> bool:
        """Nothing to lift: no step was planned off."""
        return False

    def terminal_value(self, t: int, soc: float) -> float:
        """V(on) - V(off) at the horizon's end as this plan values it [g]: minus half a start's fuel."""
        return -0.5 * self.start_fuel_g


class EngineTimePlan(Protocol):
    """What the start-stop MIQP reads of a plan: a sequence where it has no solution, a lifted pattern, and the value
    of the engine's state at the horizon's end (:class:`DpEnginePlanner`, :class:`HorizonOnlyPlan`)."""

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool: ...

    def release(self, values: StepValues, power_max_kw: float) -> bool: ...

    def terminal_value(self, t: int, soc: float) -> float: ...


class EnginePlanner(Protocol):
    """Who decides the engine's on/off over the horizon (module docstring)."""

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool: ...

    def release(self, values: StepValues, power_max_kw: float) -> bool: ...

    def solve(self, solver: HorizonSolver, values: StepValues, obs: Observation, bar: dict) -> SolveResult: ...
