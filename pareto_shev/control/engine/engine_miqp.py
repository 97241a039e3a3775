"""The engine's on/off over the horizon as binaries of the controller's own QP: a mixed-integer QP solved by DAQP's
branch and bound on the dense path.

The condensed horizon QP (``control.solvers.condensed_qp``) over the free decisions z gains one binary e_k per horizon
step (the engine on for the step k -> k+1) and one start s_k >= max(0, e_k - e_{k-1}) (e_{-1} the measured state):

* the engine power rows P_e,k <= P_max become P_e,k - P_max e_k <= 0 (and P_e,k - P_min e_k >= 0 where the engine
  has a least power while on);
* the cost gains what the QP's fuel term leaves to the on/off choice (``ObjectiveSet.engine_step_costs``: per
  running step the fuel at the plan's engine power less the term's value there, the idle fuel for an affine map),
  the start fuel per start, and a value of the engine's state at the horizon's end (``terminal`` on e_{N-1});
* the minimum on and off times are linear rows on the binaries: a start at k keeps e_j = 1 for the next
  m_on - 1 steps, a stop keeps e_j = 0 for m_off - 1, and the measured engine's age fixes the first steps.

DAQP needs a positive definite Hessian (without it, it stops with exit flag 4): the binaries and starts get
eps x^2 / 2 with -eps x / 2 in their linear cost, zero at 0 and at 1, so the cost at every integer point is the
problem's own; a start's eps no larger than its cost keeps s at its bound. A known sequence (the previous solve's,
shifted by a step) is solved first with its binaries fixed, and its cost, a little raised, bounds the branch and
bound (DAQP's ``fval_bound``): nodes that cannot beat it are pruned (on whole WLTC 3b 20 nodes a solve instead of
33, the same sequences); where nothing beats it, it is the answer. The answer is checked against every on/off
sequence (``control.engine.engine_patterns``) in tests. :class:`MiqpEnginePlanner` solves it for the controller,
then the controller's own QP at the sequence found for the moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from pareto_shev.control.engine.engine_planner import EngineTimePlan
from pareto_shev.control.horizon.horizon_problem import build_horizon_problem
from pareto_shev.control.interface import Observation
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.control.solvers.backends import make_solver
from pareto_shev.control.solvers.condensed_qp import DAQP_INF, DAQP_SETTINGS, DenseDaqpSolver
from pareto_shev.control.solvers.solvers import HorizonSolver, SolveResult, _theta
from pareto_shev.errors import SolverError
from pareto_shev.model.components.engine_rules import ENGINE_MAX, ENGINE_TERMINAL
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.scenario_powertrain import Case

DAQP_BINARY = 16
"""DAQP's sense flag of a binary constraint: the row held at its lower or its upper bound."""

BINARY_CURVATURE = 1e-2
"""eps of the binaries' eps e^2 / 2 (the continuous part is Jacobi-scaled to a unit diagonal). Exact at 0 and 1
whatever its size: a larger one needs fewer refactorings, a much larger one (1) loosens the relaxation and needs
more nodes."""

INCUMBENT_MARGIN = 1e-9
"""The known sequence's cost raised by this times max(1, |cost|) bounds the branch and bound: a sequence that ties
with it is still found, and one the leaf solves cost a few digits differently is not cut off."""
DAQP_INFEASIBLE = -1


@dataclass(frozen=True)
class EngineTerms:
    """What the on/off adds to the horizon QP at one state (costs in the objective set's units)."""

    on_cost: np.ndarray
    """Per step, the cost of running the engine beyond the QP's fuel term."""
    start_cost: float | np.ndarray
    """The cost of a start (per step, or one for every step)."""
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
        starts = np.maximum(e - previous, 0.0)
        start = np.broadcast_to(np.asarray(self.start_cost, dtype=float), e.shape)
        return float(self.on_cost @ e) + float(start @ starts) + self.terminal * float(e[-1])


class MiqpEngineSolver:
    """The dense horizon QP with the engine's on/off as binaries (module docstring); one DAQP workspace, set up
    again only when the problem's size changes.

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
        self._pe_rows: tuple[np.ndarray, np.ndarray] | None = None
        self._binary: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._model: daqp.Model | None = None
        self._shape: tuple[int, int] | None = None
        self.last_pattern: np.ndarray | None = None
        self.last_nodes = 0
        """Branch-and-bound nodes of the last solve."""
        self.last_was_incumbent = False
        """Whether the last solve's answer is its incumbent (the branch and bound found nothing better)."""

    def _engine_rows(self, values: StepValues) -> tuple[np.ndarray, np.ndarray]:
        """The general rows of the condensed QP that hold P_e,k <= b_k (b_k the engine's bound, ``ENGINE_MAX``),
        k = 0..N-1, and their orientation sigma: +1 where the row's upper bound is b_k less a constant
        (P_e,k = G_r z + c), -1 where its lower bound is minus b_k plus a constant (P_e,k = -G_r z + c; cvxpy may merge
        P_e <= b with P_e >= 0 either way).
        Found once, from the data."""
        if self._pe_rows is None:
            n_f, n = self.dense._n_f, self.n

            def bounds(bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                bounded = values.copy()
                bounded[ENGINE_MAX] = bound
                out = self.dense.condense(_theta(self.dense.layout, bounded))
                return out[3][n_f:].copy(), out[4][n_f:].copy()

            up0, lo0 = bounds(np.zeros(n))
            ramp = np.arange(1.0, n + 1.0)
            (up1, lo1), (up2, lo2) = bounds(ramp), bounds(ramp[::-1].copy())
            rows, sigma = np.full(n, -1), np.zeros(n)
            for moved, mirrored, sign in ((up1 - up0, up2 - up0, 1.0), (lo0 - lo1, lo0 - lo2, -1.0)):
                for r in np.flatnonzero(np.abs(moved) > 1e-12):
                    k = int(round(moved[r])) - 1
                    unit = 0 <= k < n and abs(moved[r] - (k + 1)) < 1e-9 and abs(mirrored[r] - (n - k)) < 1e-9
                    if not unit or rows[k] >= 0:
                        raise SolverError("the engine power bound is not one row per step of the condensed QP")
                    rows[k], sigma[k] = r, sign
            if np.any(rows < 0):
                raise SolverError("the engine power bound is not one row per step of the condensed QP")
            self._pe_rows = (rows, sigma)
        return self._pe_rows

    def _binary_rows(self, terms: EngineTerms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows over (e, s) of the starts (the first N) and the minimum times: (coefficients, lower, upper)."""
        key = (terms.was_on, terms.min_on_steps, terms.min_off_steps)
        if key not in self._binary:
            rows, lo, hi = self._build_binary_rows(terms)
            self._binary[key] = (np.array(rows).reshape(len(rows), 2 * self.n), np.array(lo), np.array(hi))
        return self._binary[key]

    def _build_binary_rows(self, terms: EngineTerms) -> tuple[list[np.ndarray], list[float], list[float]]:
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
            lower[: max(0, terms.min_on_steps - terms.steps_in_state)] = 1.0
        else:
            upper[: max(0, terms.min_off_steps - terms.steps_in_state)] = 0.0
        return lower, upper

    def _assemble(self, values: StepValues, terms: EngineTerms) -> tuple | None:
        """DAQP's data of the MIQP over y = [z / d, e, s] (z Jacobi-scaled by d), with what recovers x from z; None
        where the condensed Hessian is singular."""
        n, dense = self.n, self.dense
        n_f = dense._n_f
        pe = self._engine_rows(values)
        at_zero = values.copy()
        at_zero[ENGINE_MAX] = np.zeros(n)  # the bound rows read P_e,k <= 0 + P_max e_k
        H, f, G, upper, lower, T_d, t_d = dense.condense(_theta(dense.layout, at_zero))
        diag = np.diag(H)
        if not np.all(diag > 0.0):
            return None
        d = 1.0 / np.sqrt(diag)
        H_all, f_all = self._cost(H * d[:, None] * d[None, :], f * d, terms)
        A, row_lo, row_hi = self._rows(G * d[None, :], lower[n_f:], upper[n_f:], pe, terms)
        e_lo, e_hi = self._fixed(terms)
        bupper = np.concatenate([upper[:n_f] / d, e_hi, np.full(n, DAQP_INF), row_hi])
        blower = np.concatenate([lower[:n_f] / d, e_lo, np.zeros(n), row_lo])
        sense = np.zeros(bupper.size, dtype=np.int32)
        sense[n_f : n_f + n] = DAQP_BINARY
        return (H_all, f_all, A, bupper, blower, sense), d, T_d, t_d

    def _cost(self, H: np.ndarray, f: np.ndarray, terms: EngineTerms) -> tuple[np.ndarray, np.ndarray]:
        """The cost over y: the scaled QP's, the binaries' and the starts' (eps x^2 / 2 - eps x / 2: exact at 0, 1)."""
        n, n_f = self.n, H.shape[0]
        n_y = n_f + 2 * n
        start = np.broadcast_to(np.asarray(terms.start_cost, dtype=float), (n,))
        # a start's curvature no larger than its cost keeps s at its bound; with no start cost s has no rows
        eps_s = np.where(start > 0, np.minimum(BINARY_CURVATURE, start), BINARY_CURVATURE)
        H_all = np.zeros((n_y, n_y))
        H_all[:n_f, :n_f] = H
        H_all[np.arange(n_f, n_f + n), np.arange(n_f, n_f + n)] = BINARY_CURVATURE
        H_all[np.arange(n_f + n, n_y), np.arange(n_f + n, n_y)] = eps_s
        f_all = np.concatenate([f, terms.on_cost - 0.5 * BINARY_CURVATURE, np.where(start > 0, start - 0.5 * eps_s, 0)])
        f_all[n_f + n - 1] += terms.terminal
        return H_all, f_all

    def _rows(
        self, G: np.ndarray, lower: np.ndarray, upper: np.ndarray, pe: tuple[np.ndarray, np.ndarray], terms: EngineTerms
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The general rows over y and their bounds: the QP's, but each engine power bound row replaced by
        P_e,k - P_max e_k <= 0 and, where the row also bounded P_e,k from below (a dependent engine power) or
        P_min > 0, P_e,k - P_min e_k >= 0; then the starts' and minimum times' rows."""
        n, (m, n_f) = self.n, G.shape
        rows_pe, sigma = pe
        rows, rows_lo, rows_hi = self._binary_rows(terms)
        if not np.any(np.asarray(terms.start_cost) > 0):
            rows, rows_lo, rows_hi = rows[n:], rows_lo[n:], rows_hi[n:]  # the start rows are the first n
        # P_e,k = sigma G_r z + c_k (at a zero bound the bound side reads P_e,k <= 0)
        c = np.where(sigma > 0, -upper[rows_pe], lower[rows_pe])
        other = np.where(sigma > 0, lower[rows_pe], -upper[rows_pe])  # the row's other side: -c if P_e,k >= 0
        bounded = other > -DAQP_INF / 2
        if np.any(bounded & (np.abs(other + c) > 1e-9 * np.maximum(1.0, np.abs(c)))):
            raise SolverError("an engine power bound row bounds the power from below by other than 0")
        below = np.flatnonzero(bounded | (terms.power_min_kw > 0))
        G_pe = sigma[:, None] * G[rows_pe]
        A = np.zeros((m + n + len(rows) + below.size, n_f + 2 * n))
        A[:m, :n_f] = G
        row_lo, row_hi = lower.copy(), upper.copy()
        row_lo[rows_pe], row_hi[rows_pe] = -DAQP_INF, DAQP_INF  # replaced by the rows below
        A[m : m + n, :n_f] = G_pe
        A[m + np.arange(n), n_f + np.arange(n)] = -terms.power_max_kw
        A[m + n : m + n + len(rows), n_f:] = rows
        base = m + n + len(rows)
        A[base:, :n_f] = G_pe[below]
        A[base + np.arange(below.size), n_f + below] = -terms.power_min_kw
        return (
            A,
            np.concatenate([row_lo, np.full(n, -DAQP_INF), rows_lo, -c[below]]),
            np.concatenate([row_hi, -c, rows_hi, np.full(below.size, DAQP_INF)]),
        )

    def _load(self, data: tuple, bound: float = DAQP_INF, same_matrices: bool = False) -> int:
        """``data`` into the workspace (set up again only when its shape changes), with ``bound`` on the cost;
        ``same_matrices``: H, f and A are those loaded last (only the bounds and sense flags are sent)."""
        shape = data[2].shape
        if self._model is not None and shape == self._shape:  # the workspace reused; the sense flags start afresh
            self._model.settings = {**DAQP_SETTINGS, "fval_bound": bound}
            if same_matrices:
                return self._model.update(None, None, None, *data[3:])
            return self._model.update(*data)
        self._model, self._shape = daqp.Model(), shape
        self._model.settings = {**DAQP_SETTINGS, "fval_bound": bound}
        return self._model.setup(*data)[0]

    def _incumbent_bound(self, data: tuple, incumbent: np.ndarray) -> tuple[float, np.ndarray | None]:
        """The MIQP's cost at ``incumbent`` (its binaries fixed, within the bounds the engine's age sets), raised by
        :data:`INCUMBENT_MARGIN`, and the solution there; (DAQP_INF, None) where that sequence is infeasible."""
        H, f, A, bupper, blower, sense = data
        n_f, n = self.dense._n_f, self.n
        e = slice(n_f, n_f + n)
        fixed_upper, fixed_lower = bupper.copy(), blower.copy()
        fixed_upper[e] = np.minimum(bupper[e], incumbent)
        fixed_lower[e] = np.maximum(blower[e], incumbent)
        if self._load((H, f, A, fixed_upper, fixed_lower, np.zeros_like(sense))) < 0:
            self._model = None
            return DAQP_INF, None
        y, cost, exitflag, _ = self._model.solve()
        if exitflag != 1:
            return DAQP_INF, None
        return cost + INCUMBENT_MARGIN * max(1.0, abs(cost)), y

    def solve(self, values: StepValues, terms: EngineTerms, incumbent: np.ndarray | None = None) -> SolveResult:
        """The MIQP at ``values`` (the engine's bound ignored: the binaries bound the engine power) and ``terms``; the
        sequence found in :attr:`last_pattern`. ``incumbent``: a sequence to bound the search with (module
        docstring); it does not change the answer."""
        assembled = self._assemble(values, terms)
        if assembled is None:
            return SolveResult(False, "miqp_semidefinite", None)
        data, d, T_d, t_d = assembled
        bound, known = DAQP_INF, None
        if incumbent is not None:
            bound, known = self._incumbent_bound(data, incumbent)
        flag = self._load(data, bound, same_matrices=known is not None)
        if flag < 0:
            self._model = None
            return SolveResult(False, f"daqp_setup_{flag}", None)
        y, _, exitflag, info = self._model.solve()
        self.last_nodes = int(info.get("nodes", 0))
        self.last_was_incumbent = exitflag == DAQP_INFEASIBLE and known is not None
        if self.last_was_incumbent:  # nothing beats the known sequence: it is the optimum
            y, exitflag = known, 1
        if exitflag != 1:
            self._model = None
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
    ``planned``: the start-stop DP on the reference (its V(SOC, on) - V(SOC, off) at step t + N, at the SOC the
    linearisation predicts there), or, where the controller knows nothing beyond its horizon, half a start
    (``engine_planner.HorizonOnlyPlan``). Where the MIQP has no solution (a minimum time the battery cannot keep),
    the plan's sequence (the DP's; every step free without one) is solved instead, counted in ``fallbacks`` and said
    in the step's ``solver_status``.
    """

    def __init__(self, case: Case, planned: EngineTimePlan) -> None:
        self.case, self.planned = case, planned
        scenario = case.scenario
        self.pt = case.powertrain
        self.objectives = objective_set(scenario.controller.objectives)
        self.dt = scenario.controller.dt_s
        self.n = scenario.controller.horizon_steps
        self._miqp: MiqpEngineSolver | None = None
        self.fallbacks = 0
        """Solves where the MIQP failed and the DP's sequence was solved instead."""
        self._solved: tuple[int, np.ndarray] | None = None  # (step, sequence) of the last solve

    def incumbent(self, t: int) -> np.ndarray | None:
        """A known sequence for the solve at step ``t``: the last solve's, as it was (another SQP iteration of the
        same step) or shifted by one step (the step after); None otherwise."""
        if self._solved is None:
            return None
        step, pattern = self._solved
        if step == t:
            return pattern
        if step == t - 1:
            return np.concatenate((pattern[1:], pattern[-1:]))
        return None

    @property
    def miqp(self) -> MiqpEngineSolver:
        if self._miqp is None:
            dense = make_solver(self.case, lambda: build_horizon_problem(self.case), "dense")
            self._miqp = MiqpEngineSolver(dense, self.n)
        return self._miqp

    def apply(self, values: StepValues, obs: Observation, horizon: int, power_max_kw: float) -> bool:
        """Nothing to plan before the solve (the MIQP decides); whether the engine may run now."""
        return True

    def release(self, values: StepValues, power_max_kw: float) -> bool:
        """As the DP planner's: every step may run the engine."""
        return self.planned.release(values, power_max_kw)

    def terms(self, values: StepValues, obs: Observation, bar: dict) -> EngineTerms:
        """The on/off's terms at ``values`` linearised at ``bar`` (its ``pe`` and ``soc_end``).

        The terminal value: the DP's V(SOC_N, on) - V(SOC_N, off), in grams between minus a start's fuel and 0,
        is that fraction of a start saved; it is priced as that fraction of the set's own cost of a start at the
        horizon's last step (for the energy set, w2 times the grams).
        """
        pt, rule = self.pt, self.pt.engine
        pe_bar = np.clip(bar["pe"], 0.0, pt.genset.power_max_kw)
        on_cost, start_cost = self.objectives.engine_step_costs(values, self.case.scenario, pt, pe_bar)
        start = np.broadcast_to(np.asarray(start_cost, dtype=float), (self.n,))
        terminal = 0.0
        if rule.start_fuel_g > 0:
            saved_g = self.planned.terminal_value(obs.t + self.n, float(bar["soc_end"]))
            terminal = saved_g / rule.start_fuel_g * float(start[-1])
        return EngineTerms(
            np.asarray(on_cost, dtype=float),
            start.copy(),
            terminal,
            obs.engine_on,
            obs.engine_steps,
            rule.min_on_steps(self.dt),
            rule.min_off_steps(self.dt),
            pt.genset.power_max_kw,
            rule.power_min_kw,
        )

    def solve(self, solver: HorizonSolver, values: StepValues, obs: Observation, bar: dict) -> SolveResult:
        """The MIQP for the sequence, then the controller's own QP at that sequence for the moves (the branch and
        bound's leaf solves agree with it to about 1e-5 m/s^2 only; not where the engine has a least power while on,
        which the QP does not know); ``values[ENGINE_MAX]`` set to P_max e_k of the
        sequence and ``values[ENGINE_TERMINAL]`` to the terminal value it carried (the controller's own problem,
        for a check to cost sequences on)."""
        terms = self.terms(values, obs, bar)
        pmax = self.pt.genset.power_max_kw
        result = self.miqp.solve(values, terms, self.incumbent(obs.t))
        if result.ok:
            self._solved = (obs.t, self.miqp.last_pattern)
            values[ENGINE_MAX] = pmax * self.miqp.last_pattern
            values[ENGINE_TERMINAL] = terms.terminal
            if terms.power_min_kw > 0:  # the QP has no least engine power while on: the MIQP's own moves keep it
                return result
            polished = solver.solve(values)
            return polished if polished.ok else result
        self.fallbacks += 1
        self.planned.apply(values, obs, self.n, pmax)
        self._solved = (obs.t, (np.asarray(values[ENGINE_MAX]) > 0).astype(float))
        values[ENGINE_TERMINAL] = 0.0
        planned = solver.solve(values)
        if not planned.ok:
            return planned
        return SolveResult(True, f"optimal, on/off by the DP plan ({result.status})", planned.z)  # the step says so
