"""The weighted-sum MOMPC (problem P2), convexified by sequential convex programming.

P2 is not convex: wheel power F_t v is bilinear in acceleration and speed, the battery current
is a nonlinear equality in battery power, and the drivetrain efficiency is piecewise. Each step:

1. Linearise around the previous plan shifted by one step, with the measured state at k = 0:
   wheel power and traction force to first order in (u, v); the battery current
   I_b(P_b) to first order in P_b; the piecewise drivetrain map by the branch the
   linearisation point lies on (traction 1/(eta eta_m), regeneration eta eta_m, or friction
   when regeneration would exceed the battery's charge limit, where the electric side absorbs
   exactly that limit and friction the rest). The current box is exact: it is the box
   P_b(I_min) <= P_b <= P_b(I_max), since P_b(I) is increasing.
2. Solve the convex QP (``controller.backend``: by default "dense", DAQP on the condensed QP,
   ``control.solvers.condensed_qp``; "fast" and "cvxpy" use Clarabel), then re-linearise around the new plan and
   solve again while the plan's accelerations move by more than ``sqp_tolerance_mps2`` (at most
   ``sqp_iterations`` solves).

Because the electric balance is an equality on its branch, friction can never be used to
throw battery energy away: it exists only on the branch where regeneration is saturated.
"""

from __future__ import annotations

import math
import time

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.engine.engine_choice import engine_planner
from pareto_shev.control.engine.engine_planner import AlwaysOnPlanner, EnginePlanner
from pareto_shev.control.horizon import step_layout as sl
from pareto_shev.control.horizon.horizon_problem import HorizonProblem, block_slices, build_horizon_problem, step_blocks
from pareto_shev.control.interface import Decision, Observation
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.control.solvers.backends import make_solver
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.components.vehicle import speed_factor, wheel_power_and_gradient
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import Case, resolve_case

FRICTION_MARGIN_KW = 0.05
"""A planned electric power within this of the charge limit counts as saturated regeneration."""


class MompcController:
    """Receding-horizon solver of the convexified P2 for one scenario.

    The cvxpy problem is built on first use and compiled once per scenario (the dense backend finds
    its compiled structure by the scenario, on disk too, and may never build it); each call of
    :meth:`step` only sets parameter values and re-solves.

    Parameters
    ----------
    subject
        The scenario, or the case resolved from it (powertrain, objective set, engine rule); its
        ``weights`` are the initial weights.
    backend
        "dense", "fast" or "cvxpy"; default ``scenario.controller.backend``.
    """

    def __init__(self, subject: Scenario | Case, backend: str | None = None) -> None:
        self.case = case = resolve_case(subject)
        self.scenario = scenario = case.scenario
        c = scenario.controller
        self.n = c.horizon_steps
        self._after_first = (np.arange(self.n) > 0).astype(float)  # the steps whose starting SOC is predicted
        self.dt = c.dt_s
        self.kappa = speed_factor(c.wheel_power_speed, c.dt_s)
        self.pt = case.powertrain
        self._gear = self.pt.motor_speed_radps(1.0)  # motor speed per vehicle speed [rad/s per m/s]
        self.objectives = objective_set(c.objectives)
        self.objectives.check(scenario)  # fails early, naming the field (the energy set without a price)
        self.pb_min, self.pb_max = self.pt.battery.qp_power_box_kw()
        self._hp: HorizonProblem | None = None
        self.solver = make_solver(case, lambda: self.hp, backend or c.backend)
        self.slices = block_slices(self.n)
        self._values = sl.new_step_values(step_blocks(case), self.n)
        self.set_weights(scenario.weights)
        self._plan: dict[str, np.ndarray] | None = None  # u, pb, pe at k = 0..N-1; v, soc at k = 0..N
        self.linearised_at: dict[str, np.ndarray] = {}
        self.planner: EnginePlanner = AlwaysOnPlanner()
        self.pt.engine.open_horizon(self._values, self.pt.genset.power_max_kw)  # open until a run is prepared

    @property
    def hp(self) -> HorizonProblem:
        """The cvxpy horizon problem (built on first use)."""
        if self._hp is None:
            self._hp = build_horizon_problem(self.case)
        return self._hp

    def last_problem(self) -> tuple[StepValues, dict[str, np.ndarray]]:
        """Copies of the horizon problem's step values at the last solve and of the plan it was linearised at
        (u, v, P_b, P_e, SOC): the controller's own problem, for a check to solve again (``studies``)."""
        return self._values.copy(), {k: np.array(v, copy=True) for k, v in self.linearised_at.items()}

    # --- parameters -------------------------------------------------------------------------
    def set_weights(self, weights: Weights) -> None:
        """Set the weights in force from the next solve on (no recompilation)."""
        self.objectives.set_weights(self._values, weights, self.scenario)
        self.weights = weights

    def reset(self) -> None:
        """Forget the previous plan (start of a new run)."""
        self._plan = None
        self.solver.reset()

    def prepare(self, case: Case, cycle: Cycle | None) -> None:
        """The engine planner of the run (``control.engine.engine_planner``: the start-stop DP on its reference
        cycle; ``cycle`` None where the controller knows nothing beyond its horizon)."""
        self.planner = engine_planner(case, cycle)

    def _linearisation_point(self, obs: Observation) -> dict[str, np.ndarray]:
        """u, v (at the start of each step), P_b, P_e, SOC along the previous plan shifted by one step."""
        n, plan = self.n, self._plan
        if plan is None:
            u_bar = np.diff(obs.ref_speed_mps) / self.dt
            v_bar = np.concatenate(([obs.speed_mps], np.maximum(0.0, obs.speed_mps + np.cumsum(u_bar[:-1]) * self.dt)))
            return {
                "u": u_bar,
                "v": v_bar,
                "pb": np.zeros(n),
                "pe": np.zeros(n),
                "soc": np.full(n, obs.soc),
                "soc_end": np.array(obs.soc),
            }
        return {
            "u": np.concatenate((plan["u"][1:], plan["u"][-1:])),
            "v": np.concatenate(([obs.speed_mps], plan["v"][2:], plan["v"][-1:]))[:n],
            "pb": np.concatenate((plan["pb"][1:], plan["pb"][-1:])),
            "pe": np.concatenate((plan["pe"][1:], plan["pe"][-1:])),
            "soc": np.concatenate(([obs.soc], plan["soc"][2:], plan["soc"][-1:]))[:n],
            "soc_end": np.array(plan["soc"][-1]),
        }

    def _set_linearisation(self, obs: Observation, bar: dict[str, np.ndarray]) -> None:
        self.linearised_at = bar
        pt, vals = self.pt, self._values
        u_bar, v_bar = bar["u"], bar["v"]
        vd = obs.ref_speed_mps
        c0 = pt.road_load.constant_n(obs.grade[: self.n])
        power, dp_du, dp_dv, force, df_du, df_dv = wheel_power_and_gradient(pt.road_load, u_bar, v_bar, c0, self.kappa)
        # The speed enters as v = ev + v_d at k >= 1 and is the measured speed at k = 0.
        v_ref = vd[: self.n].copy()
        v_ref[0] = obs.speed_mps
        wheel0 = power - dp_du * u_bar - dp_dv * v_bar + dp_dv * v_ref  # P_w = wheel0 + dp_du u + dp_dv ev [W]
        speed = pt.motor_speed_radps(v_bar + self.kappa * u_bar)  # a mapped motor's lines are tangents there
        lines = pt.plan_lines(power, speed)
        gear = self._gear  # w = gear (v + kappa u): its change from the plan in (u, ev)
        dspeed = (gear * (v_ref - v_bar - self.kappa * u_bar), gear * self.kappa, gear)
        self.objectives.line_values(vals, lines, (wheel0, dp_du, dp_dv), dspeed, power, self.pb_min, FRICTION_MARGIN_KW)
        vals[sl.FORCE_0] = (force - df_du * u_bar - df_dv * v_bar + df_dv * v_ref) / 1000.0
        vals[sl.FORCE_U] = df_du / 1000.0
        vals[sl.FORCE_V] = df_dv / 1000.0
        pb_bar = np.clip(bar["pb"], self.pb_min, self.pb_max)
        soc_bar = bar["soc"]
        current, i1, curvature, soc_slope = pt.battery.current_terms(pb_bar, soc_bar)
        slope = soc_slope * self._after_first  # from k = 1 on: the SOC at k = 0 is measured (soc_bar[0] is it)
        vals[sl.CURRENT_PB] = i1
        vals[sl.CURRENT_SOC] = slope
        vals[sl.CURRENT_0] = current - i1 * pb_bar - slope * soc_bar
        vals[sl.PLAN_CURRENT] = current
        pe_bar = np.clip(bar["pe"], 0.0, pt.genset.power_max_kw)
        self.objectives.set_terms(vals, self.scenario, pt, obs.soc, pb_bar, curvature, pe_bar)

    def _set_observation(self, obs: Observation) -> None:
        vals, vd = self._values, obs.ref_speed_mps
        vals[sl.SPEED_ERROR_0] = obs.speed_mps - vd[0]
        vals[sl.DISTANCE_ERROR_0] = obs.position_error_m
        vals[sl.SOC_0] = obs.soc
        vals[sl.REF_SPEED_CHANGE] = np.diff(vd)
        vals[sl.REF_SPEED_NEXT] = vd[1:]
        self.pt.genset_response.set_values(vals, obs.engine_power_kw, self.dt, self.pt.genset.power_max_kw)

    # --- the step -----------------------------------------------------------------------------
    def _sqp(self, obs: Observation) -> tuple[np.ndarray | None, str, float, int]:
        """The SQP iterations at the observed state: (the last solution or None, status, solver time, solves)."""
        bar = self._linearisation_point(obs)
        sl = self.slices
        solve_time = 0.0
        solved: np.ndarray | None = None
        status = solved_status = "not_run"
        iterations = 0
        for _ in range(self.scenario.controller.sqp_iterations):
            self._set_linearisation(obs, bar)
            t0 = time.perf_counter()
            result = self.planner.solve(self.solver, self._values, obs, bar)
            solve_time += time.perf_counter() - t0
            iterations += 1
            status = result.status
            if not result.ok:
                break
            solved, solved_status = result.z, result.status
            u_new = solved[sl["u"]]
            moved = float(np.max(np.abs(u_new - bar["u"])))
            bar = {
                "u": u_new,
                "v": np.concatenate(([obs.speed_mps], solved[sl["ev"]][:-1] + obs.ref_speed_mps[1 : self.n])),
                "pb": solved[sl["pb"]],
                "pe": solved[sl["pe"]],
                "soc": np.concatenate(([obs.soc], solved[sl["soc"]][:-1])),
                "soc_end": np.array(solved[sl["soc"]][-1]),
            }
            if moved <= self.scenario.controller.sqp_tolerance_mps2:
                break
        return solved, (status if solved is None else solved_status), solve_time, iterations

    def step(self, obs: Observation) -> Decision:
        """Solve P2 at the observed state and return the first move of the plan."""
        self._set_observation(obs)
        engine_on = self.planner.apply(self._values, obs, self.n, self.pt.genset.power_max_kw)
        solved, status, solve_time, iterations = self._sqp(obs)
        if solved is None and self.planner.release(self._values, self.pt.genset.power_max_kw):
            engine_on = True  # the planned stop made the horizon infeasible here: the engine may run
            solved, status, more_time, more = self._sqp(obs)
            solve_time, iterations = solve_time + more_time, iterations + more
        sl = self.slices
        if solved is None:
            return self._fallback(status, solve_time, iterations, obs)
        engine_on = self.pt.engine.solved_on(self._values, engine_on)  # the sequence solved (an MIQP's, in the solve)
        self._plan = {
            "u": solved[sl["u"]].copy(),
            "v": np.concatenate(([obs.speed_mps], solved[sl["ev"]] + obs.ref_speed_mps[1:])),
            "pb": solved[sl["pb"]].copy(),
            "pe": solved[sl["pe"]].copy(),
            "soc": np.concatenate(([obs.soc], solved[sl["soc"]])),
        }
        return Decision(
            accel_mps2=float(self._plan["u"][0]),
            battery_power_kw=float(self._plan["pb"][0]),
            engine_power_kw=float(solved[sl["pe"]][0]),
            status=status,  # "optimal", or what the engine planner says of how it got there
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=False,
            plan_accel=self._plan["u"],
            plan_battery_kw=self._plan["pb"],
            engine_on=engine_on,
            plan_engine_on=self.pt.engine.planned_on(self._values),
        )

    def _fallback(self, status: str, solve_time: float, iterations: int, obs: Observation) -> Decision:
        """Apply the previous plan shifted by one step (the paper's feasible u~)."""
        n, plan = self.n, self._plan
        if plan is None:  # no plan yet: hold the speed, the battery idle
            plan = {
                "u": np.zeros(n),
                "pb": np.zeros(n),
                "pe": np.zeros(n),
                "v": np.full(n + 1, obs.speed_mps),
                "soc": np.full(n + 1, obs.soc),
            }
        else:
            plan = {
                "u": np.concatenate((plan["u"][1:], [0.0])),
                "pb": np.concatenate((plan["pb"][1:], plan["pb"][-1:])),
                "pe": np.concatenate((plan["pe"][1:], plan["pe"][-1:])),
                "v": np.concatenate((plan["v"][1:], plan["v"][-1:])),
                "soc": np.concatenate((plan["soc"][1:], plan["soc"][-1:])),
            }
        self._plan = plan
        u, pb = plan["u"], plan["pb"]
        accel = float(u[0]) if math.isfinite(u[0]) else 0.0
        return Decision(
            accel_mps2=accel,
            battery_power_kw=float(pb[0]),
            engine_power_kw=math.nan,
            status=status,
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=True,
            plan_accel=u,
            plan_battery_kw=pb,
        )
