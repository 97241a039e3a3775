"""A tabulated battery's second-order current terms along the horizon, compiled (numba):
:meth:`TabulatedBattery.current_terms` without numpy's per-call overhead (some 30 array calls for 10 points,
every solve), the same operations in the same order as its array path
(``TabulatedBattery.current_terms_numpy``, which a test holds equal to the last bit).

Imported when a tabulated battery is linearised, not at start-up.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _interp(xa: np.ndarray, ya: np.ndarray, x: float) -> float:
    """``np.interp(x, xa, ya)`` at one point, numpy's arithmetic: constant beyond the ends, the grid value on a
    grid point, slope (x - x_j) + y_j inside a cell."""
    n = xa.size
    if x != x:
        return x
    if x < xa[0]:
        return ya[0]
    if x > xa[n - 1]:
        return ya[n - 1]
    j = np.searchsorted(xa, x, side="right") - 1
    if j == n - 1 or xa[j] == x:
        return ya[j]
    return (ya[j + 1] - ya[j]) / (xa[j + 1] - xa[j]) * (x - xa[j]) + ya[j]


@njit(cache=True, inline="always")
def _cell_slope(grid: np.ndarray, slope: np.ndarray, x: float) -> float:
    """``battery._cell_slope``: the slope of the cell holding x (the outer cells' beyond the grid)."""
    return slope[min(max(np.searchsorted(grid, x, side="right") - 1, 0), slope.size - 1)]


@njit(cache=True)
def current_terms(
    power_kw: np.ndarray,
    soc: np.ndarray,
    ocv_x: np.ndarray,
    ocv_y: np.ndarray,
    rd_x: np.ndarray,
    rd_y: np.ndarray,
    rc_x: np.ndarray,
    rc_y: np.ndarray,
    ocv_slope: np.ndarray,
    rd_slope: np.ndarray,
    rc_slope: np.ndarray,
) -> tuple:
    """(current [A], dI/dP_b [A/kW], dI/dSOC [A], the resistance [ohm] and V_oc^2 - 4000 R P_b [V^2]) at each
    (P_b, SOC). Half d2I/dP_b^2 is 1e6 R / (V_oc^2 - 4000 R P_b)^1.5, left to the caller: numpy's array power
    (SIMD) and libm's ``pow`` differ in the last bit for about one value in twenty."""
    n = power_kw.size
    current, i1, slope, resistance, base = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        p, s = power_kw[k], soc[k]
        v = _interp(ocv_x, ocv_y, s)
        discharging = p >= 0
        r = _interp(rd_x, rd_y, s) if discharging else _interp(rc_x, rc_y, s)
        root = np.sqrt(v * v - 4.0 * r * (p * 1000.0))
        cur = 2.0 * (p * 1000.0) / (v + root)
        dv = _cell_slope(ocv_x, ocv_slope, s)
        dr = _cell_slope(rd_x, rd_slope, s) if discharging else _cell_slope(rc_x, rc_slope, s)
        current[k] = cur
        # the numpy path groups 4 R P 1000 three ways (root, dI/dP, the curvature's base): each kept, for its bits
        i1[k] = 1000.0 / np.sqrt(v * v - 4.0 * r * p * 1000.0)
        resistance[k] = r
        base[k] = v * v - 4000.0 * r * p
        slope[k] = (1.0 - v / root) / (2.0 * r) * dv + (p * 1000.0 / (r * root) - cur / r) * dr
    return current, i1, slope, resistance, base
