"""The engine's on/off sequences over the horizon, costed on the controller's own problem.

The controller's own problem at a state is the convex horizon QP of its last solve there (its parameter values and
linearisation, ``MompcController.last_problem``) with the engine power bounded by P_max e_k, plus what the QP's
terms leave to the on/off choice (``ObjectiveSet.engine_step_costs``): per step the engine runs, its fuel at the
plan's engine power less the QP's fuel term there (the idle fuel, for an affine map), and the start fuel per start
(e_{-1} the measured engine state). :class:`PatternCoster` solves and costs it at any sequence (each QP by a DAQP
workspace of its own, costed by the cvxpy objective at the solution; an infeasible sequence costs inf).

:class:`EnumeratingController` decides the on/off by enumeration (every sequence the minimum times allow, 2^N
QPs a step): the exact on/off of the controller's own problem, a reference for the DP-planned controller
(``control.engine_planner``), far too slow for sweeps (about a second a step at N = 10).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.backends import make_solver
from pareto_shev.control.interface import Decision, Observation
from pareto_shev.control.mompc import MompcController
from pareto_shev.errors import ConfigError
from pareto_shev.model.powertrain import EngineRule
from pareto_shev.model.scenario_powertrain import Case


def allowed_patterns(rule: EngineRule, dt_s: float, n: int, was_on: bool, steps_in_state: int) -> list[tuple[int, ...]]:
    """Every e_0..e_{n-1} in {0, 1}^n the engine rule's minimum times allow after e_{-1} = ``was_on`` held for
    ``steps_in_state`` steps (the plant's ``decide`` without forced starts)."""
    out = []
    for pattern in itertools.product((0, 1), repeat=n):
        on, steps, ok = was_on, steps_in_state, True
        for e in pattern:
            now, _, _ = rule.decide(on, steps, bool(e), False, dt_s)
            if now != bool(e):
                ok = False
                break
            steps = steps + 1 if now == on else 1
            on = now
        if ok:
            out.append(pattern)
    return out


def starts_of(pattern: tuple[int, ...], was_on: bool) -> int:
    """Off-to-on switches of ``pattern`` after e_{-1} = ``was_on``."""
    previous = np.concatenate(([1 if was_on else 0], pattern[:-1]))
    return int(np.sum((np.asarray(pattern) == 1) & (previous == 0)))


def engine_costs(ctrl: MompcController, values: dict, pe_bar: np.ndarray) -> tuple[np.ndarray, float]:
    """The objective set's (per-step cost of running the engine, cost of a start) at ``values``.

    Raises
    ------
    ConfigError
        When its horizon cost has no on/off terms.
    """
    on_cost, start_cost = ctrl.objectives.engine_step_costs(values, ctrl.scenario, ctrl.pt, pe_bar)
    if on_cost is None:
        raise ConfigError(f"controller.objectives = {ctrl.scenario.controller.objectives!r}: its horizon cost has no "
                          "on/off terms, so no on/off sequence can be costed (the energy set has them)")  # fmt: skip
    return np.asarray(on_cost, dtype=float), float(start_cost)


class PatternCoster:
    """The controller's own problem at one state, costed at any on/off sequence (module docstring).

    Parameters
    ----------
    ctrl, obs
        The controller right after its step at ``obs`` (its last problem is the one costed).
    solver
        The horizon solver to use (default: a new dense one; any ``control.solvers.HorizonSolver``).
    cold
        Reset the solver before every sequence (no warm start from the one solved before).
    terminal
        ``terminal(z, pattern)``: a cost added to a sequence's (a terminal value; default none).
    """

    def __init__(self, ctrl: MompcController, obs: Observation, solver: object | None = None,
                 cold: bool = True, terminal: Callable[[np.ndarray, tuple[int, ...]], float] | None = None,
                 ) -> None:  # fmt: skip
        self.ctrl, self.obs = ctrl, obs
        self.values, bar = ctrl.last_problem()
        pt = ctrl.pt
        pe_bar = np.clip(bar["pe"], 0.0, pt.genset.power_max_kw)
        self.on_cost, self.start_cost = engine_costs(ctrl, self.values, pe_bar)
        self.solver = solver if solver is not None else make_solver(ctrl.case, lambda: ctrl.hp, "dense")
        self.cold = cold
        self.terminal = terminal
        self.hp = ctrl.hp
        for name, param in self.hp.params.items():
            param.value = self.values[name]

    def solve(self, pattern: tuple[int, ...]) -> tuple[float, np.ndarray | None]:
        """(cost, the solution) at ``pattern``; (inf, None) where its QP has no solution."""
        values = dict(self.values)
        values["pe_hi"] = self.ctrl.pt.genset.power_max_kw * np.asarray(pattern, dtype=float)
        if self.cold:  # no warm start: a sequence's cost does not depend on the order they are solved in
            self.solver.reset()
        result = self.solver.solve(values)
        if not result.ok:
            return math.inf, None
        self.hp.params["pe_hi"].value = values["pe_hi"]
        self.hp.z.value = result.z
        qp = float(self.hp.problem.objective.value)
        extra = float(self.on_cost @ np.asarray(pattern, dtype=float))
        if self.terminal is not None:
            extra += self.terminal(result.z, pattern)
        return qp + extra + self.start_cost * starts_of(pattern, self.obs.engine_on), result.z


class _FixedPattern:
    """A planner that holds one sequence for a step (``EnumeratingController``)."""

    def __init__(self, pattern: tuple[int, ...]) -> None:
        self.pattern = np.asarray(pattern, dtype=float)

    def apply(self, values: dict, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        values["pe_hi"] = power_max_kw * self.pattern
        return bool(self.pattern[0] > 0.5)

    def release(self, values: dict, power_max_kw: float) -> bool:
        return False


class EnumeratingController(MompcController):
    """The MOMPC whose on/off is the enumerated optimum of its own problem at every step (module docstring).

    Each step solves at the DP planner's sequence first (its linearisation is the one every sequence is costed
    at), then, when another sequence costs less, solves again at that one from the same previous plan.

    Parameters
    ----------
    subject, backend
        As :class:`MompcController`.
    terminal_engine_value
        Add to each sequence's cost the start-stop DP's value of the engine's state at the horizon's end,
        w2 (V(SOC_N, on) - V(SOC_N, off)) e_{N-1} (between minus a start's fuel and 0: running at the end may save
        a later start), V the planner's cost-to-go at step t + N and SOC_N the sequence's own prediction.
    """

    _enumerator: object | None = None

    def __init__(self, subject: Scenario | Case, backend: str | None = None, terminal_engine_value: bool = False,
                 ) -> None:  # fmt: skip
        super().__init__(subject, backend)
        self.terminal_engine_value = terminal_engine_value

    def _terminal(self, obs: Observation) -> Callable[[np.ndarray, tuple[int, ...]], float] | None:
        """The engine-state terminal value of a solution z at ``obs`` (None when not asked for)."""
        if not self.terminal_engine_value:
            return None
        policy = self.planner.policy
        st, soc_slice, w2 = policy.states, self.slices["soc"], self._values["w2"]
        k = min(obs.t + self.n, policy.cost_to_go.shape[1] - 1)
        on_row, off_row = policy.cost_to_go[st.on(st.m_on), k], policy.cost_to_go[st.off(st.m_off), k]

        def value(z: np.ndarray, pattern: tuple[int, ...]) -> float:
            if not pattern[-1]:
                return 0.0
            soc = float(z[soc_slice][-1])
            return w2 * float(np.interp(soc, policy.soc_grid, on_row) - np.interp(soc, policy.soc_grid, off_row))

        return value

    def step(self, obs: Observation) -> Decision:
        previous = self._plan
        decision = super().step(obs)
        if decision.fallback or decision.plan_engine_on is None:
            return decision
        applied = tuple(int(e > 0.5) for e in decision.plan_engine_on)
        if self._enumerator is None:
            self._enumerator = make_solver(self.case, lambda: self.hp, "dense")
        coster = PatternCoster(self, obs, self._enumerator, cold=False, terminal=self._terminal(obs))
        patterns = allowed_patterns(self.pt.engine, self.dt, self.n, obs.engine_on, obs.engine_steps)
        costs = {p: coster.solve(p)[0] for p in patterns}
        best = min(costs, key=costs.__getitem__)
        if costs[best] >= costs.get(applied, math.inf):
            return decision
        planner, self.planner, self._plan = self.planner, _FixedPattern(best), previous
        try:
            again = super().step(obs)
        finally:
            self.planner = planner
        return decision if again.fallback else again
