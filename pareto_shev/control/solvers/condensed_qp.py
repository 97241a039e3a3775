"""The dense backend: the horizon QP condensed onto its free decisions and solved by DAQP.

The condensed problem is derived from cvxpy's own data, through the same compiled affine map
(:func:`pareto_shev.control.solvers.solvers.compile_map`) the Clarabel fast path uses, so the two
backends cannot drift apart: whatever the horizon problem says, both solve it.

Structure (found once per compiled map, from the data, not assumed from the model's text):
the equality rows E x = e determine the dependent decisions (the predicted states and the
engine power) from the free ones z_f (accelerations, battery powers, the energy set's floor
slack): with E = [E_f, E_d] by columns and E_d square and nonsingular,

    x = T z_f + t,  T = [I; -E_d^-1 E_f],  t = [0; E_d^-1 e].

The cost 0.5 x'P x + q'x becomes 0.5 z_f'(T'P T) z_f + (T'(P t + q))' z_f (P is diagonal in
both objective sets, which the map checks) and the inequality rows G x <= g become
(G T) z_f <= g - G t. Pairs of rows that bound the same expression from both sides are merged
into one two-sided row, and rows that bound a single free decision by constants become DAQP's
simple bounds. E_d is lower triangular once its rows and columns are put in forward-substitution
order (found from its sparsity), so each solve is one triangular solve with n_f + 1 right-hand
sides plus a few small products, then one DAQP solve warm-started from the previous active set.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import daqp
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.lapack import dtrtrs

from pareto_shev.cache import MemoryCache, load_arrays, save_arrays
from pareto_shev.config.scenario import Scenario
from pareto_shev.control.horizon.horizon_problem import HorizonProblem, structure_key
from pareto_shev.control.horizon.layout import HORIZON_BLOCKS
from pareto_shev.control.solvers.solvers import (
    CompiledMap,
    FastClarabelSolver,
    SolveResult,
    _param_layout,
    _theta,
    check_layout,
    compiled_map,
)
from pareto_shev.errors import SolverError
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.scenario_powertrain import Case

DAQP_INF = 1e30
"""DAQP's 'no bound' (its DAQP_INF)."""

DAQP_NONCONVEX = -5
"""DAQP's exit flag for a Hessian it cannot factor as positive definite."""

DAQP_SETTINGS = {"primal_tol": 1e-9, "dual_tol": 1e-12, "iter_limit": 1000}
"""Tighter than DAQP's defaults (1e-6 primal): the backends must agree to 1e-6 over whole closed loops."""


@dataclass
class CondensedLayout:
    """Index sets of the condensing, found once from a compiled map (see module docstring)."""

    free: np.ndarray  # columns of x that are free decisions (z_f)
    dep: np.ndarray  # columns of x fixed by the equality rows
    eq_rows: np.ndarray
    upper_rows: np.ndarray  # inequality row r: G_r x <= g_r, two-sided with lower_rows (or -1)
    lower_rows: np.ndarray  # row r' with G_r' = -G_r (its bound is -g_r'), -1 when one-sided
    simple_upper: np.ndarray  # simple bounds of the free decisions (constant rows +-z_j <= g)
    simple_lower: np.ndarray
    n_x: int
    triangular: tuple[np.ndarray, np.ndarray] | None  # (rows, cols) making E_d lower triangular


def _dense(values: np.ndarray, pattern) -> np.ndarray:
    out = np.zeros(pattern.shape)
    rows = pattern.indices
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    out[rows, cols] = values
    return out


def condensed_layout(hp: HorizonProblem, cmap: CompiledMap, seed: int = 1) -> CondensedLayout:
    """Find the free/dependent split, the two-sided row pairs and the simple bounds of ``hp``."""
    sl = hp.slices()
    n_x = cmap.n_z
    free = np.concatenate([np.arange(n_x)[sl[b]] for b in hp.free_blocks] + [hp.layout.after(HORIZON_BLOCKS[-1])])
    dep = np.setdiff1d(np.arange(n_x), free)
    eq_rows = np.arange(cmap.n_eq)
    if eq_rows.size != dep.size:
        raise SolverError(
            f"the dense backend needs as many equality rows as dependent decisions ({eq_rows.size} vs {dep.size})"
        )
    samples = _checked_samples(cmap, eq_rows, dep, np.random.default_rng(seed))
    ineq = np.arange(cmap.n_eq, samples[0][0].shape[0])
    bounds, general = _simple_bounds(samples, ineq, free)
    uppers, lowers = _row_pairs(samples, general)
    simple_upper = np.full(free.size, DAQP_INF)
    simple_lower = np.full(free.size, -DAQP_INF)
    b0 = samples[0][1]
    for (j, sign), r in bounds.items():
        if sign > 0:
            simple_upper[j] = b0[r]
        else:
            simple_lower[j] = -b0[r]
    structure = np.zeros((eq_rows.size, dep.size), dtype=bool)
    for A, _ in samples:
        structure |= A[np.ix_(eq_rows, dep)] != 0.0
    return CondensedLayout(
        free,
        dep,
        eq_rows,
        np.array(uppers),
        np.array(lowers),
        simple_upper,
        simple_lower,
        n_x,
        triangular_order(structure),
    )


def _checked_samples(
    cmap: CompiledMap, eq_rows: np.ndarray, dep: np.ndarray, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The constraint data (A, b) at two random parameter points, after checking what the dense backend assumes:
    a regular dependent block and a diagonal cost Hessian."""
    n_theta = cmap.A.shape[1]
    samples = []
    for _ in range(2):
        theta = np.concatenate([rng.uniform(0.1, 1.0, n_theta - 1), [1.0]])
        samples.append((_dense(cmap.A @ theta, cmap.A_pattern), cmap.b @ theta))
    for A, _ in samples:
        if abs(np.linalg.det(A[np.ix_(eq_rows, dep)])) < 1e-12:
            raise SolverError("the dense backend's dependent block is singular at a random parameter point")
    P = _dense(cmap.P @ np.concatenate([rng.uniform(0.1, 1.0, n_theta - 1), [1.0]]), cmap.P_pattern)
    if np.count_nonzero(P - np.diag(np.diag(P))):
        raise SolverError("the dense backend assumes a diagonal cost Hessian; use controller.backend = 'fast'")
    return samples


def _simple_bounds(samples: list, ineq: np.ndarray, free: np.ndarray) -> tuple[dict[tuple[int, int], int], list[int]]:
    """The inequality rows that are constant bounds on one free decision ((position, sign) -> row), and the rest."""
    free_pos = {int(c): i for i, c in enumerate(free)}
    varying = [np.any(samples[0][0][r] != samples[1][0][r]) or samples[0][1][r] != samples[1][1][r] for r in ineq]
    bounds: dict[tuple[int, int], int] = {}
    general: list[int] = []
    for r, moves in zip(ineq, varying):
        row = samples[0][0][r]
        nz = np.flatnonzero(row)
        if not moves and nz.size == 1 and int(nz[0]) in free_pos and abs(row[nz[0]]) == 1.0:
            key = (free_pos[int(nz[0])], int(np.sign(row[nz[0]])))
            if key not in bounds:
                bounds[key] = int(r)
                continue
        general.append(int(r))
    return bounds, general


def _row_pairs(samples: list, general: list[int]) -> tuple[list[int], list[int]]:
    """The general rows as (upper, lower) pairs of one two-sided constraint (lower -1 where a row has none)."""
    uppers, lowers, used = [], [], set()
    for i, r in enumerate(general):
        if r in used:
            continue
        partner = -1
        for r2 in general[i + 1 :]:
            if r2 not in used and all(np.allclose(A[r], -A[r2], rtol=0, atol=0) for A, _ in samples):
                partner = r2
                break
        used.update({r, partner})
        uppers.append(r)
        lowers.append(partner)
    return uppers, lowers


def triangular_order(structure: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Row and column orders that make a square sparsity ``structure`` lower triangular, or None.

    Forward substitution order: repeatedly take a row with exactly one column not yet solved for.
    """
    n = structure.shape[0]
    solved = np.zeros(n, dtype=bool)
    row_done = np.zeros(n, dtype=bool)
    rows, cols = [], []
    for _ in range(n):
        open_counts = (structure & ~solved).sum(axis=1)
        candidates = np.flatnonzero((open_counts == 1) & ~row_done)
        if candidates.size == 0:
            return None
        r = int(candidates[0])
        c = int(np.flatnonzero(structure[r] & ~solved)[0])
        rows.append(r)
        cols.append(c)
        row_done[r] = True
        solved[c] = True
    return np.array(rows), np.array(cols)


@dataclass
class CondensingMap:
    """theta -> every dense block of the condensed QP, as one sparse product (views into its result)."""

    M: sp.csr_matrix
    blocks: dict[str, tuple[int, tuple[int, ...]]]  # name -> (offset, shape) in M @ theta ("L", "R" column-major)

    def evaluator(self) -> tuple[np.ndarray, dict[str, np.ndarray], object]:
        """A buffer y, views of its blocks, and ``fill(theta)`` that writes M @ theta into y.

        Rows of M that are empty stay zero, so ``fill`` computes only the others (one bincount).
        """
        y = np.zeros(self.M.shape[0])
        views = {}
        for name, (offset, shape) in self.blocks.items():
            size = int(np.prod(shape))
            order = "F" if name in ("L", "R") else "C"
            views[name] = y[offset : offset + size].reshape(shape, order=order)
        coo = self.M.tocoo()
        live, row_id = np.unique(coo.row, return_inverse=True)
        cols, coef, n_live = coo.col, coo.data, live.size

        def fill(theta: np.ndarray) -> None:
            y[live] = np.bincount(row_id, weights=coef * theta[cols], minlength=n_live)

        return y, views, fill


def condensing_map(cmap: CompiledMap, lay: CondensedLayout) -> CondensingMap:
    """Arrange the compiled map's rows so that ``M @ theta`` holds the blocks the condensing needs.

    Blocks: ``L`` (the dependent equality block, rows and columns in triangular order), ``R``
    ([E_f | e] in the same row order), ``G_f``, ``G_d`` (general inequality rows), ``upper``,
    ``lower`` (their bounds: b of the row, minus b of its mirror row or -inf), ``q_f``, ``q_d``,
    ``p_f``, ``p_d`` (linear cost and the cost Hessian's diagonal).
    """
    pattern = cmap.A_pattern
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    nnz_at = {(int(r), int(c)): k for k, (r, c) in enumerate(zip(pattern.indices, cols))}
    n_theta = cmap.A.shape[1]
    const = sp.csr_matrix(([1.0], ([0], [n_theta - 1])), shape=(1, n_theta))
    empty = sp.csr_matrix((1, n_theta))
    eq_rows, dep = lay.eq_rows, lay.dep
    if lay.triangular is not None:
        eq_rows, dep = lay.eq_rows[lay.triangular[0]], lay.dep[lay.triangular[1]]
    two_sided = lay.lower_rows >= 0

    def a_block(rows: np.ndarray, columns: np.ndarray) -> list:
        return [
            cmap.A[nnz_at[(int(r), int(c))]] if (int(r), int(c)) in nnz_at else empty for r in rows for c in columns
        ]

    p_pattern = cmap.P_pattern
    p_cols = np.repeat(np.arange(p_pattern.shape[1]), np.diff(p_pattern.indptr))
    diag_at = {int(c): k for k, (r, c) in enumerate(zip(p_pattern.indices, p_cols)) if r == c}

    def p_block(columns: np.ndarray) -> list:
        return [cmap.P[diag_at[int(c)]] if int(c) in diag_at else empty for c in columns]

    # L and R column-major, so that LAPACK gets them without a copy
    pieces: dict[str, tuple[list, tuple[int, ...]]] = {
        "L": ([row for c in dep for row in a_block(eq_rows, np.array([c]))], (dep.size, dep.size)),
        "R": (
            [row for c in lay.free for row in a_block(eq_rows, np.array([c]))] + [cmap.b[int(r)] for r in eq_rows],
            (dep.size, lay.free.size + 1),
        ),
        "G_f": (a_block(lay.upper_rows, lay.free), (lay.upper_rows.size, lay.free.size)),
        "G_d": (a_block(lay.upper_rows, dep), (lay.upper_rows.size, dep.size)),
        "upper": ([cmap.b[int(r)] for r in lay.upper_rows], (lay.upper_rows.size,)),
        "lower": (
            [-cmap.b[int(r)] if two else -DAQP_INF * const for r, two in zip(lay.lower_rows, two_sided)],
            (lay.upper_rows.size,),
        ),
        "q_f": ([cmap.q[int(c)] for c in lay.free], (lay.free.size,)),
        "q_d": ([cmap.q[int(c)] for c in dep], (dep.size,)),
        "p_f": (p_block(lay.free), (lay.free.size,)),
        "p_d": (p_block(dep), (dep.size,)),
    }
    rows, blocks, offset = [], {}, 0
    for name, (block_rows, shape) in pieces.items():
        rows.extend(block_rows)
        blocks[name] = (offset, shape)
        offset += len(block_rows)
    return CondensingMap(sp.csr_matrix(sp.vstack(rows)), blocks)


class DenseDaqpSolver:
    """The condensed horizon QP, one persistent DAQP workspace warm-started step to step."""

    def __init__(
        self,
        hp: HorizonProblem | None = None,
        *,
        structure: DenseStructure | None = None,
    ) -> None:
        if structure is None:
            if hp is None:
                raise SolverError("DenseDaqpSolver needs a horizon problem or its dense structure")
            structure = _structure_of(hp)
        self.structure = structure
        self.cmap, self.layout, self.lay, self.cond = (
            structure.cmap,
            structure.param_layout,
            structure.lay,
            structure.cond,
        )
        lay = self.lay
        self._dep = lay.dep if lay.triangular is None else lay.dep[lay.triangular[1]]
        self._n_f = lay.free.size
        m = lay.upper_rows.size
        self._upper = np.concatenate([lay.simple_upper, np.zeros(m)])
        self._lower = np.concatenate([lay.simple_lower, np.zeros(m)])
        self._diag = np.diag_indices(self._n_f)
        _, self._blk, self._fill = self.cond.evaluator()
        self._model: daqp.Model | None = None
        self._clarabel: FastClarabelSolver | None = None
        self.semidefinite_solves = 0
        """Solves handed to Clarabel because the condensed Hessian was singular (a zero cost weight)."""
        self.last_qp_s = 0.0
        self.last_iterations = 0

    def reset(self) -> None:
        """Forget the warm start: a run must not depend on the run before it."""
        self._model = None
        if self._clarabel is not None:
            self._clarabel.reset()

    def _semidefinite_solve(self, values: StepValues) -> SolveResult:
        """A solve whose condensed Hessian is singular, handed to Clarabel (counted)."""
        if self._clarabel is None:
            self._clarabel = FastClarabelSolver(compiled=(self.cmap, self.layout))
        self.semidefinite_solves += 1
        return self._clarabel.solve(values)

    def condense(self, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        """The condensed QP at the parameter vector ``theta``.

        Returns ``(H, f, G, upper, lower, T_d, t_d)``: cost 0.5 z'H z + f'z over the free
        decisions z, simple bounds then general rows ``lower <= [z; G z] <= upper``, and the
        dependent decisions x[dep] = T_d z + t_d (``dep`` in the solver's triangular order).
        """
        self._fill(theta)
        blk = self._blk
        n_f = self._n_f
        if self.lay.triangular is None:
            sol = sla.solve(blk["L"], blk["R"], check_finite=False)
        else:
            sol, info = dtrtrs(blk["L"], blk["R"], lower=1)
            if info != 0:
                raise SolverError(f"the dense backend's dependent block is singular (LAPACK info {info})")
        T_d = -sol[:, :n_f]
        t_d = sol[:, n_f]
        p_d = blk["p_d"]
        H = T_d.T @ (p_d[:, None] * T_d)
        H[self._diag] += blk["p_f"]
        f = blk["q_f"] + T_d.T @ (p_d * t_d + blk["q_d"])
        G_d = blk["G_d"]
        G = blk["G_f"] + G_d @ T_d
        Gt = G_d @ t_d
        upper, lower = self._upper.copy(), self._lower.copy()
        np.subtract(blk["upper"], Gt, out=upper[n_f:])
        np.subtract(blk["lower"], Gt, out=lower[n_f:])
        return H, f, G, upper, lower, T_d, t_d

    def solve(self, values: StepValues) -> SolveResult:
        if self._model is None:
            check_layout(self.layout, values)
        theta = _theta(self.layout, values)
        H, f, G, upper, lower, T_d, t_d = self.condense(theta)
        diag = np.diag(H)
        if not np.all(diag > 0.0):  # only positive semidefinite (a zero cost weight): interior point
            return self._semidefinite_solve(values)
        # Jacobi scaling z = D y: the weights span many decades (a corner weight is 1e-4, the
        # charge floor 1e4), and an active-set method's pivoting needs a unit diagonal to stay exact.
        d = 1.0 / np.sqrt(diag)
        H = H * d[:, None] * d[None, :]
        f = f * d
        G = G * d[None, :]
        n_f = self._n_f
        upper[:n_f] /= d
        lower[:n_f] /= d
        t0 = time.perf_counter()
        if self._model is None:
            self._model = daqp.Model()
            self._model.settings = DAQP_SETTINGS
            flag, _ = self._model.setup(H, f, G, upper, lower)
            if flag < 0:
                self._model = None
                return SolveResult(False, f"daqp_setup_{flag}", None)
        else:
            self._model.update(H=H, f=f, A=G, bupper=upper, blower=lower)
        z, _, exitflag, info = self._model.solve()
        self.last_qp_s = time.perf_counter() - t0
        self.last_iterations = int(info["iterations"])
        if exitflag == DAQP_NONCONVEX:
            self._model = None
            return self._semidefinite_solve(values)
        if exitflag != 1:
            self._model = None  # a failed workspace is no warm start
            return SolveResult(False, f"daqp_exitflag_{exitflag}", None)
        z = z * d
        x = np.empty(self.lay.n_x)
        x[self.lay.free] = z
        x[self._dep] = T_d @ z + t_d
        return SolveResult(True, "optimal", x)


@dataclass
class DenseStructure:
    """Everything the dense backend needs of one scenario's horizon problem (stored as plain arrays)."""

    cmap: CompiledMap
    param_layout: list[tuple[str, int, int]]
    lay: CondensedLayout
    cond: CondensingMap

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays (sparse matrices as their CSR/CSC parts) and JSON metadata: the disk form, no pickle."""
        arrays: dict[str, np.ndarray] = {}

        def sparse(name: str, m: sp.spmatrix) -> None:
            arrays[f"{name}.data"], arrays[f"{name}.indices"], arrays[f"{name}.indptr"] = m.data, m.indices, m.indptr
            arrays[f"{name}.shape"] = np.array(m.shape)

        c, lay = self.cmap, self.lay
        for name in ("P", "q", "A", "b"):
            sparse(f"cmap.{name}", getattr(c, name))
        sparse("cmap.P_pattern", c.P_pattern)
        sparse("cmap.A_pattern", c.A_pattern)
        sparse("cond.M", self.cond.M)
        arrays["cmap.weight_columns"] = c.weight_columns
        for name in ("free", "dep", "eq_rows", "upper_rows", "lower_rows", "simple_upper", "simple_lower"):
            arrays[f"lay.{name}"] = getattr(lay, name)
        if lay.triangular is not None:
            arrays["lay.triangular_rows"], arrays["lay.triangular_cols"] = lay.triangular
        meta = {
            "n_z": c.n_z,
            "n_eq": c.n_eq,
            "n_x": lay.n_x,
            "param_layout": [list(x) for x in self.param_layout],
            "blocks": {k: [o, list(shape)] for k, (o, shape) in self.cond.blocks.items()},
        }
        return arrays, meta

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> DenseStructure:
        """The inverse of :meth:`to_arrays`."""

        def sparse(name: str, kind):
            parts = (arrays[f"{name}.data"], arrays[f"{name}.indices"], arrays[f"{name}.indptr"])
            return kind(parts, shape=tuple(int(x) for x in arrays[f"{name}.shape"]))

        cmap = CompiledMap(
            *(sparse(f"cmap.{n}", sp.csr_matrix) for n in ("P", "q", "A", "b")),
            sparse("cmap.P_pattern", sp.csc_matrix),
            sparse("cmap.A_pattern", sp.csc_matrix),
            int(meta["n_z"]),
            arrays["cmap.weight_columns"],
            int(meta["n_eq"]),
        )
        triangular = None
        if "lay.triangular_rows" in arrays:
            triangular = (arrays["lay.triangular_rows"], arrays["lay.triangular_cols"])
        names = ("free", "dep", "eq_rows", "upper_rows", "lower_rows", "simple_upper", "simple_lower")
        lay = CondensedLayout(*(arrays[f"lay.{n}"] for n in names), int(meta["n_x"]), triangular)
        blocks = {k: (int(o), tuple(int(x) for x in shape)) for k, (o, shape) in meta["blocks"].items()}
        layout = [(str(n), int(o), int(z)) for n, o, z in meta["param_layout"]]
        return cls(cmap, layout, lay, CondensingMap(sparse("cond.M", sp.csr_matrix), blocks))


def _compile_structure(hp: HorizonProblem) -> DenseStructure:
    cmap = compiled_map(hp)  # shared with the Clarabel path in this process
    lay = condensed_layout(hp, cmap)
    return DenseStructure(cmap, _param_layout(hp), lay, condensing_map(cmap, lay))


STRUCTURES: MemoryCache[DenseStructure] = MemoryCache("dense-structure", size=16)
"""Dense structures of this process, by :func:`~pareto_shev.control.horizon.horizon_problem.structure_key`."""


def _structure_of(hp: HorizonProblem) -> DenseStructure:
    return STRUCTURES.get_or_build(hp.key, lambda: _compile_structure(hp))


def dense_structure(subject: Scenario | Case, build: Callable[[], HorizonProblem]) -> DenseStructure:
    """The scenario's dense structure: from this process, else from the disk cache, else compiled.

    Keyed by :func:`structure_key` (no cvxpy needed to find it), so a worker process that finds it on
    disk never imports cvxpy or probes it: the start-up of a parallel sweep. ``build`` makes the cvxpy
    problem when it must be compiled. The disk form is ``.npz`` + JSON (``pareto_shev.cache``); an
    unreadable entry is compiled again and replaced.
    """
    key = structure_key(subject)
    found = STRUCTURES.get(key)
    if found is not None:
        return found
    name = f"dense-{key[:40]}"
    structure = None
    stored = load_arrays(name)
    if stored is not None:
        try:
            structure = DenseStructure.from_arrays(*stored)
        except (KeyError, ValueError, TypeError, IndexError):  # a damaged or foreign entry: compile again
            structure = None
    if structure is None:
        hp = build()
        if hp.key != key:
            raise SolverError("the horizon problem was built from another scenario than the one asked for")
        structure = _compile_structure(hp)
        save_arrays(name, *structure.to_arrays())
    return STRUCTURES.put(key, structure)
