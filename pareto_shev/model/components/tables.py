"""Tables of component maps and the one interpolation the plant, the DP and the exact problem share.

A :class:`Table1D` or :class:`Table2D` is linear (bilinear) interpolation on a grid whose axes
increase strictly, held constant beyond the grid's ends. The numpy evaluation (the plant, the
DP, the audit) and the casadi evaluation (the IPOPT problem) are the same function: casadi's
``linear`` interpolant on the same grid with its inputs clamped to the grid, so the exact problem
sees the maps the plant drives on (a test holds them equal to 1e-12).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pareto_shev.errors import ConfigError


def check_axis(values: tuple[float, ...], where: str, *, minimum: int = 2, first: int = 1, unit: str = "row") -> None:
    """Finite and strictly increasing, with at least ``minimum`` points, or a ConfigError naming the row (the
    first value is ``unit`` ``first``: a CSV's first column starts at row 2, its header's axis at column 2)."""
    if len(values) < minimum:
        raise ConfigError(f"{where}: needs at least {minimum} points, got {len(values)}")
    for i, v in enumerate(values):
        at = f"{unit} {i + first}"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{where}: {at}: must be a finite number, got {v!r}")
        if i and not v > values[i - 1]:
            raise ConfigError(f"{where}: {at}: the axis must increase strictly ({v!r} after {values[i - 1]!r})")


def check_values(
    values: tuple[float, ...], where: str, *, low: float = -math.inf, high: float = math.inf, open_low: bool = False
) -> None:
    """Finite values within [low, high] (or (low, high] with ``open_low``), or a ConfigError naming the row."""
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{where}: row {i + 1}: must be a finite number, got {v!r}")
        if v < low or (open_low and v == low) or v > high:
            bracket = "(" if open_low else "["
            raise ConfigError(f"{where}: row {i + 1}: {v!r} is outside {bracket}{low:g}, {high:g}]")


@dataclass(frozen=True)
class Table1D:
    """y(x) by linear interpolation, constant beyond the ends."""

    x: tuple[float, ...]
    y: tuple[float, ...]

    def __post_init__(self) -> None:
        # np.interp's arrays, made once (not fields): converting the tuples cost more than the interpolation
        object.__setattr__(self, "_xa", np.asarray(self.x, dtype=float))
        object.__setattr__(self, "_ya", np.asarray(self.y, dtype=float))

    def __call__(self, x: Any) -> Any:
        if isinstance(x, float):  # one point: plain Python, np.interp's arithmetic
            xs, ys = self.x, self.y
            if len(xs) == 1 or x <= xs[0]:
                return float(ys[0])
            if x >= xs[-1]:
                return float(ys[-1])
            j = bisect.bisect_right(xs, x) - 1
            if xs[j] == x:
                return float(ys[j])
            return (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]) * (x - xs[j]) + ys[j]
        out = np.interp(x, self._xa, self._ya)  # type: ignore[attr-defined]
        return float(out) if np.ndim(out) == 0 else out

    def casadi(self, ca: Any, name: str) -> Any:
        """A casadi function of one symbol, equal to :meth:`__call__`."""
        f = ca.interpolant(name, "linear", [list(self.x)], list(self.y))
        lo, hi = self.x[0], self.x[-1]
        return lambda s: f(ca.fmin(ca.fmax(s, lo), hi))

    @property
    def constant(self) -> bool:
        return len(set(self.y)) == 1


@dataclass(frozen=True)
class Table2D:
    """z(x, y) by bilinear interpolation on the grid ``x`` by ``y`` (``z[i][j]`` at ``(x[i], y[j])``), constant
    beyond the grid's edges."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    z: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_xa", np.asarray(self.x, dtype=float))
        object.__setattr__(self, "_ya", np.asarray(self.y, dtype=float))
        object.__setattr__(self, "_za", np.asarray(self.z, dtype=float))

    def __call__(self, x: Any, y: Any) -> Any:
        if isinstance(x, float) and isinstance(y, float):  # one point (the plant's every step): no array overhead
            return self._at(x, y)
        xa, ya, za = self._xa, self._ya, self._za  # type: ignore[attr-defined]
        xs = np.clip(np.asarray(x, dtype=float), xa[0], xa[-1])
        ys = np.clip(np.asarray(y, dtype=float), ya[0], ya[-1])
        i = np.clip(np.searchsorted(xa, xs, side="right") - 1, 0, xa.size - 2)
        j = np.clip(np.searchsorted(ya, ys, side="right") - 1, 0, ya.size - 2)
        tx = (xs - xa[i]) / (xa[i + 1] - xa[i])
        ty = (ys - ya[j]) / (ya[j + 1] - ya[j])
        out = (
            za[i, j] * (1 - tx) * (1 - ty)
            + za[i + 1, j] * tx * (1 - ty)
            + za[i, j + 1] * (1 - tx) * ty
            + za[i + 1, j + 1] * tx * ty
        )
        return float(out) if np.ndim(out) == 0 else out

    def _at(self, x: float, y: float) -> float:
        """:meth:`__call__` at one point, in plain Python (the same arithmetic as the array path)."""
        xs, ys, z = self.x, self.y, self.z
        x = min(max(x, xs[0]), xs[-1])
        y = min(max(y, ys[0]), ys[-1])
        i = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
        j = min(max(bisect.bisect_right(ys, y) - 1, 0), len(ys) - 2)
        tx = (x - xs[i]) / (xs[i + 1] - xs[i])
        ty = (y - ys[j]) / (ys[j + 1] - ys[j])
        return (
            z[i][j] * (1 - tx) * (1 - ty)
            + z[i + 1][j] * tx * (1 - ty)
            + z[i][j + 1] * (1 - tx) * ty
            + z[i + 1][j + 1] * tx * ty
        )

    def casadi(self, ca: Any, name: str) -> Any:
        """A casadi function of two symbols, equal to :meth:`__call__`."""
        values = np.asarray(self.z, dtype=float).ravel(order="F")  # casadi: the first axis varies fastest
        f = ca.interpolant(name, "linear", [list(self.x), list(self.y)], list(values))
        (x0, x1), (y0, y1) = (self.x[0], self.x[-1]), (self.y[0], self.y[-1])
        return lambda a, b: f(ca.vertcat(ca.fmin(ca.fmax(a, x0), x1), ca.fmin(ca.fmax(b, y0), y1)))


def axis_cell(axis: tuple[float, ...], value: float) -> int:
    """The cell of ``value`` on ``axis`` (n points): 0 below the first point (the table held constant), c in
    1..n-1 between points c-1 and c, n above the last (held constant); a point on a grid line is in the cell
    above it."""
    return bisect.bisect_right(axis, value)


def axis_cell_bounds(axis: tuple[float, ...], cell: int) -> tuple[float, float]:
    """The interval of ``cell`` on ``axis`` (see :func:`axis_cell`)."""
    n = len(axis)
    if not 0 <= cell <= n:
        raise ValueError(f"axis cell {cell} outside 0..{n}")
    lo = -math.inf if cell == 0 else axis[cell - 1]
    hi = math.inf if cell == n else axis[cell]
    return lo, hi


def _axis_factor(axis: tuple[float, ...], cell: int) -> tuple[int, int, float, float]:
    """(lower point, upper point, p, q) of ``cell``: the interpolation factor t = p + q x between the two points
    (an outer cell: one point, t = 0: the table held constant)."""
    n = len(axis)
    if cell == 0:
        return 0, 0, 0.0, 0.0
    if cell == n:
        return n - 1, n - 1, 0.0, 0.0
    lo, hi = axis[cell - 1], axis[cell]
    return cell - 1, cell, -lo / (hi - lo), 1.0 / (hi - lo)


def line_cell_coefficients(table: Table1D, cell: int) -> tuple[float, float]:
    """(a, b) with ``table(x)`` = a + b x for every x in ``cell`` (see :func:`axis_cell`)."""
    i0, i1, p, q = _axis_factor(table.x, cell)
    y0, y1 = table.y[i0], table.y[i1]
    return y0 + (y1 - y0) * p, (y1 - y0) * q


def bilinear_cell_coefficients(table: Table2D, cell: tuple[int, int]) -> tuple[float, float, float, float]:
    """(a, b, c, d) with ``table(x, y)`` = a + b x + c y + d x y for every (x, y) in the cell (one cell per axis,
    see :func:`axis_cell`): the bilinear interpolation of that cell written as one polynomial."""
    i0, i1, px, qx = _axis_factor(table.x, cell[0])
    j0, j1, py, qy = _axis_factor(table.y, cell[1])
    z = table.z
    z00, z10, z01, z11 = z[i0][j0], z[i1][j0], z[i0][j1], z[i1][j1]
    a1, a2, a3 = z10 - z00, z01 - z00, z00 - z10 - z01 + z11
    # z = z00 + a1 tx + a2 ty + a3 tx ty with tx = px + qx x, ty = py + qy y
    return (z00 + a1 * px + a2 * py + a3 * px * py, (a1 + a3 * py) * qx, (a2 + a3 * px) * qy, a3 * qx * qy)


def mirrored_line(table: Table1D) -> Table1D:
    """The table over signed inputs whose value at -x is its value at x (a table given for x >= 0 only), equal to
    evaluating ``table`` at |x|: the points below zero are the mirror images of those above."""
    xs, ys = table.x, table.y
    if xs[0] < 0:
        return table
    start = 1 if xs[0] == 0 else 0
    return Table1D(tuple(-v for v in reversed(xs[start:])) + xs, tuple(reversed(ys[start:])) + ys)


def mirrored_grid(table: Table2D) -> Table2D:
    """:func:`mirrored_line` for the second axis of a 2-D table (a motor map given for torques >= 0)."""
    ys = table.y
    if ys[0] < 0:
        return table
    start = 1 if ys[0] == 0 else 0
    rows = tuple(tuple(reversed(row[start:])) + tuple(row) for row in table.z)
    return Table2D(table.x, tuple(-v for v in reversed(ys[start:])) + ys, rows)


class CasadiTables(Protocol):
    """How the exact problem evaluates a component's tables in casadi: the shared interpolants (the default), or
    one smooth polynomial per table cell (``control.exact.exact_cells``, which records where each table is read)."""

    def line(self, ca: Any, table: Table1D, name: str, mirrored: bool = False) -> Any:
        """A function of one casadi expression equal to ``table`` (at |x| where ``mirrored``)."""
        ...

    def grid(self, ca: Any, table: Table2D, name: str, mirrored: bool = False) -> Any:
        """A function of two casadi expressions equal to ``table`` (at (x, |y|) where ``mirrored``)."""
        ...


class Interpolants:
    """The tables as casadi's linear interpolants, inputs clamped to the grid (equal to the numpy evaluation)."""

    def line(self, ca: Any, table: Table1D, name: str, mirrored: bool = False) -> Any:
        f = table.casadi(ca, name)
        return (lambda s: f(ca.fabs(s))) if mirrored else f

    def grid(self, ca: Any, table: Table2D, name: str, mirrored: bool = False) -> Any:
        f = table.casadi(ca, name)
        return (lambda a, b: f(a, ca.fabs(b))) if mirrored else f


INTERPOLANTS = Interpolants()
"""The default :class:`CasadiTables`."""
