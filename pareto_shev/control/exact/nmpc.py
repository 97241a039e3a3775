"""An exact nonlinear MPC (the original nonconvex P2 solved by IPOPT every step), as an alternative
controller for the closed loop: the reference against which the convexified controller's closed-loop
result can be judged. Needs the ``[nlp]`` extra (casadi).

It has the same interface as :class:`~pareto_shev.control.mompc.MompcController` (``reset``,
``set_weights``, ``weights``, ``step``), so ``simulate(scenario, controller=ExactNmpcController(scenario))``
runs it. Each step is warm-started from the previous plan shifted by one step.
"""

from __future__ import annotations

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.exact.exact_problem import ExactHorizonProblem
from pareto_shev.control.interface import Decision, Observation
from pareto_shev.model.scenario_powertrain import Case, resolve_case


class ExactNmpcController:
    """IPOPT on the exact horizon problem at every step (warm-started, fallback on failure)."""

    def __init__(self, subject: Scenario | Case) -> None:
        case = resolve_case(subject)
        self.scenario = scenario = case.scenario
        self.problem = ExactHorizonProblem(case)
        self.n = scenario.controller.horizon_steps
        self.weights = scenario.weights
        self.reset()

    def reset(self) -> None:
        self._plan: tuple[np.ndarray, np.ndarray] | None = None

    def prepare(self, case, cycle) -> None:  # noqa: ANN001 - nothing to plan ahead
        return None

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
            return Decision(
                accel_mps2=float(u[0]),
                battery_power_kw=float(pb[0]),
                engine_power_kw=float("nan"),
                status="ipopt_failed",
                solve_time_s=sol.solve_time_s,
                iterations=1,
                fallback=True,
                plan_accel=u,
                plan_battery_kw=pb,
            )
        self._plan = (sol.accel, sol.battery_kw)
        status = "optimal" if sol.success else "ipopt_feasible"
        return Decision(
            accel_mps2=float(sol.accel[0]),
            battery_power_kw=float(sol.battery_kw[0]),
            engine_power_kw=float("nan"),
            status=status,
            solve_time_s=sol.solve_time_s,
            iterations=1,
            fallback=False,
            plan_accel=sol.accel,
            plan_battery_kw=sol.battery_kw,
        )
