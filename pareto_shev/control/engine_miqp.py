"""The engine's on/off over the horizon as binaries of the controller's own QP: a mixed-integer QP solved by DAQP's
branch and bound on the dense path.

The condensed horizon QP (``control.condensed_qp``) over the free decisions z gains one binary e_k per horizon step
(the engine on for the step k -> k+1) and one start s_k >= max(0, e_k - e_{k-1}) (e_{-1} the measured state):

* the engine power rows P_e,k <= P_max become P_e,k - P_max e_k <= 0 (and P_e,k - P_min e_k >= 0 where the engine
  has a least power while on);
* the cost gains what the QP's fuel term leaves to the on/off choice (``ObjectiveSet.engine_step_costs``: per
  running step the fuel at the plan's engine power less the term's value there, the idle fuel for an affine map),
  the start fuel per start, and a value of the engine's state at the horizon's end (``terminal`` on e_{N-1});
* the minimum on and off times are linear rows on the binaries: a start at k keeps e_j = 1 for the next
  m_on - 1 steps, a stop keeps e_j = 0 for m_off - 1, and the measured engine's age fixes the first steps.

DAQP needs a positive definite Hessian (without it, it stops with exit flag 4): the binaries and starts get
eps x^2 / 2 with -eps x / 2 in their linear cost, zero at 0 and at 1, so the cost at every integer point is the
problem's own; a start's eps no larger than its cost keeps s at its bound. The answer is checked against every
on/off sequence (``control.engine_patterns``) in tests.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np

from pareto_shev.control.backends import make_solver
from pareto_shev.control.condensed_qp import DAQP_INF, DAQP_SETTINGS, DenseDaqpSolver
from pareto_shev.control.engine_planner import DpEnginePlanner
from pareto_shev.control.horizon_problem import build_horizon_problem
from pareto_shev.control.interface import Observation
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.control.solvers import HorizonSolver, SolveResult, _theta
from pareto_shev.errors import SolverError
from pareto_shev.model.scenario_powertrain import Case

DAQP_BINARY = 16
"""DAQP's sense flag of a binary constraint: the row held at its lower or its upper bound."""

BINARY_CURVATURE = 1e-2
"""eps of the binaries' eps e^2 / 2 (the continuous part is Jacobi-scaled to a unit diagonal). Exact at 0 and 1
whatever its size; measured on UDDS states, 1e-2 solves in about 0.7 of the time 1e-6 takes (fewer refactorings),
1 needs five times the nodes (a looser relaxation)."""


@dataclass(frozen=True)
class EngineTerms:
    """What the on/off adds to the horizon QP at one state (costs in the objective set's units)."""

    on_cost: np.ndarray
    """Per step, the cost of running the engine beyond the QP's fuel term."""
    start_cost: float
    terminal: float
    """Added to the cost when e_{N-1} = 1 (the value of ending with the engine on)."""
    was_on: bool
    """e_{-1}, the measured engine state."""
    steps_in_state: int
    """How long the measured state has held [steps]."""
    min_on_steps: int
    min_off_steps: int
    power_max_kw: float
    power_min_kw: float = 0.0

    def cost(self, pattern: np.ndarray) -> float:
        """The on/off's own cost of a sequence (its running, starts and terminal terms)."""
        e = np.asarray(pattern, dtype=float)
        previous = np.concatenate(([1.0 if self.was_on else 0.0], e[:-1]))
        starts = float(np.sum(np.maximum(e - previous, 0.0)))
        return float(self.on_cost @ e) + self.start_cost * starts + self.terminal * float(e[-1])


class MiqpEngineSolver:
    """The dense horizon QP with the engine's on/off as binaries (module docstring); one DAQP model per solve.

    Parameters
    ----------
    dense
        The controller's dense solver (its condensing is reused; its own warm start is not touched).
    horizon
        N, the number of binaries.
    """

    def __init__(self, dense: DenseDaqpSolver, horizon: int) -> None:
        self.dense = dense
        self.n = horizon
        self._pe_rows: np.ndarray | None = None
        self.last_pattern: np.ndarray | None = None
        self.last_nodes = 0
        self.last_qp_s = 0.0
        self.last_iterations = 0

    def reset(self) -> None:
        """Nothing is warm-started between solves."""

    def _engine_rows(self, values: dict) -> np.ndarray:
        """The general rows P_e,k <= pe_hi_k of the condensed QP, k = 0..N-1 (found once, from the data)."""
        if self._pe_rows is None:
            n_f = self.dense._n_f
            probe = dict(values)
            probe["pe_hi"] = np.zeros(self.n)
            base = self.dense.condense(_theta(self.dense.layout, probe))[3][n_f:].copy()
            probe["pe_hi"] = np.arange(1.0, self.n + 1.0)
            moved = self.dense.condense(_theta(self.dense.layout, probe))[3][n_f:] - base
            probe["pe_hi"] = probe["pe_hi"][::-1].copy()
            mirrored = self.dense.condense(_theta(self.dense.layout, probe))[3][n_f:] - base
            rows = np.full(self.n, -1)
            for r in np.flatnonzero(np.abs(moved) > 1e-12):
                k = int(round(moved[r])) - 1
                unit = 0 <= k < self.n and abs(moved[r] - (k + 1)) < 1e-9 and abs(mirrored[r] - (self.n - k)) < 1e-9
                if not unit or rows[k] >= 0:
                    raise SolverError("the engine power bound is not one row per step of the condensed QP")
                rows[k] = r
            if np.any(rows < 0):
                raise SolverError("the engine power bound is not one row per step of the condensed QP")
            self._pe_rows = rows
        return self._pe_rows

    def _binary_rows(self, terms: EngineTerms) -> tuple[list[np.ndarray], list[float], list[float]]:
        """Rows over (e, s) of the starts and the minimum times: (coefficients, lower, upper)."""
        n, prev = self.n, 1.0 if terms.was_on else 0.0
        rows, lo, hi = [], [], []

        def row(coef_e: dict[int, float], coef_s: dict[int, float], low: float, high: float) -> None:
            r = np.zeros(2 * n)
            for k, c in coef_e.items():
                r[k] += c
            for k, c in coef_s.items():
                r[n + k] += c
            rows.append(r)
            lo.append(low)
            hi.append(high)

        for k in range(n):  # s_k >= e_k - e_{k-1}
            if k == 0:
                row({0: 1.0}, {0: -1.0}, -DAQP_INF, prev)
            else:
                row({k: 1.0, k - 1: -1.0}, {k: -1.0}, -DAQP_INF, 0.0)
        for k in range(n):  # a switch at k holds its state for the minimum time
            for j in range(k + 1, min(n, k + terms.min_on_steps)):  # start at k: e_j >= e_k - e_{k-1}
                if k == 0:
                    row({0: 1.0, j: -1.0}, {}, -DAQP_INF, prev)
                else:
                    row({k: 1.0, k - 1: -1.0, j: -1.0}, {}, -DAQP_INF, 0.0)
            for j in range(k + 1, min(n, k + terms.min_off_steps)):  # stop at k: e_j <= 1 - (e_{k-1} - e_k)
                if k == 0:
                    row({j: 1.0, 0: -1.0}, {}, -DAQP_INF, 1.0 - prev)
                else:
                    row({j: 1.0, k - 1: 1.0, k: -1.0}, {}, -DAQP_INF, 1.0)
        return rows, lo, hi

    def _fixed(self, terms: EngineTerms) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of e from the measured engine's age: (lower, upper)."""
        lower, upper = np.zeros(self.n), np.ones(self.n)
        if terms.was_on:
            upper[:] = 1.0
            lower[: max(0, terms.min_on_steps - terms.steps_in_state)] = 1.0
        else:
            upper[: max(0, terms.min_off_steps - terms.steps_in_state)] = 0.0
        return lower, upper

    def _assemble(self, values: dict, terms: EngineTerms) -> tuple | None:
        """DAQP's data of the MIQP over y = [z / d, e, s] (z Jacobi-scaled by d), with what recovers x from z; None
        where the condensed Hessian is singular."""
        n, dense = self.n, self.dense
        n_f = dense._n_f
        rows_pe = self._engine_rows(values)
        at_zero = dict(values)
        at_zero["pe_hi"] = np.zeros(n)  # the bound rows read P_e,k <= 0 + P_max e_k
        H, f, G, upper, lower, T_d, t_d = dense.condense(_theta(dense.layout, at_zero))
        diag = np.diag(H)
        if not np.all(diag > 0.0):
            return None
        d = 1.0 / np.sqrt(diag)
        m, n_y = G.shape[0], n_f + 2 * n
        eps_e = BINARY_CURVATURE
        # a start's curvature no larger than its cost keeps s at its bound; with no start cost s has no rows
        eps_s = min(BINARY_CURVATURE, terms.start_cost) if terms.start_cost > 0 else BINARY_CURVATURE
        H_all = np.zeros((n_y, n_y))
        H_all[:n_f, :n_f] = H * d[:, None] * d[None, :]
        H_all[np.arange(n_f, n_f + n), np.arange(n_f, n_f + n)] = eps_e
        H_all[np.arange(n_f + n, n_y), np.arange(n_f + n, n_y)] = eps_s
        s_linear = terms.start_cost - 0.5 * eps_s if terms.start_cost > 0 else 0.0
        f_all = np.concatenate([f * d, terms.on_cost - 0.5 * eps_e, np.full(n, s_linear)])
        f_all[n_f + n - 1] += terms.terminal
        rows, rows_lo, rows_hi = self._binary_rows(terms)
        if terms.start_cost <= 0:
            rows, rows_lo, rows_hi = rows[n:], rows_lo[n:], rows_hi[n:]  # the start rows are the first n
        n_min = n if terms.power_min_kw > 0 else 0
        A = np.zeros((m + len(rows) + n_min, n_y))
        A[:m, :n_f] = G * d[None, :]
        A[rows_pe, n_f + np.arange(n)] = -terms.power_max_kw
        if rows:
            A[m : m + len(rows), n_f:] = np.array(rows)
        general_hi, general_lo = upper[n_f:], lower[n_f:]
        hi = [general_hi, np.asarray(rows_hi, dtype=float)]
        lo = [general_lo, np.asarray(rows_lo, dtype=float)]
        if n_min:  # P_e,k - P_min e_k >= 0: the bound row's own constant, from below
            base = m + len(rows)
            A[base : base + n, :n_f] = A[rows_pe, :n_f]
            A[base + np.arange(n), n_f + np.arange(n)] = -terms.power_min_kw
            hi.append(np.full(n, DAQP_INF))
            lo.append(general_hi[rows_pe])
        e_lo, e_hi = self._fixed(terms)
        bupper = np.concatenate([upper[:n_f] / d, e_hi, np.full(n, DAQP_INF), *hi])
        blower = np.concatenate([lower[:n_f] / d, e_lo, np.zeros(n), *lo])
        sense = np.zeros(bupper.size, dtype=np.int32)
        sense[n_f : n_f + n] = DAQP_BINARY
        return (H_all, f_all, A, bupper, blower, sense), d, T_d, t_d

    def solve(self, values: dict, terms: EngineTerms) -> SolveResult:
        """The MIQP at ``values`` (``pe_hi`` ignored: the binaries bound the engine power) and ``terms``; the
        sequence found in :attr:`last_pattern`."""
        assembled = self._assemble(values, terms)
        if assembled is None:
            return SolveResult(False, "miqp_semidefinite", None)
        data, d, T_d, t_d = assembled
        t0 = time.perf_counter()
        model = daqp.Model()
        model.settings = DAQP_SETTINGS
        flag, _ = model.setup(*data)
        if flag < 0:
            return SolveResult(False, f"daqp_setup_{flag}", None)
        y, _, exitflag, info = model.solve()
        self.last_qp_s = time.perf_counter() - t0
        self.last_iterations = int(info["iterations"])
        self.last_nodes = int(info.get("nodes", 0))
        if exitflag != 1:
            return SolveResult(False, f"daqp_miqp_exitflag_{exitflag}", None)
        n_f, n = self.dense._n_f, self.n
        z = y[:n_f] * d
        self.last_pattern = np.round(y[n_f : n_f + n])
        x = np.empty(self.dense.lay.n_x)
        x[self.dense.lay.free] = z
        x[self.dense._dep] = T_d @ z + t_d
        return SolveResult(True, "optimal", x)


class MiqpEnginePlanner:
    """The on/off as binaries of the controller's own horizon QP (module docstring), valued at the horizon's end by
    the start-stop DP of ``planned`` (its V(SOC, on) - V(SOC, off) at step t + N, at the SOC the linearisation
    predicts there). Where the MIQP has no solution (a minimum time the battery cannot keep), the DP's sequence is
    solved instead and counted in ``fallbacks``.
    """

    def __init__(self, case: Case, planned: DpEnginePlanner) -> None:
        self.case, self.planned = case, planned
        scenario = case.scenario
        self.pt = case.powertrain
        self.objectives = objective_set(scenario.controller.objectives)
        self.dt = scenario.controller.dt_s
        self.n = scenario.controller.horizon_steps
        self._miqp: MiqpEngineSolver | None = None
        self.fallbacks = 0
        """Solves where the MIQP failed and the DP's sequence was solved instead."""

    @property
    def miqp(self) -> MiqpEngineSolver:
        if self._miqp is None:
            dense = make_solver(self.case, lambda: build_horizon_problem(self.case), "dense")
            self._miqp = MiqpEngineSolver(dense, self.n)
        return self._miqp

    def apply(self, values: dict, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        """Nothing to plan before the solve (the MIQP decides); whether the engine may run now."""
        return True

    def release(self, values: dict, power_max_kw: float) -> bool:
        """As the DP planner's: every step may run the engine."""
        return self.planned.release(values, power_max_kw)

    def terms(self, values: dict, obs: Observation, bar: dict) -> EngineTerms:
        """The on/off's terms at ``values`` linearised at ``bar`` (its ``pe`` and ``soc_end``)."""
        pt, rule = self.pt, self.pt.engine
        pe_bar = np.clip(bar["pe"], 0.0, pt.genset.power_max_kw)
        on_cost, start_cost = self.objectives.engine_step_costs(values, self.case.scenario, pt, pe_bar)
        terminal = self.planned.terminal_value(obs.t + self.n, float(bar["soc_end"]), float(values["w2"]))
        return EngineTerms(np.asarray(on_cost, dtype=float), float(start_cost), terminal, obs.engine_on,
                           obs.engine_steps, rule.min_on_steps(self.dt), rule.min_off_steps(self.dt),
                           pt.genset.power_max_kw, rule.power_min_kw)  # fmt: skip

    def solve(self, solver: HorizonSolver, values: dict, obs: Observation, bar: dict) -> SolveResult:
        """The MIQP; ``values["pe_hi"]`` set to P_max e_k of its answer and ``values["engine_terminal"]`` to the
        terminal value it carried (the controller's own problem, for a check to cost sequences on)."""
        terms = self.terms(values, obs, bar)
        pmax = self.pt.genset.power_max_kw
        result = self.miqp.solve(values, terms)
        if result.ok:
            values["pe_hi"] = pmax * self.miqp.last_pattern
            values["engine_terminal"] = terms.terminal
            return result
        self.fallbacks += 1
        self.planned.apply(values, obs, self.n, pmax)
        values["engine_terminal"] = 0.0
        return solver.solve(values)
