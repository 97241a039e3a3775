"""The DP's inner loops, compiled (numba): the backward stage and the forward pass of ``control.dp``.

They do the same floating-point operations, in the same order, as the numpy formulation they replace
(``np.interp``'s exact semantics included), so the cost-to-go and every figure built on it are the
same to the last bit (a test holds the compiled and the numpy stage equal). The battery enters as
per-row open-circuit voltage and resistances (one row per distinct power interval for a battery that
does not depend on the SOC, one per grid point for one that does) and, for the forward pass, as its
tables (a constant battery is a one-point table).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

INFEASIBLE_G = 1e9


@njit(cache=True, inline="always")
def interp(x: float, xp: np.ndarray, fp: np.ndarray, step: float) -> float:
    """``np.interp(x, xp, fp)`` for one x on a grid whose points are about ``step`` apart (the guess)."""
    n = xp.size
    if n == 1 or x <= xp[0]:
        return fp[0]  # numpy: x < xp[0] gives fp[0]; x == xp[0] too (an exact grid point)
    if x >= xp[n - 1]:
        return fp[n - 1]
    j = int((x - xp[0]) / step)
    if j > n - 2:
        j = n - 2
    while j > 0 and xp[j] > x:
        j -= 1
    while j < n - 2 and xp[j + 1] <= x:
        j += 1
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


@njit(cache=True)
def backward_stage(grid: np.ndarray, step: float, demand: float, engine: np.ndarray, fuel_dt: np.ndarray,
                   v_next: np.ndarray, lo: np.ndarray, hi: np.ndarray, ocv: np.ndarray, r_dis: np.ndarray,
                   r_chg: np.ndarray, row: np.ndarray, dt_over_capacity: tuple, out: np.ndarray) -> None:  # fmt: skip
    """``out[i]`` = min over engine powers of fuel + cost-to-go at the next SOC (see ``control.dp._stage``).

    ``np.interp``'s arithmetic exactly, with its slopes computed once per stage (as numpy does) and the grid
    interval of each point found from a guess: the shift of the SOC by one engine power is the same for every
    grid point of a row, so its index offset is known up to one.
    """
    dt, capacity = dt_over_capacity
    n_rows, n_e, n = lo.size, engine.size, grid.size
    delta = np.empty((n_rows, n_e))
    offset = np.empty((n_rows, n_e), dtype=np.int64)
    feasible = np.empty((n_rows, n_e), dtype=np.bool_)
    for k in range(n_rows):
        for j in range(n_e):
            pb_raw = demand - engine[j]
            pb = min(max(pb_raw, lo[k]), hi[k])
            r = r_dis[k] if pb >= 0 else r_chg[k]
            v = ocv[k]
            p = pb * 1000.0
            current = 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p))
            delta[k, j] = current * dt / capacity
            offset[k, j] = int(math.floor(delta[k, j] / step))
            feasible[k, j] = pb_raw <= hi[k] + 1e-12
    slopes = np.empty(n - 1)
    for m in range(n - 1):
        slopes[m] = (v_next[m + 1] - v_next[m]) / (grid[m + 1] - grid[m])
    x0, x_last = grid[0], grid[n - 1]
    for i in range(n):
        k = row[i]
        best = np.inf
        for j in range(n_e):
            if not feasible[k, j]:
                cost = INFEASIBLE_G
            else:
                x = grid[i] - delta[k, j]
                if x <= x0:
                    value = v_next[0]
                elif x >= x_last:
                    value = v_next[n - 1]
                else:
                    m = min(max(i - offset[k, j] - 1, 0), n - 2)
                    while m > 0 and grid[m] > x:
                        m -= 1
                    while m < n - 2 and grid[m + 1] <= x:
                        m += 1
                    value = v_next[m] if grid[m] == x else slopes[m] * (x - grid[m]) + v_next[m]
                cost = fuel_dt[j] + value
            if cost < best:
                best = cost
        out[i] = min(best, INFEASIBLE_G)


@njit(cache=True, inline="always")
def power_at(v: float, r_dis: float, r_chg: float, current: float) -> float:
    """V I - R I^2 [kW], R by the sign of I, I squared first (the batteries' own order of operations)."""
    r = r_dis if current >= 0 else r_chg
    return (v * current - r * (current * current)) / 1000.0


@njit(cache=True)
def _battery_at(soc: float, tables: tuple) -> tuple:
    ocv_x, ocv_y, rd_x, rd_y, rc_x, rc_y = tables
    return (np.interp(soc, ocv_x, ocv_y), np.interp(soc, rd_x, rd_y), np.interp(soc, rc_x, rc_y))


@njit(cache=True)
def forward(cost_to_go: np.ndarray, grid: np.ndarray, step: float, engine: np.ndarray, fuel_rate: np.ndarray,
            demand: np.ndarray, soc_start: float, dt: float, capacity: float, tables: tuple, limits: tuple,
            p_engine_max: float) -> tuple:  # fmt: skip
    """Apply the policy of ``cost_to_go`` from ``soc_start``: (fuel [g], final SOC, first infeasible step or -1).

    The step of ``control.dp.DpPolicy.split_kw`` then the exact battery current at the actual SOC, every step.
    """
    current_min, current_max, soc_min, soc_max = limits
    q = capacity / dt
    soc, fuel = soc_start, 0.0
    for t in range(demand.size):
        v, r_dis, r_chg = _battery_at(soc, tables)
        most = p_engine_max + power_at(v, r_dis, r_chg, current_max)
        d = min(demand[t], most)
        i_lo = min(max(current_min, (soc - soc_max) * q), 0.0)
        i_up = max(min(current_max, (soc - soc_min) * q), 0.0)
        lo = power_at(v, r_dis, r_chg, i_lo)
        hi = power_at(v, r_dis, r_chg, i_up)
        best, k = np.inf, -1
        v_next = cost_to_go[t + 1]
        for j in range(engine.size):
            pb_raw = d - engine[j]
            pb = min(max(pb_raw, lo), hi)
            r = r_dis if pb >= 0 else r_chg
            p = pb * 1000.0
            current = 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p))
            if pb_raw <= hi + 1e-12:
                cost = fuel_rate[j] * dt + interp(soc - current * dt / capacity, grid, v_next, step)
            else:
                cost = INFEASIBLE_G
            if cost < best:
                best, k = cost, j
        if best >= INFEASIBLE_G / 10:
            return fuel, soc, t
        pb = min(max(d - engine[k], lo), hi)
        fuel += fuel_rate[k] * dt
        r = r_dis if pb >= 0 else r_chg
        disc = v * v - 4.0 * r * pb * 1000.0
        soc -= 2.0 * pb * 1000.0 / (v + math.sqrt(disc)) * dt / capacity
    return fuel, soc, -1
