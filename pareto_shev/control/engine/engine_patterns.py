"""The engine's on/off sequences over the horizon, costed on the controller's own problem.

The controller's own problem at a state is the convex horizon QP of its last solve there (its parameter values and
linearisation, ``MompcController.last_problem``) with the engine power bounded by P_max e_k, plus what the QP's
terms leave to the on/off choice (``ObjectiveSet.engine_step_costs``): per step the engine runs, its fuel at the
plan's engine power less the QP's fuel term there (the idle fuel, for an affine map), and the start fuel per start
(e_{-1} the measured engine state), and the value of the engine's state at the horizon's end the controller's
solve carried (``ENGINE_TERMINAL`` on e_{N-1}: the MIQP's, ``control.engine.engine_miqp``; 0 for the DP's plan).
:class:`PatternCoster` solves and costs it at any sequence (each QP by a DAQP workspace of its own, costed by the
cvxpy objective at the solution; an infeasible sequence costs inf): the brute force the MIQP is checked against.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from pareto_shev.control.engine.engine_miqp import EngineTerms
from pareto_shev.control.interface import Observation
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.backends import make_solver
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.engine_rules import ENGINE_MAX, ENGINE_TERMINAL, EngineRule
from pareto_shev.model.components.step_blocks import StepValues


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


def engine_costs(ctrl: MompcController, values: StepValues, pe_bar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The objective set's (per-step cost of running the engine, per-step cost of a start) at ``values``.

    Raises
    ------
    ConfigError
        When its horizon cost has no on/off terms.
    """
    on_cost, start_cost = ctrl.objectives.engine_step_costs(values, ctrl.scenario, ctrl.pt, pe_bar)
    if on_cost is None:
        raise ConfigError(
            f"controller.objectives = {ctrl.scenario.controller.objectives!r}: its horizon cost has no "
            "on/off terms, so no on/off sequence can be costed (the shipped sets have them)"
        )
    on = np.asarray(on_cost, dtype=float)
    return on, np.broadcast_to(np.asarray(start_cost, dtype=float), on.shape).copy()


class PatternCoster:
    """The controller's own problem at one state, costed at any on/off sequence (module docstring).

    Parameters
    ----------
    ctrl, obs
        The controller right after its step at ``obs`` (its last problem is the one costed).
    solver
        The horizon solver to use (default: a new dense one; any ``control.solvers.solvers.HorizonSolver``).
    cold
        Reset the solver before every sequence (no warm start from the one solved before).
    """

    def __init__(
        self, ctrl: MompcController, obs: Observation, solver: object | None = None, cold: bool = True
    ) -> None:
        self.ctrl, self.obs = ctrl, obs
        self.values, bar = ctrl.last_problem()
        pt = ctrl.pt
        pe_bar = np.clip(bar["pe"], 0.0, pt.genset.power_max_kw)
        self.on_cost, self.start_cost = engine_costs(ctrl, self.values, pe_bar)
        rule, dt = pt.engine, ctrl.scenario.controller.dt_s
        self.terms = EngineTerms(
            self.on_cost,
            self.start_cost,
            float(self.values[ENGINE_TERMINAL]),
            obs.engine_on,
            obs.engine_steps,
            rule.min_on_steps(dt),
            rule.min_off_steps(dt),
            pt.genset.power_max_kw,
            rule.power_min_kw,
        )
        self.solver = solver if solver is not None else make_solver(ctrl.case, lambda: ctrl.hp, "dense")
        self.cold = cold
        self.hp = ctrl.hp
        for block, param in self.hp.params.items():
            param.value = self.values[block]

    def solve(self, pattern: tuple[int, ...]) -> tuple[float, np.ndarray | None]:
        """(cost, the solution) at ``pattern``; (inf, None) where its QP has no solution."""
        values = self.values.copy()
        values[ENGINE_MAX] = self.ctrl.pt.genset.power_max_kw * np.asarray(pattern, dtype=float)
        if self.cold:  # no warm start: a sequence's cost does not depend on the order they are solved in
            self.solver.reset()
        result = self.solver.solve(values)
        if not result.ok:
            return math.inf, None
        self.hp.params[ENGINE_MAX].value = values[ENGINE_MAX]
        self.hp.z.value = result.z
        qp = float(self.hp.problem.objective.value)
        return qp + self.terms.cost(np.asarray(pattern, dtype=float)), result.z
