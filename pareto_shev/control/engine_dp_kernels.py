"""The engine-state DP's backward pass, compiled (numba): the same operations on the same numbers as the numpy
reference (``control.engine_dp.engine_dp_backward_numpy``), so the same cost-to-go to the last bit (a test)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pareto_shev.control.dp_kernels import INFEASIBLE_G, interp


@njit(cache=True, inline="always")
def _next_soc(soc: float, pb: float, v: float, r_dis: float, r_chg: float, dt: float, q: float) -> float:
    r = r_dis if pb >= 0.0 else r_chg
    p = pb * 1000.0
    return soc - 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p)) * dt / q


@njit(cache=True)
def engine_backward(grid: np.ndarray, step: float, demand: np.ndarray, engine: np.ndarray, fuel_dt: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray, v: np.ndarray, r_dis: np.ndarray, r_chg: np.ndarray, dt: float,
                    q: float, start_fuel: float, off: np.ndarray, on: np.ndarray) -> None:  # fmt: skip
    """Fill ``off[k]`` and ``on[k]`` (V_k(., e_{k-1})) for k = T-1 .. 0 from their rows T (the terminal cost)."""
    n_t, n_s, n_e = demand.size, grid.size, engine.size
    for k in range(n_t - 1, -1, -1):
        d = demand[k]
        v_on, v_off = on[k + 1], off[k + 1]
        for i in range(n_s):
            best = INFEASIBLE_G
            feasible = False
            for j in range(n_e):
                pb_raw = d - engine[j]
                if not pb_raw <= hi[i] + 1e-12:
                    continue
                pb = min(max(pb_raw, lo[i]), hi[i])
                cost = fuel_dt[j] + interp(_next_soc(grid[i], pb, v[i], r_dis[i], r_chg[i], dt, q), grid, v_on, step)
                if not feasible or cost < best:
                    best = cost
                    feasible = True
            stop = INFEASIBLE_G
            if d <= hi[i] + 1e-12:
                pb = min(max(d, lo[i]), hi[i])
                stop = interp(_next_soc(grid[i], pb, v[i], r_dis[i], r_chg[i], dt, q), grid, v_off, step)
            on[k, i] = min(min(stop, best), INFEASIBLE_G)
            off[k, i] = min(min(stop, best + start_fuel), INFEASIBLE_G)
