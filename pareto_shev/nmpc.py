"""An exact nonlinear MPC (the original nonconvex P2 solved by IPOPT every step), as an alternative
controller for the closed loop: the reference against which the convexified controller's closed-loop
result can be judged. Needs the ``[nlp]`` extra (casadi).

It has the same interface as :class:`~pareto_shev.controller.MompcController` (``reset``,
``set_weights``, ``weights``, ``step``), so ``simulate(scenario, controller=ExactNmpcController(scenario))``
runs it. Each step is warm-started from the previous plan shifted by one step.
"""

from __future__ import annotations

import numpy as np

from pareto_shev.controller import Decision, Observation
from pareto_shev.nlp import ExactHorizonProblem
from pareto_shev.params import Scenario
from pareto_shev.weights import Weights


class ExactNmpcController:
    """IPOPT on the exact horizon problem at every step (warm-started, fallback on failure)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.problem = ExactHorizonProblem(scenario)
        self.n = scenario.controller.horizon_steps
        self.weights = scenario.weights
        self.reset()

    def reset(self) -> None:
        self._plan: tuple[np.ndarray, np.ndarray] | None = None

    def set_weights(self, weights: Weights) -> None:
        self.weights = weights

    def step(self, obs: Observation) -> Decision:
        par = self.problem.parameters(obs, self.weights)
        if self._plan is None:
            start = (np.diff(obs.ref_speed_mps) / self.scenario.controller.dt_s, np.zeros(self.n))
        else:
            u, pb = self._plan
            start = (np.concatenate([u[1:], u[-1:]]), np.concatenate([pb[1:], pb[-1:]]))
        sol = self.problem.solve(par, [start])
        if not np.isfinite(sol.cost):
            u, pb = start
            self._plan = (u, pb)
            return Decision(float(u[0]), float(pb[0]), float("nan"), "ipopt_failed", sol.solve_time_s, 1, True, u, pb)
        self._plan = (sol.accel, sol.battery_kw)
        status = "optimal" if sol.success else "ipopt_feasible"
        return Decision(
            float(sol.accel[0]), float(sol.battery_kw[0]), float("nan"), status, sol.solve_time_s, 1, False,
            sol.accel, sol.battery_kw,
        )  # fmt: skip
