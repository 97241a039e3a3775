"""The ORIGINAL nonconvex horizon problem of P2, solved by IPOPT through casadi (optional extra).

Exact bilinear wheel power, exact battery current I_b(P_b), the exact piecewise drivetrain
map, same cost and limits as the convexified controller (including its regularisation), so
that the relative cost gap of the convex controller's applied move can be measured::

    gap = (J(best plan whose first move is the applied one) - J*) / J*

Requires ``pip install 'pareto-shev[nlp]'`` (casadi ships IPOPT).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pareto_shev.cache import MemoryCache
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.charge_price import charge_price_g_per_soc
from pareto_shev.control.interface import Observation
from pareto_shev.errors import ConfigError
from pareto_shev.model.engine import fuel_rate_gps
from pareto_shev.model.vehicle import resistance_force_n, speed_factor


def _casadi():
    try:
        import casadi
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigError("the IPOPT check needs casadi: pip install 'pareto-shev[nlp]'") from None
    return casadi


@dataclass(frozen=True)
class NlpSolution:
    """Best plan found by IPOPT and its cost."""

    cost: float
    accel: np.ndarray
    battery_kw: np.ndarray
    success: bool
    solve_time_s: float


class ExactHorizonProblem:
    """The exact horizon problem of ``scenario``, built once with casadi parameters.

    Parameters of one solve: the measured speed, distance error and SOC, the reference speeds
    v_d(0..N), the grade resistance at k = 0..N-1, and the weights (with the controller's
    regularisation added, as in the convex problem).
    """

    def __init__(self, scenario: Scenario) -> None:
        ca = _casadi()
        self.scenario = scenario
        c, veh, eng, batt = scenario.controller, scenario.vehicle, scenario.engine, scenario.battery
        n, dt = c.horizon_steps, c.dt_s
        self.n = n
        kappa = speed_factor(c.wheel_power_speed, dt)
        sig_t = 1.0 / (veh.driveline_efficiency * veh.motor_efficiency)
        sig_r = (
            veh.driveline_efficiency / veh.motor_efficiency
            if c.power_balance == "paper"
            else veh.driveline_efficiency * veh.motor_efficiency
        )
        energy = c.objectives == "energy"
        self.energy = energy
        # the energy set decides the engine power too: P_e + P_b >= the drivetrain's need (friction takes any
        # surplus), which its cost never rewards, so the epigraph is exact and the NLP stays smooth
        x = ca.SX.sym("x", (3 if energy else 2) * n)
        par = ca.SX.sym("p", 3 + (n + 1) + n + 3 + (2 if energy else 0))
        v, es, soc = par[0], par[1], par[2]
        vd = par[3 : 3 + n + 1]
        res = par[4 + n : 4 + 2 * n]
        w1, w2, w3 = par[4 + 2 * n], par[5 + 2 * n], par[6 + 2 * n]
        u, pb = x[:n], x[n : 2 * n]
        g, lbg, ubg, least_pe = [], [], [], []
        cost = 0
        voc, rb = batt.open_circuit_voltage_v, batt.resistance_ohm
        for k in range(n):
            vp = v + kappa * u[k]
            force = veh.mass_kg * u[k] + veh.drag_coeff_n_per_mps2 * vp**2 + res[k]
            pw = force * vp / 1000.0
            if energy:
                pe = x[2 * n + k]
                least_pe.append(ca.fmax(ca.fmax(sig_t * pw, sig_r * pw) - pb[k], 0.0))
                g += [pe + pb[k] - sig_t * pw, pe + pb[k] - sig_r * pw]
                lbg += [0.0, 0.0]
                ubg += [ca.inf, ca.inf]
            else:
                pe = ca.fmax(ca.fmax(sig_t * pw, sig_r * pw), batt.power_min_kw) - pb[k]
            current = 2000.0 * pb[k] / (voc + ca.sqrt(voc**2 - 4000.0 * rb * pb[k]))
            es = es + dt * (v - vd[k])
            v = v + dt * u[k]
            soc = soc - dt * current / batt.capacity_c
            g += [pe, force / 1000.0, v, soc]
            lbg += [0.0, veh.force_min_n / 1000.0, 0.0, batt.soc_min]
            ubg += [eng.power_max_kw, veh.force_max_n / 1000.0, veh.speed_max_mps, batt.soc_max]
            fuel = dt * fuel_rate_gps(eng, pe)
            track = c.q_position_per_m2 * es**2 + c.q_speed_per_mps2 * (v - vd[k + 1]) ** 2
            if energy:  # the energy set: fuel mass (less the constant idle) + charge at its price
                we, price = par[7 + 2 * n], par[8 + 2 * n]
                cost += w1 * track + we * c.s_accel * u[k] ** 2
                cost += w2 * (dt * eng.fuel_alpha_gps_per_kw * pe + price * dt * current / batt.capacity_c)
            else:
                cost += w1 * (track + c.s_accel * u[k] ** 2)
                cost += w2 * c.r_fuel_per_g2 * fuel**2 + w3 * c.p_soc * (soc - c.soc_ref) ** 2
        if energy:
            cost += w3 * c.soc_floor_weight * ca.fmax(0.0, c.soc_ref - soc) ** 2
        self._cost_fn = ca.Function("cost", [x, par], [cost])
        self._least_pe = ca.Function("least_pe", [x, par], [ca.vertcat(*least_pe)]) if energy else None
        self._g_fn = ca.Function("g", [x, par], [ca.vertcat(*g)])
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-10, "ipopt.max_iter": 500, "ipopt.sb": "yes"}
        nlp = {"x": x, "p": par, "f": cost, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol("exact_p2", "ipopt", nlp, opts)
        engine_box = ([np.zeros(n)], [np.full(n, eng.power_max_kw)]) if energy else ([], [])
        self.lbx = np.concatenate([np.full(n, -20.0), np.full(n, batt.power_min_kw), *engine_box[0]])
        self.ubx = np.concatenate([np.full(n, 20.0), np.full(n, batt.power_max_kw), *engine_box[1]])

    def parameters(self, obs: Observation, weights: Weights) -> np.ndarray:
        """The parameter vector of one solve."""
        c = self.scenario.controller
        eps = c.regularisation
        res = resistance_force_n(self.scenario.vehicle, obs.grade[: self.n])
        extra = (
            [max(weights.alpha1, c.effort_weight_min) + eps, charge_price_g_per_soc(c, obs.soc)] if self.energy else []
        )
        return np.concatenate([
            [obs.speed_mps, obs.position_error_m, obs.soc], obs.ref_speed_mps, res,
            [a + eps for a in weights.as_tuple()], extra,
        ])  # fmt: skip

    def _decisions(self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray) -> np.ndarray:
        """The NLP's decision vector of a plan (the energy set's engine power: the least that meets the need)."""
        x = np.concatenate([accel, battery_kw])
        if self._least_pe is None:
            return x
        pe = np.asarray(self._least_pe(np.concatenate([x, np.zeros(self.n)]), par)).ravel()
        return np.concatenate([x, pe])

    def cost(self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        """Exact cost of a plan (k = 1..N terms, as the convex problem)."""
        return float(self._cost_fn(self._decisions(par, accel, battery_kw), par))

    def max_violation(self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        """Largest constraint violation of a plan."""
        return self._violation(par, self._decisions(par, accel, battery_kw))

    def _violation(self, par: np.ndarray, x: np.ndarray) -> float:
        g = np.asarray(self._g_fn(x, par)).ravel()
        return float(max(np.max(self.lbg - g), np.max(g - self.ubg), 0.0))

    def solve(
        self, par: np.ndarray, starts: list[tuple[np.ndarray, np.ndarray]], fix_first: tuple[float, float] | None = None
    ) -> NlpSolution:
        """Best local optimum over ``starts``; ``fix_first`` pins (u(0), P_b(0))."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        if fix_first is not None:
            lbx[0] = ubx[0] = fix_first[0]
            lbx[self.n] = ubx[self.n] = fix_first[1]
        best: tuple[float, np.ndarray, bool] | None = None
        total = 0.0
        for accel, battery in starts:
            x0 = np.clip(self._decisions(par, accel, battery), lbx, ubx)
            t0 = time.perf_counter()
            sol = self._solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
            total += time.perf_counter() - t0
            ok = bool(self._solver.stats()["success"])
            xs = np.asarray(sol["x"]).ravel()
            if not ok and self._violation(par, xs) > 1e-6:
                continue
            if best is None or float(sol["f"]) < best[0]:
                best = (float(sol["f"]), xs, ok)
        if best is None:
            return NlpSolution(float("nan"), np.full(self.n, np.nan), np.full(self.n, np.nan), False, total)
        return NlpSolution(best[0], best[1][: self.n], best[1][self.n : 2 * self.n], best[2], total)


EXACT_PROBLEMS: MemoryCache[ExactHorizonProblem] = MemoryCache("exact-problem", size=4)
"""Built exact problems, keyed by every scenario field but the weights, the cycle and the initial state."""


class ExactHorizonNlp:
    """The exact horizon problem at one observation (a thin view on :class:`ExactHorizonProblem`)."""

    def __init__(self, scenario: Scenario, obs: Observation, weights: Weights) -> None:
        parts = scenario.parts(exclude=("weights", "cycle", "soc_initial", "position_initial_m", "speed_initial_mps",
                                        "duration_s"))  # fmt: skip
        key = EXACT_PROBLEMS.key(parts)
        self.problem = EXACT_PROBLEMS.get_or_build(key, lambda: ExactHorizonProblem(scenario))
        self.n = self.problem.n
        self.par = self.problem.parameters(obs, weights)

    def cost(self, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        return self.problem.cost(self.par, accel, battery_kw)

    def max_violation(self, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        return self.problem.max_violation(self.par, accel, battery_kw)

    def solve(
        self, starts: list[tuple[np.ndarray, np.ndarray]], fix_first: tuple[float, float] | None = None
    ) -> NlpSolution:
        return self.problem.solve(self.par, starts, fix_first)
