"""Solving the parametrised horizon problem: the cvxpy reference path and the fast path.

Fast path. Under DPP the map from parameter values to the solver's data (P, q, A, b) is affine.
It is obtained once, through cvxpy's public ``Problem.get_problem_data``, by probing the problem
at the zero parameter vector and at every unit vector, and is checked at a random point (a
changed cvxpy that breaks the assumption fails loudly here, not silently later). Each solve then
costs four sparse products and one in-place update of a persistent Clarabel solver. The compiled
map depends only on the scenario, so it is cached per process and shared by runs that differ in
weights alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import clarabel
import numpy as np
import scipy.sparse as sp

from pareto_shev.cache import MemoryCache
from pareto_shev.control.horizon.horizon_problem import HorizonProblem
from pareto_shev.errors import SolverError
from pareto_shev.model.components.step_blocks import StepValues

CLARABEL_SETTINGS = {
    "presolve_enable": False,  # in-place data updates need the problem as given
    "input_sparse_dropzeros": False,
    "verbose": False,
}


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve: ``ok`` only when the solver reports an accurate optimum."""

    ok: bool
    status: str
    z: np.ndarray | None


class HorizonSolver(Protocol):
    def solve(self, values: StepValues) -> SolveResult: ...

    def reset(self) -> None: ...


class CvxpySolver:
    """Reference backend: set Parameter values and call ``problem.solve`` (DPP cache reused)."""

    def __init__(self, hp: HorizonProblem) -> None:
        self.hp = hp

    def reset(self) -> None:
        """Nothing to forget: every call re-solves from scratch."""

    def solve(self, values: StepValues) -> SolveResult:
        import cvxpy as cp

        for block, param in self.hp.params.items():
            param.value = values[block]
        try:
            self.hp.problem.solve(solver=cp.CLARABEL, **{k: v for k, v in CLARABEL_SETTINGS.items() if k != "verbose"})
        except cp.error.SolverError as exc:
            return SolveResult(False, f"solver_error: {str(exc).splitlines()[0]}", None)
        status = self.hp.problem.status
        if status != cp.OPTIMAL:
            return SolveResult(False, status, None)
        return SolveResult(True, status, np.array(self.hp.z.value, dtype=float))


@dataclass
class CompiledMap:
    """theta -> solver data, with theta = [flattened parameters..., 1]."""

    P: sp.csr_matrix  # rows: nonzeros of triu(P) in CSC order
    q: sp.csr_matrix
    A: sp.csr_matrix  # rows: nonzeros of A in CSC order
    b: sp.csr_matrix
    P_pattern: sp.csc_matrix
    A_pattern: sp.csc_matrix
    n_z: int
    weight_columns: np.ndarray  # columns of theta that the weights occupy
    n_eq: int  # the first n_eq rows of A are equalities (the zero cone), the rest A x <= b

    @property
    def cones(self) -> list:
        """Clarabel's cones (built on demand: the map is cached on disk, cones do not pickle)."""
        n_ineq = self.A_pattern.shape[0] - self.n_eq
        return [cone(n) for n, cone in ((self.n_eq, clarabel.ZeroConeT), (n_ineq, clarabel.NonnegativeConeT)) if n]


def _param_layout(hp: HorizonProblem) -> list[tuple[str, int, int]]:
    layout, offset = [], 0
    for param in hp.param_order:
        size = int(np.prod(param.shape)) if param.shape else 1
        layout.append((param.name(), offset, size))
        offset += size
    return layout


def _theta(layout: list[tuple[str, int, int]], values: StepValues) -> np.ndarray:
    """The parameter vector of ``values`` (their own: the compiled order), checked against the compiled layout."""
    theta = values.theta
    if theta.size != layout[-1][1] + layout[-1][2] + 1:
        raise SolverError(
            f"the step values hold {theta.size - 1} parameters, the compiled problem {layout[-1][1] + layout[-1][2]}"
        )
    return theta


def check_layout(layout: list[tuple[str, int, int]], values: StepValues) -> None:
    """Raise unless ``values`` lay their parameters out as the compiled ``layout`` (names, offsets, sizes)."""
    offset, own = 0, []
    for block in values.parameters():
        own.append((block.name, offset, block.size(values.horizon)))
        offset += block.size(values.horizon)
    if own != [tuple(x) for x in layout]:
        raise SolverError(f"the step values' layout {own} is not the compiled problem's {layout}")


def _data_at(
    hp: HorizonProblem, layout, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, object]:
    import cvxpy as cp

    for (_, offset, size), param in zip(layout, hp.param_order):
        val = theta[offset : offset + size]
        param.value = val[0] if param.shape == () else val.reshape(param.shape)
    data, _, _ = hp.problem.get_problem_data(cp.CLARABEL)
    P = sp.triu(sp.csc_matrix(data["P"])).toarray() if data.get("P") is not None else None
    return (
        P,
        np.asarray(data["c"], dtype=float),
        sp.csc_matrix(data["A"]).toarray(),
        np.asarray(data["b"], dtype=float),
        data["dims"],
    )


def compile_map(hp: HorizonProblem, seed: int = 0) -> CompiledMap:
    """Probe ``hp`` at theta = e_const and at every unit vector; check at one random theta."""
    layout = _param_layout(hp)
    n_theta = layout[-1][1] + layout[-1][2]
    base = np.zeros(n_theta + 1)
    base[-1] = 1.0
    P0, q0, A0, b0, dims = _data_at(hp, layout, base)
    n_x = A0.shape[1]
    if n_x != hp.z.size:
        raise SolverError(
            f"cvxpy produced {n_x} solver variables for {hp.z.size} decisions; the fast backend assumes they "
            "coincide (cvxpy's canonicalisation changed): use controller.backend = 'cvxpy'"
        )
    probes = {"P": [P0.ravel(order="F")], "q": [q0], "A": [A0.ravel(order="F")], "b": [b0]}
    for j in range(n_theta):
        theta = base.copy()
        theta[j] = 1.0
        P, q, A, b, _ = _data_at(hp, layout, theta)
        probes["P"].append(P.ravel(order="F"))
        probes["q"].append(q)
        probes["A"].append(A.ravel(order="F"))
        probes["b"].append(b)

    def tensor(stack: list[np.ndarray], shape: tuple[int, int] | None):
        values = np.array(stack)  # (n_theta + 1, size)
        coeff = values[1:] - values[0]  # column j's coefficient
        full = np.vstack([coeff, values[0]]).T  # (size, n_theta + 1), constant last
        if shape is None:
            return sp.csr_matrix(full), None
        nonzero = np.flatnonzero(np.any(values != 0.0, axis=0))  # CSC order, since raveled by column
        rows, cols = np.unravel_index(nonzero, shape, order="F")
        pattern = sp.csc_matrix((np.ones(nonzero.size), (rows, cols)), shape=shape)
        pattern.sort_indices()
        # csc_matrix from COO sorts by column then row, matching the order of ``nonzero``.
        return sp.csr_matrix(full[nonzero]), pattern

    TP, P_pattern = tensor(probes["P"], (n_x, n_x))
    Tq, _ = tensor(probes["q"], None)
    TA, A_pattern = tensor(probes["A"], A0.shape)
    Tb, _ = tensor(probes["b"], None)
    if dims.soc or dims.exp or dims.psd or dims.p3d:
        raise SolverError("the horizon problem unexpectedly needs cones beyond zero and nonnegative")
    weights = {b.name for b in hp.blocks if b.weight}
    weight_cols = np.concatenate([np.arange(o, o + s) for name, o, s in layout if name in weights])
    cmap = CompiledMap(TP, Tq, TA, Tb, P_pattern, A_pattern, n_x, weight_cols, int(dims.zero))

    rng = np.random.default_rng(seed)
    theta = np.concatenate([rng.uniform(0.1, 1.0, n_theta), [1.0]])
    P, q, A, b, _ = _data_at(hp, layout, theta)
    for name, dense, T, pattern in (("A", A, TA, A_pattern), ("P", P, TP, P_pattern)):
        rebuilt = sp.csc_matrix((T @ theta, pattern.indices, pattern.indptr), shape=pattern.shape).toarray()
        if not np.allclose(rebuilt, dense, rtol=1e-9, atol=1e-9):
            raise SolverError(f"cvxpy's parameter map is not affine in {name} as the fast backend assumes")
    if not (np.allclose(Tq @ theta, q, atol=1e-9) and np.allclose(Tb @ theta, b, atol=1e-9)):
        raise SolverError("cvxpy's parameter map is not affine in q or b as the fast backend assumes")
    return cmap


COMPILED_MAPS: MemoryCache[CompiledMap] = MemoryCache("compiled-map", size=16)


def compiled_map(hp: HorizonProblem) -> CompiledMap:
    """:func:`compile_map` of ``hp``, once per process and structure (``hp.key``; every backend shares it)."""
    return COMPILED_MAPS.get_or_build(hp.key, lambda: compile_map(hp))


class FastClarabelSolver:
    """One persistent Clarabel solver fed by the compiled affine map.

    ``settings`` override :data:`CLARABEL_SETTINGS` (the agreement tests tighten the tolerances).
    """

    def __init__(
        self,
        hp: HorizonProblem | None = None,
        *,
        compiled: tuple[CompiledMap, list[tuple[str, int, int]]] | None = None,
        **settings: object,
    ) -> None:
        if compiled is None:
            if hp is None:
                raise SolverError("FastClarabelSolver needs a horizon problem or its compiled map")
            compiled = (compiled_map(hp), _param_layout(hp))
        self.cmap, self.layout = compiled
        self._solver: clarabel.DefaultSolver | None = None
        self._last_weights: np.ndarray | None = None
        self.last_clarabel_s = 0.0  # time of the last Clarabel solve alone (timed here, see module doc)
        self.settings = clarabel.DefaultSettings()
        for name, value in {**CLARABEL_SETTINGS, **settings}.items():
            setattr(self.settings, name, value)

    def reset(self) -> None:
        """Drop the persistent Clarabel solver: the next solve sets it up afresh.

        Clarabel keeps the equilibration computed at setup for every in-place update, so a run
        must not inherit a solver set up by another run, or its result would depend on history.
        """
        self._solver = None
        self._last_weights = None

    def _matrices(self, theta: np.ndarray) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        m = self.cmap
        P = sp.csc_matrix((m.P @ theta, m.P_pattern.indices, m.P_pattern.indptr), shape=m.P_pattern.shape)
        A = sp.csc_matrix((m.A @ theta, m.A_pattern.indices, m.A_pattern.indptr), shape=m.A_pattern.shape)
        return P, A

    def solve(self, values: StepValues) -> SolveResult:
        m = self.cmap
        if self._solver is None:
            check_layout(self.layout, values)
        theta = _theta(self.layout, values)
        q = m.q @ theta
        b = m.b @ theta
        weights = theta[m.weight_columns]
        if self._solver is None:
            P, A = self._matrices(theta)
            self._solver = clarabel.DefaultSolver(P, q, A, b, m.cones, self.settings)
        elif self._last_weights is not None and np.array_equal(weights, self._last_weights):
            self._solver.update(q=q, A=m.A @ theta, b=b)
        else:
            self._solver.update(P=m.P @ theta, q=q, A=m.A @ theta, b=b)
        self._last_weights = weights
        t0 = time.perf_counter()
        sol = self._solver.solve()
        self.last_clarabel_s = time.perf_counter() - t0
        status = str(sol.status)
        if status != "Solved":
            return SolveResult(False, status, None)
        return SolveResult(True, "optimal", np.asarray(sol.x, dtype=float))
