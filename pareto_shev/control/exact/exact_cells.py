"""The exact horizon problem one pattern of map cells at a time: smooth NLPs whose optimum on a piecewise map is
found by a local search across the cells' edges.

A tabulated map (the motor's efficiency over speed and torque, the battery's OCV over SOC, a tabulated fuel
curve) is bilinear (linear) inside each cell of its grid and has kinks on the grid lines; IPOPT on the
interpolant stalls where an optimum sits on one (it does, on ``ddp_shev``'s motor map: at cruise the optimum
holds the torque on a grid line). Here each read of a table at step k is one polynomial a + b x + c y + d x y
of the cell a *pattern* assigns to it, with the read's inputs held in that cell by box rows; the motor's
motoring or generating branch of each step (and, where the engine power follows the battery's, the branch
where regeneration saturates at the charge limit) is part of the pattern. Every NLP of one pattern is smooth
and exact inside its cells. The search starts at the pattern of a start plan and moves one read (or one
step's branch) at a time into the neighbouring cell across an edge the solution presses against, while the
cost falls: it ends at a point no single move across an edge improves (a local optimum of the exact problem
across cells).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pareto_shev.model.components.tables import (
    Table1D,
    Table2D,
    axis_cell,
    axis_cell_bounds,
    bilinear_cell_coefficients,
    line_cell_coefficients,
    mirrored_grid,
    mirrored_line,
)

BRANCHES = ("t", "r", "s")
"""A step's branch: the motor motoring ("t", wheel power >= 0), generating ("r"), or generating with the
regeneration clipped at the battery's charge limit ("s": only where the engine power is not a decision)."""
EDGE_TOLERANCE = 1e-6
"""A solution within this (relative to 1 + |edge|) of a cell's edge presses against it."""


@dataclass(frozen=True)
class TableRead:
    """One read of a table in the horizon problem.

    Attributes
    ----------
    step : the horizon step k of the read.
    branch : the branch whose expressions use it ("t" or "r"), or "" (every branch).
    table : the table over the inputs as read (a mirrored map over signed inputs).
    coefficients : where its cell's polynomial coefficients sit in the cell parameters.
    """

    step: int
    branch: str
    table: Table1D | Table2D
    coefficients: slice

    @property
    def axes(self) -> tuple[tuple[float, ...], ...]:
        return (self.table.x,) if isinstance(self.table, Table1D) else (self.table.x, self.table.y)

    def polynomial(self, cell: tuple[int, ...] | None) -> tuple[float, ...]:
        """The coefficients of ``cell``; None (a read its step's branch does not use): the constant 1."""
        size = self.coefficients.stop - self.coefficients.start
        if cell is None:
            return (1.0,) + (0.0,) * (size - 1)
        if isinstance(self.table, Table1D):
            return line_cell_coefficients(self.table, cell[0])
        return bilinear_cell_coefficients(self.table, (cell[0], cell[1]))


class CellTables:
    """:class:`~pareto_shev.model.components.tables.CasadiTables` that reads every non-constant table as the polynomial
    of a cell given by parameters, and records each read with its inputs (set ``step`` and ``branch`` before a
    component reads its tables)."""

    def __init__(self, ca: Any) -> None:
        self.ca = ca
        self.reads: list[TableRead] = []
        self.inputs: list[list[Any]] = []
        self._symbols: list[Any] = []
        self._size = 0
        self.step, self.branch = 0, ""

    def _coefficients(self, count: int) -> tuple[Any, slice]:
        sym = self.ca.SX.sym(f"cell{len(self._symbols)}", count)
        self._symbols.append(sym)
        at = slice(self._size, self._size + count)
        self._size += count
        return sym, at

    def line(self, ca: Any, table: Table1D, name: str, mirrored: bool = False) -> Any:
        if table.constant:
            return lambda s: table.y[0]
        read = mirrored_line(table) if mirrored else table

        def value(s: Any) -> Any:
            coef, at = self._coefficients(2)
            self.reads.append(TableRead(self.step, self.branch, read, at))
            self.inputs.append([s])
            return coef[0] + coef[1] * s

        return value

    def grid(self, ca: Any, table: Table2D, name: str, mirrored: bool = False) -> Any:
        if len({v for row in table.z for v in row}) == 1:
            return lambda a, b: table.z[0][0]
        read = mirrored_grid(table) if mirrored else table

        def value(a: Any, b: Any) -> Any:
            coef, at = self._coefficients(4)
            self.reads.append(TableRead(self.step, self.branch, read, at))
            self.inputs.append([a, b])
            return coef[0] + coef[1] * a + coef[2] * b + coef[3] * a * b

        return value

    @property
    def parameters(self) -> Any:
        return self.ca.vertcat(*self._symbols) if self._symbols else self.ca.SX(0, 1)

    @property
    def size(self) -> int:
        return self._size


@dataclass(frozen=True)
class CellPattern:
    """Each step's branch and each table read's cell (None: a read its step's branch does not use)."""

    branches: tuple[str, ...]
    cells: tuple[tuple[int, ...] | None, ...]

    def with_branch(self, k: int, branch: str, reads: list[TableRead], values: list[np.ndarray]) -> CellPattern:
        """Step ``k`` on ``branch``, its reads' cells where the solution is (on the new branch's side of zero)."""
        branches = self.branches[:k] + (branch,) + self.branches[k + 1 :]
        cells = list(self.cells)
        for i, read in enumerate(reads):
            if read.step == k and read.branch:
                cells[i] = cell_of(read, values[i]) if reads_on(read, branch) else None
        return CellPattern(branches, tuple(cells))

    def with_cell(self, i: int, cell: tuple[int, ...]) -> CellPattern:
        return CellPattern(self.branches, self.cells[:i] + (cell,) + self.cells[i + 1 :])


def reads_on(read: TableRead, branch: str) -> bool:
    """Whether a step on ``branch`` uses ``read`` (a read of no branch: always; a clipped step its generating
    need)."""
    return not read.branch or read.branch == ("t" if branch == "t" else "r")


def cell_of(read: TableRead, value: np.ndarray) -> tuple[int, ...]:
    """The cell of a read's inputs ``value``; a motor read's torque on its branch's side of zero (a generating
    read at torque 0 in the cell below it)."""
    out = []
    for d, axis in enumerate(read.axes):
        v = float(value[d])
        if d == len(read.axes) - 1 and read.branch:  # a motor read's signed torque (power): its branch's side
            v = max(v, 0.0) if read.branch == "t" else min(v, -1e-12)
        out.append(axis_cell(axis, v))
    return tuple(out)


def cell_bounds(read: TableRead, cell: tuple[int, ...] | None) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of the read's inputs in ``cell`` (None: unbounded)."""
    if cell is None:
        return [-np.inf] * len(read.axes), [np.inf] * len(read.axes)
    bounds = [axis_cell_bounds(axis, c) for axis, c in zip(read.axes, cell)]
    return [b[0] for b in bounds], [b[1] for b in bounds]


def pressed_edges(read: TableRead, cell: tuple[int, ...], value: np.ndarray) -> list[tuple[int, ...]]:
    """The neighbouring cells across the edges of ``cell`` that ``value`` lies on."""
    out = []
    for d, (axis, c) in enumerate(zip(read.axes, cell)):
        lo, hi = axis_cell_bounds(axis, c)
        v = float(value[d])
        if c > 0 and v - lo <= EDGE_TOLERANCE * (1 + abs(lo)):
            out.append(cell[:d] + (c - 1,) + cell[d + 1 :])
        if c < len(axis) and hi - v <= EDGE_TOLERANCE * (1 + abs(hi)):
            out.append(cell[:d] + (c + 1,) + cell[d + 1 :])
    return out


MAX_MOVES = 300
"""Moves across edges one search may make before it stops (and says so)."""
IMPROVEMENT = 1e-8
"""A move is taken when it lowers the cost by more than this, relative to max(1, |J|) (below it: IPOPT's own
tolerance on equal-cost patterns that meet at an edge)."""


@dataclass(frozen=True)
class PatternSolve:
    """IPOPT on one pattern: its cost, decisions, constraint values and status."""

    pattern: CellPattern
    cost: float
    x: np.ndarray
    g: np.ndarray
    ok: bool
    status: str


@dataclass(frozen=True)
class CellSearchResult:
    """The search's answer from one start: its last solve, the patterns solved and whether it ended at a point no
    move across an edge improves."""

    best: PatternSolve | None
    patterns: int
    finished: bool


class CellSearch:
    """The local search over patterns of one cell-mode exact problem (see module docstring).

    Parameters
    ----------
    solver : the casadi NLP solver of the cell-mode problem (parameters: the solve's, then :meth:`parameters`).
    constraints : casadi function g(x, p) of the same problem.
    reads, read_rows : the table reads and the constraint rows of each read's inputs.
    movable : per read, whether its inputs depend on the decisions (a read of measured values has one cell).
    branch_rows : per step, the rows "sign" (wheel power), "need_t", "need_r" the branch bounds.
    clipped : whether the "s" branch exists (the engine power follows the battery's; its "need_r" row is the
        generating need above the charge limit), and the parameters end with the branch selectors (n x 3, column
        by column).
    coefficient_count : the size of the reads' coefficients in the parameters.
    """

    def __init__(
        self,
        solver: Any,
        constraints: Any,
        reads: list[TableRead],
        read_rows: list[list[int]],
        branch_rows: list[dict[str, int]],
        movable: list[bool],
        clipped: bool,
        coefficient_count: int,
    ) -> None:
        self.movable = movable
        self.solver, self.constraints = solver, constraints
        self.reads, self.read_rows, self.branch_rows = reads, read_rows, branch_rows
        self.clipped, self.coefficient_count = clipped, coefficient_count
        self.n = len(branch_rows)

    def parameters(self, pattern: CellPattern) -> np.ndarray:
        """The pattern's parameters: each read's cell coefficients, then (``clipped``) the branch selectors."""
        coef = np.zeros(self.coefficient_count)
        for read, cell in zip(self.reads, pattern.cells):
            coef[read.coefficients] = read.polynomial(cell)
        if not self.clipped:
            return coef
        sel = np.zeros((self.n, 3))
        for k, b in enumerate(pattern.branches):
            sel[k, BRANCHES.index(b)] = 1.0
        return np.concatenate([coef, sel.ravel(order="F")])

    def bounds(self, pattern: CellPattern, lbg: np.ndarray, ubg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The constraint bounds of the pattern: each step's branch rows, each read's cell box."""
        lo, hi = lbg.copy(), ubg.copy()
        for b, rows in zip(pattern.branches, self.branch_rows):
            lo[rows["sign"]], hi[rows["sign"]] = (0.0, np.inf) if b == "t" else (-np.inf, 0.0)
            if self.clipped:  # the rows are need_t and need_r - P_b,min, free unless the branch says
                lo[rows["need_r"]], hi[rows["need_r"]] = {
                    "t": (-np.inf, np.inf),
                    "r": (0.0, np.inf),
                    "s": (-np.inf, 0.0),
                }[b]
            else:  # the rows are P_e + P_b - need >= 0: the branch's own need only
                lo[rows["need_t" if b != "t" else "need_r"]] = -np.inf
        for rows, read, cell in zip(self.read_rows, self.reads, pattern.cells):
            a, z = cell_bounds(read, cell)
            lo[rows], hi[rows] = a, z
        return lo, hi

    def pattern_at(self, x: np.ndarray, par: np.ndarray) -> CellPattern:
        """The pattern of the point ``x`` (a read's inputs may depend on earlier reads: the SOC on the OCV's cells;
        found by repeating until it holds, at most once per step)."""
        branches: tuple[str, ...] = ("t",) * self.n
        cells: tuple[tuple[int, ...] | None, ...] = tuple(
            None if r.branch else tuple(min(1, len(a)) for a in r.axes) for r in self.reads
        )
        pattern = CellPattern(branches, cells)
        for _ in range(self.n + 2):
            g = np.nan_to_num(np.asarray(self.constraints(x, np.concatenate([par, self.parameters(pattern)]))).ravel())
            new = self._pattern_of_values(g)
            if new == pattern:
                break
            pattern = new
        return pattern

    def _pattern_of_values(self, g: np.ndarray) -> CellPattern:
        branches = []
        for rows in self.branch_rows:
            b = "t" if g[rows["sign"]] >= 0 else "r"
            if b == "r" and self.clipped and g[rows["need_r"]] < 0:
                b = "s"
            branches.append(b)
        cells = []
        for read, rows in zip(self.reads, self.read_rows):
            cells.append(cell_of(read, g[rows]) if reads_on(read, branches[read.step]) else None)
        return CellPattern(tuple(branches), tuple(cells))

    def neighbours(self, at: PatternSolve) -> list[CellPattern]:
        """The patterns one move across an edge that ``at`` presses against: a read into the next cell, or a step
        to the other branch where its wheel power (or, clipped, its need at the charge limit) is at zero."""
        out = []
        p, g = at.pattern, at.g
        for i, (read, rows, cell) in enumerate(zip(self.reads, self.read_rows, p.cells)):
            if cell is not None and self.movable[i]:
                out += [p.with_cell(i, c) for c in pressed_edges(read, cell, g[rows])]
        values = [g[rows] for rows in self.read_rows]
        for k, rows in enumerate(self.branch_rows):
            b = p.branches[k]
            if abs(g[rows["sign"]]) <= EDGE_TOLERANCE:
                flip = "t" if b != "t" else ("s" if self.clipped and g[rows["need_r"]] < 0 else "r")
                out.append(p.with_branch(k, flip, self.reads, values))
            if self.clipped and b != "t" and abs(g[rows["need_r"]]) <= EDGE_TOLERANCE:
                out.append(p.with_branch(k, "s" if b == "r" else "r", self.reads, values))
        return out

    def solve_pattern(
        self,
        pattern: CellPattern,
        x0: np.ndarray,
        par: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
    ) -> PatternSolve:
        p = np.concatenate([par, self.parameters(pattern)])
        lo, hi = self.bounds(pattern, lbg, ubg)
        sol = self.solver(x0=np.clip(x0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=lo, ubg=hi)
        stats = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(self.constraints(x, p)).ravel()
        return PatternSolve(pattern, float(sol["f"]), x, g, bool(stats["success"]), str(stats.get("return_status")))

    def search(
        self,
        x0: np.ndarray,
        par: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        solved: dict[CellPattern, PatternSolve] | None = None,
    ) -> CellSearchResult:
        """From the pattern of ``x0``, moves across pressed edges while the cost falls. ``solved``: the patterns
        solved before on the same problem (a search from another start), solved again only from ``x0``'s own."""
        memo = {} if solved is None else solved
        count = 0

        def solve(q: CellPattern, start: np.ndarray) -> PatternSolve:
            nonlocal count
            if q not in memo:
                memo[q] = self.solve_pattern(q, start, par, lbx, ubx, lbg, ubg)
                count += 1
            return memo[q]

        pattern = self.pattern_at(x0, par)
        current = self.solve_pattern(pattern, x0, par, lbx, ubx, lbg, ubg)
        count += 1
        if pattern not in memo or (current.ok and current.cost < memo[pattern].cost):
            memo[pattern] = current
        seen = {pattern}
        if not current.ok:
            return CellSearchResult(current, count, False)
        for _ in range(MAX_MOVES):
            candidates = [q for q in self.neighbours(current) if q not in seen]
            seen.update(candidates)
            trials = [solve(q, current.x) for q in candidates]
            margin = IMPROVEMENT * max(1.0, abs(current.cost))
            better = [t for t in trials if t.ok and t.cost < current.cost - margin]
            if not better:
                return CellSearchResult(current, count, True)
            current = min(better, key=lambda t: t.cost)
        return CellSearchResult(current, count, False)
