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
2. Solve the convex QP (Clarabel), then re-linearise around the new plan and solve again while
   the plan's accelerations move by more than ``sqp_tolerance_mps2`` (at most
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
from pareto_shev.control.backends import make_solver
from pareto_shev.control.charge_price import charge_price_g_per_soc, current_curvature_a_per_kw2
from pareto_shev.control.horizon_problem import HorizonProblem, block_slices, build_horizon_problem, param_shapes
from pareto_shev.control.interface import Decision, Observation
from pareto_shev.model import battery as bat
from pareto_shev.model.vehicle import resistance_force_n, speed_factor, wheel_power_and_gradient

FRICTION_MARGIN_KW = 0.05
"""A planned electric power within this of the charge limit counts as saturated regeneration."""


class MompcController:
    """Receding-horizon solver of the convexified P2 for one scenario.

    The cvxpy problem is built on first use and compiled once per scenario (the dense backend finds
    its compiled structure by the scenario, on disk too, and may never build it); each call of
    :meth:`step` only sets parameter values and re-solves.

    Parameters
    ----------
    scenario
        Vehicle, powertrain and controller settings; ``scenario.weights`` are the initial weights.
    backend
        "dense", "fast" or "cvxpy"; default ``scenario.controller.backend``.
    """

    def __init__(self, scenario: Scenario, backend: str | None = None) -> None:
        self.scenario = scenario
        c = scenario.controller
        self.n = c.horizon_steps
        self.dt = c.dt_s
        self.kappa = speed_factor(c.wheel_power_speed, c.dt_s)
        veh = scenario.vehicle
        self.sigma_traction = 1.0 / (veh.driveline_efficiency * veh.motor_efficiency)
        if c.power_balance == "paper":
            self.sigma_regen = veh.driveline_efficiency / veh.motor_efficiency
        else:
            self.sigma_regen = veh.driveline_efficiency * veh.motor_efficiency
        self.pb_min = scenario.battery.power_min_kw
        self.energy = c.objectives == "energy"
        if self.energy:
            charge_price_g_per_soc(c, c.soc_ref)  # fails early, naming the field, when there is no price
            self._curvature = current_curvature_a_per_kw2(scenario.battery)
        self._hp: HorizonProblem | None = None
        self.solver = make_solver(scenario, lambda: self.hp, backend or c.backend)
        self.slices = block_slices(self.n)
        self._values = {name: np.zeros(shape) for name, shape in param_shapes(scenario).items()}
        self.set_weights(scenario.weights)
        self._plan_u: np.ndarray | None = None
        self._plan_v: np.ndarray | None = None  # predicted speed at k = 0..N
        self._plan_pb: np.ndarray | None = None

    @property
    def hp(self) -> HorizonProblem:
        """The cvxpy horizon problem (built on first use)."""
        if self._hp is None:
            self._hp = build_horizon_problem(self.scenario)
        return self._hp

    # --- parameters -------------------------------------------------------------------------
    def set_weights(self, weights: Weights) -> None:
        """Set the weights in force from the next solve on (no recompilation)."""
        c = self.scenario.controller
        eps = c.regularisation
        self._values["w1"] = weights.alpha1 + eps
        self._values["w2"] = weights.alpha2 + eps
        self._values["w3"] = weights.alpha3 + eps
        if self.energy:
            self._values["we"] = max(weights.alpha1, c.effort_weight_min) + eps
        self.weights = weights

    def reset(self) -> None:
        """Forget the previous plan (start of a new run)."""
        self._plan_u = self._plan_v = self._plan_pb = None
        self.solver.reset()

    def _linearisation_point(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        if self._plan_u is None:
            u_bar = np.diff(obs.ref_speed_mps) / self.dt
            v_bar = np.concatenate(([obs.speed_mps], np.maximum(0.0, obs.speed_mps + np.cumsum(u_bar[:-1]) * self.dt)))
            pb_bar = np.zeros(n)
        else:
            u_bar = np.concatenate((self._plan_u[1:], self._plan_u[-1:]))
            v_bar = np.concatenate(([obs.speed_mps], self._plan_v[2:], self._plan_v[-1:]))[:n]
            pb_bar = np.concatenate((self._plan_pb[1:], self._plan_pb[-1:]))
        return u_bar, v_bar, pb_bar

    def _set_linearisation(self, obs: Observation, u_bar: np.ndarray, v_bar: np.ndarray, pb_bar: np.ndarray) -> None:
        veh, vals = self.scenario.vehicle, self._values
        vd = obs.ref_speed_mps
        res = resistance_force_n(veh, obs.grade[: self.n])
        power, dp_du, dp_dv, force, df_du, df_dv = wheel_power_and_gradient(veh, u_bar, v_bar, res, self.kappa)
        # The speed enters as v = ev + v_d at k >= 1 and is the measured speed at k = 0.
        v_ref = vd[: self.n].copy()
        v_ref[0] = obs.speed_mps
        wheel0 = power - dp_du * u_bar - dp_dv * v_bar + dp_dv * v_ref  # P_w = wheel0 + dp_du u + dp_dv ev [W]
        if self.energy:  # P_e + P_b >= both lines of the drivetrain map: its exact convex epigraph in P_w
            for names, s in ((("a0", "au", "av"), self.sigma_traction), (("b0", "bu", "bv"), self.sigma_regen)):
                for name, x in zip(names, (wheel0, dp_du, dp_dv)):
                    vals[name] = s / 1000.0 * x
        else:  # the branch the linearisation point lies on, as an equality
            sigma = np.where(power >= 0.0, self.sigma_traction, self.sigma_regen)
            friction = sigma * power / 1000.0 < self.pb_min + FRICTION_MARGIN_KW
            sigma = np.where(friction, 0.0, sigma) / 1000.0
            vals["a0"] = sigma * wheel0 + np.where(friction, self.pb_min, 0.0)
            vals["au"] = sigma * dp_du
            vals["av"] = sigma * dp_dv
        vals["f0"] = (force - df_du * u_bar - df_dv * v_bar + df_dv * v_ref) / 1000.0
        vals["fu"] = df_du / 1000.0
        vals["fv"] = df_dv / 1000.0
        pb_bar = np.clip(pb_bar, self.pb_min, self.scenario.battery.power_max_kw)
        i1 = bat.current_derivative_a_per_kw(self.scenario.battery, pb_bar)
        vals["i1"] = i1
        vals["i0"] = bat.current_a_vec(self.scenario.battery, pb_bar) - i1 * pb_bar
        if self.energy:
            c = self.scenario.controller
            scale = vals["w2"] * charge_price_g_per_soc(c, obs.soc) * self.dt / self.scenario.battery.capacity_c
            b = self.scenario.battery
            curv = 1e6 * b.resistance_ohm / (b.open_circuit_voltage_v**2 - 4000.0 * b.resistance_ohm * pb_bar) ** 1.5
            vals["ql"] = scale * (i1 - 2.0 * curv * pb_bar)
            vals["wq"] = scale * curv

    def _set_observation(self, obs: Observation) -> None:
        vals, vd = self._values, obs.ref_speed_mps
        vals["ev0"] = obs.speed_mps - vd[0]
        vals["es0"] = obs.position_error_m
        vals["soc0"] = obs.soc
        vals["dvd"] = np.diff(vd)
        vals["vd_next"] = vd[1:]

    # --- the step -----------------------------------------------------------------------------
    def step(self, obs: Observation) -> Decision:
        """Solve P2 at the observed state and return the first move of the plan."""
        self._set_observation(obs)
        u_bar, v_bar, pb_bar = self._linearisation_point(obs)
        sl = self.slices
        solve_time = 0.0
        solved: np.ndarray | None = None
        status = "not_run"
        iterations = 0
        for _ in range(self.scenario.controller.sqp_iterations):
            self._set_linearisation(obs, u_bar, v_bar, pb_bar)
            t0 = time.perf_counter()
            result = self.solver.solve(self._values)
            solve_time += time.perf_counter() - t0
            iterations += 1
            status = result.status
            if not result.ok:
                break
            solved = result.z
            u_new = solved[sl["u"]]
            moved = float(np.max(np.abs(u_new - u_bar)))
            u_bar = u_new
            v_bar = np.concatenate(([obs.speed_mps], solved[sl["ev"]][:-1] + obs.ref_speed_mps[1 : self.n]))
            pb_bar = solved[sl["pb"]]
            if moved <= self.scenario.controller.sqp_tolerance_mps2:
                break
        if solved is None:
            return self._fallback(status, solve_time, iterations, obs.speed_mps)
        self._plan_u = solved[sl["u"]].copy()
        self._plan_v = np.concatenate(([obs.speed_mps], solved[sl["ev"]] + obs.ref_speed_mps[1:]))
        self._plan_pb = solved[sl["pb"]].copy()
        return Decision(
            accel_mps2=float(self._plan_u[0]),
            battery_power_kw=float(self._plan_pb[0]),
            engine_power_kw=float(solved[sl["pe"]][0]),
            status="optimal",
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=False,
            plan_accel=self._plan_u,
            plan_battery_kw=self._plan_pb,
        )

    def _fallback(self, status: str, solve_time: float, iterations: int, speed_mps: float) -> Decision:
        """Apply the previous plan shifted by one step (the paper's feasible u~)."""
        if self._plan_u is None:  # no plan yet: hold the speed, the battery idle
            u = np.zeros(self.n)
            pb = np.zeros(self.n)
            self._plan_v = np.full(self.n + 1, speed_mps)
        else:
            u = np.concatenate((self._plan_u[1:], [0.0]))
            pb = np.concatenate((self._plan_pb[1:], self._plan_pb[-1:]))
            self._plan_v = np.concatenate((self._plan_v[1:], self._plan_v[-1:]))
        self._plan_u, self._plan_pb = u, pb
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
