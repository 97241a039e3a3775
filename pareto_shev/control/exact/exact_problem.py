"""The ORIGINAL nonconvex horizon problem of P2, solved by IPOPT through casadi (optional extra).

Exact bilinear wheel power, exact battery current I_b(P_b, SOC), the exact drivetrain map of the
powertrain, the same cost (from the objective set's object) and limits as the convexified controller
(including its regularisation), so that the relative cost gap of the convex controller's applied move
can be measured::

    gap = (J(best plan whose first move is the applied one) - J*) / J*

Requires ``pip install 'pareto-shev[nlp]'`` (casadi ships IPOPT).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pareto_shev.cache import MemoryCache
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.exact.exact_cells import CellSearch, CellTables
from pareto_shev.control.horizon.layout import VectorLayout
from pareto_shev.control.interface import Observation
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.road_load import road_force_n
from pareto_shev.model.components.tables import INTERPOLANTS
from pareto_shev.model.components.vehicle import speed_factor
from pareto_shev.model.powertrain import Powertrain
from pareto_shev.model.scenario_powertrain import Case, content_parts, resolve_case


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
    status: str = ""
    """IPOPT's return status of the start the plan came from ("Solve_Succeeded", "Maximum_Iterations_Exceeded",
    ...; "no feasible start" when none ended feasible)."""
    patterns: int = 0
    """Patterns of map cells solved (the search across cells; 0: the problem on the interpolants)."""


IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": 0,
    "ipopt.tol": 1e-10,
    "ipopt.max_iter": 500,
    "ipopt.sb": "yes",
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.acceptable_iter": 10,
}
"""IPOPT's settings for the exact problem (the acceptable level: a map's kinks stall the last digits)."""


def _parameter_layout(n: int, n_extra: int) -> VectorLayout:
    """The exact problem's parameters: the measured state, the reference, the road's constant force per step, the
    weights, the objective set's own values and the power the genset can deliver over the first step."""
    return VectorLayout(
        (
            ("speed", 1),
            ("position_error", 1),
            ("soc", 1),
            ("ref_speed", n + 1),
            ("road_constant", n),
            ("weights", 3),
            ("extra", n_extra),
            ("engine_available", 1),
        )
    )


def _decision_box(pt: Powertrain, n: int, decides_engine: bool) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds of the decisions: accelerations, battery powers [kW], engine powers where decided."""
    pb_lo, pb_hi = pt.battery.qp_power_box_kw()
    engine_box = ([np.zeros(n)], [np.full(n, pt.genset.power_max_kw)]) if decides_engine else ([], [])
    lower = np.concatenate([np.full(n, -20.0), np.full(n, pb_lo), *engine_box[0]])
    upper = np.concatenate([np.full(n, 20.0), np.full(n, pb_hi), *engine_box[1]])
    return lower, upper


class ExactHorizonProblem:
    """The exact horizon problem of ``scenario``, built once with casadi parameters.

    Parameters of one solve: the measured speed, distance error and SOC, the reference speeds
    v_d(0..N), the road load's constant part c0 at k = 0..N-1, the weights (with the controller's
    regularisation added, as in the convex problem) and the objective set's extra numbers.

    The powertrain is exact: the road load, the motor's map (the same interpolation the plant uses),
    the brake blending, the battery's OCV(SOC) and R(SOC) at the predicted SOC, the genset's fuel curve.
    An objective set that decides the engine power (the energy set) has it as a decision with
    P_e + P_b >= the drivetrain's need on each branch (friction takes any surplus; smooth for IPOPT);
    otherwise P_e = max(need, the charge limit) - P_b (friction only where regeneration saturates).
    """

    def __init__(self, subject: Scenario | Case, cells: bool = False) -> None:
        ca = _casadi()
        case = resolve_case(subject)
        self.scenario = scenario = case.scenario
        c = scenario.controller
        self.pt = pt = case.powertrain
        self.objectives = objectives = objective_set(c.objectives)
        self.n = n = c.horizon_steps
        decides = objectives.decides_engine_power
        self.energy = decides
        self.x_layout = VectorLayout((("u", n), ("pb", n), ("pe", n if decides else 0)))
        x = ca.SX.sym("x", self.x_layout.size)
        self.par_layout = _parameter_layout(n, len(objectives.exact_extras))
        par = ca.SX.sym("p", self.par_layout.size)
        self.tables = CellTables(ca) if cells else None
        self.selectors = ca.SX.sym("branch", n, 3) if cells and not decides else None
        cost, g, lbg, ubg, least_pe = self._horizon(ca, self.x_layout.split(x), self.par_layout.split(par))
        if self.tables is not None:  # every pattern's parameters after the solve's own
            self.read_rows = []
            # a read of measured values only (the SOC now) has one cell: the search never moves it
            movable = [any(ca.depends_on(e, x) for e in inputs) for inputs in self.tables.inputs]
            for inputs in self.tables.inputs:
                self.read_rows.append(list(range(len(g), len(g) + len(inputs))))
                g += inputs
                lbg += [-np.inf] * len(inputs)
                ubg += [np.inf] * len(inputs)
            extra = [self.tables.parameters]
            if self.selectors is not None:
                extra.append(ca.reshape(self.selectors, -1, 1))
            par = ca.vertcat(par, *extra)
        self._cost_fn = ca.Function("cost", [x, par], [cost])
        self._least_pe = ca.Function("least_pe", [x, par], [ca.vertcat(*least_pe)]) if decides else None
        self._g_fn = ca.Function("g", [x, par], [ca.vertcat(*g)])
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        nlp = {"x": x, "p": par, "f": cost, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol("exact_p2", "ipopt", nlp, dict(IPOPT_OPTIONS))
        self.search = None
        if self.tables is not None:
            self.search = CellSearch(
                self._solver,
                self._g_fn,
                self.tables.reads,
                self.read_rows,
                self.branch_rows,
                movable,
                clipped=self.selectors is not None,
                coefficient_count=self.tables.size,
            )
        self.lbx, self.ubx = _decision_box(pt, n, decides)

    def _horizon(self, ca: Any, x: dict[str, Any], par: dict[str, Any]) -> tuple[Any, list, list, list, list]:
        """The horizon's cost, constraints (with their bounds) and, where the engine power is a decision, the least
        engine power of each step, as casadi expressions of the named decisions and parameters."""
        scenario, pt, objectives, n = self.scenario, self.pt, self.objectives, self.n
        c = scenario.controller
        dt, kappa = c.dt_s, speed_factor(c.wheel_power_speed, c.dt_s)
        batt = pt.battery
        v, es, soc = par["speed"][0], par["position_error"][0], par["soc"][0]
        vd, c0, extra = par["ref_speed"], par["road_constant"], par["extra"]
        w = (par["weights"][0], par["weights"][1], par["weights"][2])
        u, pb = x["u"], x["pb"]
        g, lbg, ubg, least_pe, powers = [], [], [], [], []
        self._pe_rows: list[int] = []  # where each step's engine power is bounded (an engine pattern's rows)
        self.branch_rows: list[dict[str, int]] = []  # cells: each step's rows that its branch bounds
        tables = INTERPOLANTS if self.tables is None else self.tables
        cost = 0
        for k in range(n):
            vp = v + kappa * u[k]
            force = road_force_n(pt.road_load, u[k], vp, c0[k])
            pw = force * vp / 1000.0
            w_motor = vp * pt.final_drive_ratio / pt.wheel_radius_m
            pe = self._drivetrain(ca, k, pw, w_motor, x, (g, lbg, ubg), least_pe)
            powers.append(pe)
            current = batt.casadi_current(ca, pb[k], soc, tables)
            es = es + dt * (v - vd[k])
            v = v + dt * u[k]
            soc = soc - dt * current / batt.capacity_c
            self._pe_rows.append(len(g))
            g += [pe, force / 1000.0, v, soc]
            lbg += [0.0, pt.force_min_n / 1000.0, 0.0, batt.soc_min]
            ubg += [pt.genset.power_max_kw, pt.qp_force_max_n / 1000.0, pt.speed_limit_mps, batt.soc_max]
            track = c.q_position_per_m2 * es**2 + c.q_speed_per_mps2 * (v - vd[k + 1]) ** 2
            fuel = pt.genset.casadi_fuel(ca, pe, tables)
            step = {"u": u[k], "pe": pe, "current": current, "soc": soc, "track": track, "fuel_gps": fuel}
            cost += objectives.exact_cost(ca, scenario, pt, w, extra, step)
        cost += objectives.exact_terminal(ca, scenario, w, soc)
        for row, low, high in pt.genset_response.exact_rows(
            powers, par["engine_available"][0], dt, pt.genset.power_max_kw
        ):
            g.append(row)
            lbg.append(low)
            ubg.append(high)
        return cost, g, lbg, ubg, least_pe

    def _drivetrain(
        self, ca: Any, k: int, pw: Any, w_motor: Any, x: dict[str, Any], rows: tuple[list, list, list], least_pe: list
    ) -> Any:
        """Step k's engine power and the drivetrain rows it adds to (g, lbg, ubg): the motor's need on each
        branch, met by P_e + P_b (the engine power a decision) or giving P_e; in cell mode one branch a pattern."""
        pt, pb = self.pt, x["pb"]
        g, lbg, ubg = rows
        tables = INTERPOLANTS if self.tables is None else self.tables
        eta_d, share = pt.driveline_efficiency, pt.motor_brake_share
        pb_lo, _ = pt.battery.qp_power_box_kw()
        self._reading(k, "t")
        need_t, _ = pt.motor.casadi_electric(ca, pw / eta_d, w_motor, tables)
        self._reading(k, "r")
        _, need_r = pt.motor.casadi_electric(ca, share * eta_d * pw, w_motor, tables)
        self._reading(k, "")
        need_t, need_r = need_t + pt.aux_load_kw, need_r + pt.aux_load_kw
        at = {"need_t": len(g), "need_r": len(g) + 1}
        if self.objectives.decides_engine_power:
            pe = x["pe"][k]
            least_pe.append(ca.fmax(ca.fmax(need_t, need_r) - pb[k], 0.0))
            g += [pe + pb[k] - need_t, pe + pb[k] - need_r]
            lbg += [0.0, 0.0]
            ubg += [ca.inf, ca.inf]
        elif self.selectors is None:
            pe = ca.fmax(ca.fmax(need_t, need_r), pb_lo) - pb[k]
        else:  # one branch per pattern: motoring, generating, or generating clipped at the charge limit
            sel = self.selectors[k, :]
            pe = sel[0] * need_t + sel[1] * need_r + sel[2] * pb_lo - pb[k]
            g += [need_t, need_r - pb_lo]  # bounded per pattern
            lbg += [-np.inf, -np.inf]
            ubg += [np.inf, np.inf]
        if self.tables is not None:
            at["sign"] = len(g)
            g.append(pw)
            lbg.append(-np.inf)
            ubg.append(np.inf)
            self.branch_rows.append(at)
        return pe

    def _reading(self, k: int, branch: str) -> None:
        """Where the components read their tables next (cells: each read is recorded with its step and branch)."""
        if self.tables is not None:
            self.tables.step, self.tables.branch = k, branch

    def parameters(self, obs: Observation, weights: Weights) -> np.ndarray:
        """The parameter vector of one solve."""
        c = self.scenario.controller
        eps = c.regularisation
        c0 = self.pt.road_load.constant_n(obs.grade[: self.n])
        extra = self.objectives.exact_extra(self.scenario, weights, obs.soc)
        return self.par_layout.pack(
            {
                "speed": obs.speed_mps,
                "position_error": obs.position_error_m,
                "soc": obs.soc,
                "ref_speed": obs.ref_speed_mps,
                "road_constant": c0,
                "weights": [a + eps for a in weights.as_tuple()],
                "extra": extra,
                "engine_available": self.pt.genset_response.available_kw(
                    obs.engine_power_kw, c.dt_s, self.pt.genset.power_max_kw
                ),
            }
        )

    def decisions(self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray) -> np.ndarray:
        """The NLP's decision vector of a plan (the energy set's engine power: the least that meets the need)."""
        x = np.concatenate([accel, battery_kw])
        if self._least_pe is None:
            return x
        pe = np.asarray(self._least_pe(np.concatenate([x, np.zeros(self.n)]), par)).ravel()
        return np.concatenate([x, pe])

    def cost(self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        """Exact cost of a plan (k = 1..N terms, as the convex problem)."""
        return float(self._cost_fn(self.decisions(par, accel, battery_kw), par))

    def max_violation(
        self, par: np.ndarray, accel: np.ndarray, battery_kw: np.ndarray, engine_on: np.ndarray | None = None
    ) -> float:
        """Largest constraint violation of a plan (at an engine pattern: see :meth:`solve`)."""
        return self._violation(par, self.decisions(par, accel, battery_kw), self._ubg(engine_on))

    def _violation(self, par: np.ndarray, x: np.ndarray, ubg: np.ndarray | None = None) -> float:
        g = np.asarray(self._g_fn(x, par)).ravel()
        return float(max(np.max(self.lbg - g), np.max(g - (self.ubg if ubg is None else ubg)), 0.0))

    def _ubg(self, engine_on: np.ndarray | None) -> np.ndarray:
        """The constraints' upper bounds with each step's engine power at most P_max e_k (e_k = 0: off)."""
        ubg = self.ubg.copy()
        if engine_on is not None:
            ubg[self._pe_rows] = self.pt.genset.power_max_kw * np.asarray(engine_on, dtype=float)
        return ubg

    def _boxes(
        self, fix_first: tuple[float, float] | None, engine_on: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, ubg) of a solve: the first move pinned where given, the engine off where the pattern says."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        ubg = self._ubg(engine_on)
        if engine_on is not None and self.energy:
            ubx[self.x_layout.slice("pe")] = self.pt.genset.power_max_kw * np.asarray(engine_on, dtype=float)
        if fix_first is not None:
            lbx[0] = ubx[0] = fix_first[0]
            lbx[self.x_layout.slice("pb").start] = ubx[self.x_layout.slice("pb").start] = fix_first[1]
        return lbx, ubx, ubg

    def solve_cells(
        self,
        par: np.ndarray,
        starts: list[np.ndarray],
        fix_first: tuple[float, float] | None = None,
        engine_on: np.ndarray | None = None,
    ) -> tuple[NlpSolution, int]:
        """A cell-mode problem's best answer over ``starts`` (whole decision vectors) by the search across cells
        (``control.exact.exact_cells``), and the number of patterns solved. Its ``success``: the search ended at a point
        no move improves, on a converged solve."""
        if self.search is None:
            raise ValueError("solve_cells: this exact problem reads its tables as interpolants (cells=False)")
        lbx, ubx, ubg = self._boxes(fix_first, engine_on)
        best, total, solved, memo = None, 0.0, 0, {}
        for x0 in starts:
            t0 = time.perf_counter()
            found = self.search.search(x0, par, lbx, ubx, self.lbg, ubg, memo)
            total += time.perf_counter() - t0
            solved += found.patterns
            end = found.best
            if end is None or not (end.ok or self._violation_at(end, lbx, ubx, ubg) <= 1e-6):
                continue
            if best is None or end.cost < best[0].cost:
                best = (end, found.finished)
        if best is None:
            nan = np.full(self.n, np.nan)
            return NlpSolution(float("nan"), nan, nan, False, total, "no feasible start"), solved
        end, finished = best
        named = self.x_layout.split(end.x)
        status = end.status if finished or not end.ok else f"{end.status}; cell search stopped unfinished"
        return NlpSolution(end.cost, named["u"], named["pb"], end.ok and finished, total, status), solved

    def _violation_at(self, end: Any, lbx: np.ndarray, ubx: np.ndarray, ubg: np.ndarray) -> float:
        """How far a pattern's answer lies outside its boxes and bounds (the pattern's own, see ``CellSearch``)."""
        lo, hi = self.search.bounds(end.pattern, self.lbg, ubg)
        return float(max(np.max(lo - end.g), np.max(end.g - hi), np.max(lbx - end.x), np.max(end.x - ubx), 0.0))

    def solve(
        self,
        par: np.ndarray,
        starts: list[tuple[np.ndarray, np.ndarray]],
        fix_first: tuple[float, float] | None = None,
        engine_on: np.ndarray | None = None,
    ) -> NlpSolution:
        """Best local optimum over ``starts``; ``fix_first`` pins (u(0), P_b(0)); ``engine_on`` (one 0/1 per step)
        holds the engine off where 0 (its power 0; the fuel of the pattern's off steps and starts is then a
        constant of the cost, which moves no optimum)."""
        lbx, ubx, ubg = self._boxes(fix_first, engine_on)
        best: tuple[float, np.ndarray, bool, str] | None = None
        total = 0.0
        for accel, battery in starts:
            x0 = np.clip(self.decisions(par, accel, battery), lbx, ubx)
            t0 = time.perf_counter()
            sol = self._solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=ubg)
            total += time.perf_counter() - t0
            stats = self._solver.stats()
            ok = bool(stats["success"])
            xs = np.asarray(sol["x"]).ravel()
            if not ok and self._violation(par, xs, ubg) > 1e-6:
                continue
            if best is None or float(sol["f"]) < best[0]:
                best = (float(sol["f"]), xs, ok, str(stats.get("return_status", "")))
        if best is None:
            return NlpSolution(
                float("nan"), np.full(self.n, np.nan), np.full(self.n, np.nan), False, total, "no feasible start"
            )
        named = self.x_layout.split(best[1])
        return NlpSolution(best[0], named["u"], named["pb"], best[2], total, best[3])


EXACT_PROBLEMS: MemoryCache[ExactHorizonProblem] = MemoryCache("exact-problem", size=4)
"""Built exact problems, keyed by every scenario field but the weights, the cycle and the initial state (and
whether the tables are read by cells)."""
CELL_AGREEMENT = 1e-7
"""The cell model's cost at its answer and the map's (the interpolants') agree to this, relative to max(1, |J|),
or the answer is not claimed."""


class ExactHorizonNlp:
    """The exact horizon problem at one observation (a thin view on :class:`ExactHorizonProblem`), at the engine
    pattern ``engine_on`` (one 0/1 per step; None: the engine may run at every step).

    ``cells`` (the default): solved one pattern of map cells at a time with the search across cells, each answer
    costed again on the maps themselves (the interpolants: the plant's numbers); else IPOPT on the interpolants.
    """

    def __init__(
        self,
        subject: Scenario | Case,
        obs: Observation,
        weights: Weights,
        engine_on: np.ndarray | None = None,
        cells: bool = True,
    ) -> None:
        case = resolve_case(subject)
        self.engine_on = engine_on
        parts = content_parts(
            case, exclude=("weights", "cycle", "soc_initial", "position_initial_m", "speed_initial_mps", "duration_s")
        )
        self.problem = EXACT_PROBLEMS.get_or_build(EXACT_PROBLEMS.key(parts, False), lambda: ExactHorizonProblem(case))
        self.cell_problem = None
        if cells:
            self.cell_problem = EXACT_PROBLEMS.get_or_build(
                EXACT_PROBLEMS.key(parts, True), lambda: ExactHorizonProblem(case, cells=True)
            )
        self.n = self.problem.n
        self.par = self.problem.parameters(obs, weights)

    def cost(self, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        return self.problem.cost(self.par, accel, battery_kw)

    def max_violation(self, accel: np.ndarray, battery_kw: np.ndarray) -> float:
        return self.problem.max_violation(self.par, accel, battery_kw, self.engine_on)

    def solve(
        self, starts: list[tuple[np.ndarray, np.ndarray]], fix_first: tuple[float, float] | None = None
    ) -> NlpSolution:
        if self.cell_problem is None:
            return self.problem.solve(self.par, starts, fix_first, self.engine_on)
        xs = [self.problem.decisions(self.par, a, b) for a, b in starts]
        sol, solved = self.cell_problem.solve_cells(self.par, xs, fix_first, self.engine_on)
        sol = replace(sol, patterns=solved)
        if not np.all(np.isfinite(sol.accel)):
            return sol
        on_map = self.cost(sol.accel, sol.battery_kw)
        violation = self.max_violation(sol.accel, sol.battery_kw)
        if abs(on_map - sol.cost) > CELL_AGREEMENT * max(1.0, abs(on_map)) or violation > 1e-6:
            return replace(
                sol,
                success=False,
                status=f"{sol.status}; the cells' cost {sol.cost!r} is not the "
                f"map's {on_map!r} (violation {violation:.1e})",
            )
        return replace(sol, cost=on_map)
