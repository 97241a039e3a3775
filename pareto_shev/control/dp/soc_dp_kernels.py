"""The DP's inner loops, compiled (numba): the backward stage and the forward pass of ``control.dp.soc_dp``.

The backward pass interpolates the cost-to-go on the uniform SOC grid with one weight per battery row
and engine power (the numpy reference, ``control.dp.soc_dp._backward_stage``, calls ``np.interp`` per point):
the two agree to rounding (a test holds them within 1e-9 g). The forward pass does ``np.interp``'s
arithmetic exactly, the same to the last bit as ``DpPolicy.forward_numpy``. The battery enters as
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
    j = cell(x, xp, int((x - xp[0]) / step))
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


@njit(cache=True, inline="always")
def cell(x: float, xp: np.ndarray, guess: int) -> int:
    """The j with xp[j] <= x < xp[j + 1] (j <= n - 2), from a guess near it (x inside the grid)."""
    n = xp.size
    j = guess if guess <= n - 2 else n - 2
    while j > 0 and xp[j] > x:
        j -= 1
    while j < n - 2 and xp[j + 1] <= x:
        j += 1
    return j


@njit(cache=True, inline="always")
def step_wear(current: float, wear: tuple) -> float:
    """The wear price times one step's wear psi(|I|) (``BatteryLife.kernel_terms``: the severity law's numbers) [g]."""
    price, rates, b_factor, activation, rate_coeff, rt, inv_exponent, per_amp, end_of_life, capacity_ah = wear
    amps = abs(current)
    c = amps / capacity_ah
    loss = np.interp(c, rates, b_factor) * math.exp((-activation + rate_coeff * c) / rt)
    return price * amps * per_amp * (loss / end_of_life) ** inv_exponent


@njit(cache=True, inline="always")
def _shifts(
    demand: float,
    power: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    ocv: np.ndarray,
    r_dis: np.ndarray,
    r_chg: np.ndarray,
    scale: float,
    wear: tuple,
    delta: np.ndarray,
    cap: np.ndarray,
) -> None:
    """One stage's SOC shift (in grid steps) and extra cost (0, the priced wear, or infeasible) of every (engine
    power, battery row) pair."""
    priced = wear[0] > 0.0
    for j in range(power.size):
        pb_raw = demand - power[j]
        for k in range(lo.size):
            pb = min(max(pb_raw, lo[k]), hi[k])
            r = r_dis[k] if pb >= 0 else r_chg[k]
            p = pb * 1000.0
            current = 2.0 * p / (ocv[k] + math.sqrt(ocv[k] * ocv[k] - 4.0 * r * p))
            delta[j, k] = current * scale
            cap[j, k] = 0.0 if pb_raw <= hi[k] + 1e-12 else INFEASIBLE_G
            if priced and cap[j, k] == 0.0:
                cap[j, k] = step_wear(current, wear)


@njit(cache=True, inline="always")
def _row_runs(row: np.ndarray, n_rows: int) -> np.ndarray:
    """Where each run of grid points that share a battery row starts, and the grid's end last."""
    n = row.size
    starts = np.empty(n_rows + n + 1, dtype=np.int64)
    n_runs = 0
    for i in range(n):
        if i == 0 or row[i] != row[i - 1]:
            starts[n_runs] = i
            n_runs += 1
    starts[n_runs] = n
    return starts[: n_runs + 1]


@njit(cache=True)
def backward_pass(
    grid: np.ndarray,
    step: float,
    demand: np.ndarray,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    ocv: np.ndarray,
    r_dis: np.ndarray,
    r_chg: np.ndarray,
    row: np.ndarray,
    dt: float,
    capacity: float,
    ctg: np.ndarray,
    wear: tuple,
    follow_kw: np.ndarray,
    follow_fuel_dt: np.ndarray,
) -> None:
    """Fill ``ctg[t]`` for t = T-1..0 from ``ctg[T]``: the min over engine powers of fuel + the cost-to-go at
    the next SOC, linearly interpolated on the uniform grid (see ``control.dp.soc_dp._stage``, its numpy reference);
    with a wear price (``wear[0]`` > 0) the step's priced wear is added to its fuel, and the engine may also
    follow the demand exactly (``follow_kw[t]``, its fuel ``follow_fuel_dt[t]``: the battery at rest, which a grid
    of engine powers misses and a wear price rewards).

    Per stage, the SOC shift of every (battery row, engine power) pair first (one row per distinct power
    interval, or per grid point for a battery that depends on the SOC), then, per engine power, one
    branch-free pass over the grid: the shift's whole grid steps and remainder give the two neighbours and
    the weight, clamped at the grid's ends (where both neighbours are the end point).
    """
    n_t, n = demand.size, grid.size
    n_rows, n_e = lo.size, engine.size
    priced = wear[0] > 0.0
    n_j = n_e + 1 if priced else n_e
    delta = np.empty((n_e + 1, n_rows))  # SOC shift over the step, in grid steps
    cap = np.empty((n_e + 1, n_rows))  # 0 where feasible, the infeasible cost where not
    power = np.empty(n_e + 1)
    power[:n_e] = engine
    fuel = np.empty(n_e + 1)
    fuel[:n_e] = fuel_dt
    out = np.empty(n)
    scale = dt / capacity / step
    few_rows = 4 * n_rows < n
    starts = _row_runs(row, n_rows)
    for t in range(n_t - 1, -1, -1):
        v = ctg[t + 1]
        if priced:
            power[n_e], fuel[n_e] = follow_kw[t], follow_fuel_dt[t]
        _shifts(demand[t], power[:n_j], lo, hi, ocv, r_dis, r_chg, scale, wear, delta, cap)
        out[:] = np.inf
        if few_rows:
            _runs_min(v, starts, row, delta, cap, fuel[:n_j], out)
        else:
            _points_min(v, row, delta, cap, fuel[:n_j], out)
        for i in range(n):
            ctg[t, i] = min(out[i], INFEASIBLE_G)


@njit(cache=True)
def _runs_min(
    v: np.ndarray,
    starts: np.ndarray,
    row: np.ndarray,
    delta: np.ndarray,
    cap: np.ndarray,
    fuel_dt: np.ndarray,
    out: np.ndarray,
) -> None:
    """One stage's minimum where runs of grid points share a battery row: within a run the shift is the same
    at every point, so its whole steps and weight are computed once and the run is one shifted, weighted sum
    (a loop the compiler vectorises), the points whose neighbours fall off the grid clamped apart."""
    n = v.size
    for s in range(starts.size - 1):
        a, b = starts[s], starts[s + 1]
        k = row[a]
        for j in range(fuel_dt.size):
            c = fuel_dt[j] + cap[j, k]
            m0 = int(math.floor(delta[j, k]))
            w = delta[j, k] - m0
            first = max(a, min(b, m0 + 1))  # from here both neighbours i - m0 - 1, i - m0 are on the grid
            last = min(b, max(a, n + m0))  # up to here
            low, high = c + v[0], c + v[n - 1]
            for i in range(a, first):
                out[i] = low if low < out[i] else out[i]
            # as slices, so that the loop's indices are provably in range and the compiler vectorises it
            upper, lower, o = v[first - m0 : last - m0], v[first - m0 - 1 : last - m0 - 1], out[first:last]
            for i in range(o.size):
                o[i] = min(c + ((1.0 - w) * upper[i] + w * lower[i]), o[i])
            for i in range(last, b):
                out[i] = high if high < out[i] else out[i]


@njit(cache=True)
def _points_min(
    v: np.ndarray, row: np.ndarray, delta: np.ndarray, cap: np.ndarray, fuel_dt: np.ndarray, out: np.ndarray
) -> None:
    """One stage's minimum where every grid point has its own battery row: per engine power one branch-free
    pass, the two neighbours clamped at the grid's ends (where both are the end point)."""
    n = v.size
    for j in range(fuel_dt.size):
        c = fuel_dt[j]
        d, inf = delta[j], cap[j]
        for i in range(n):
            k = row[i]
            m0 = int(math.floor(d[k]))
            w = d[k] - m0  # x_i = (1 - w) grid[i - m0] + w grid[i - m0 - 1]
            upper = min(max(i - m0, 0), n - 1)
            lower = min(max(i - m0 - 1, 0), n - 1)
            cost = c + inf[k] + ((1.0 - w) * v[upper] + w * v[lower])
            out[i] = cost if cost < out[i] else out[i]


@njit(cache=True, inline="always")
def power_at(v: float, r_dis: float, r_chg: float, current: float) -> float:
    """V I - R I^2 [kW], R by the sign of I, I squared first (the batteries' own order of operations)."""
    r = r_dis if current >= 0 else r_chg
    return (v * current - r * (current * current)) / 1000.0


@njit(cache=True)
def _battery_at(soc: float, tables: tuple) -> tuple:
    ocv_x, ocv_y, rd_x, rd_y, rc_x, rc_y = tables
    return (np.interp(soc, ocv_x, ocv_y), np.interp(soc, rd_x, rd_y), np.interp(soc, rc_x, rc_y))


@njit(cache=True, inline="always")
def _best_power(
    demand: float,
    power: np.ndarray,
    rate: np.ndarray,
    cell: tuple,
    lo: float,
    hi: float,
    soc: float,
    dt: float,
    capacity: float,
    grid: np.ndarray,
    v_next: np.ndarray,
    step: float,
    wear: tuple,
) -> tuple:
    """The least cost over the engine powers at one step of the forward pass, and the power's index (-1: none)."""
    v, r_dis, r_chg = cell
    priced = wear[0] > 0.0
    best, k = np.inf, -1
    for j in range(power.size):
        pb_raw = demand - power[j]
        pb = min(max(pb_raw, lo), hi)
        r = r_dis if pb >= 0 else r_chg
        p = pb * 1000.0
        current = 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p))
        if pb_raw <= hi + 1e-12:
            cost = rate[j] * dt + interp(soc - current * dt / capacity, grid, v_next, step)
            if priced:
                cost += step_wear(current, wear)
        else:
            cost = INFEASIBLE_G
        if cost < best:
            best, k = cost, j
    return best, k


@njit(cache=True)
def forward(
    cost_to_go: np.ndarray,
    grid: np.ndarray,
    step: float,
    engine: np.ndarray,
    fuel_rate: np.ndarray,
    demand: np.ndarray,
    soc_start: float,
    dt: float,
    capacity: float,
    tables: tuple,
    limits: tuple,
    p_engine_max: float,
    wear: tuple,
    follow_kw: np.ndarray,
    follow_fuel_rate: np.ndarray,
) -> tuple:
    """Apply the policy of ``cost_to_go`` from ``soc_start``: (fuel [g], final SOC, first infeasible step or -1);
    with a wear price (``wear[0]`` > 0) "fuel" is fuel + the priced wear, the objective the policy minimises, and
    the engine may follow the demand (``follow_kw[t]``, as in :func:`backward_pass`).

    The step of ``control.dp.soc_dp.DpPolicy.split_kw`` then the exact battery current at the actual SOC, every step.
    """
    priced = wear[0] > 0.0
    n_e = engine.size
    n_j = n_e + 1 if priced else n_e
    power = np.empty(n_e + 1)
    power[:n_e] = engine
    rate = np.empty(n_e + 1)
    rate[:n_e] = fuel_rate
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
        if priced:
            power[n_e] = follow_kw[t]
            rate[n_e] = follow_fuel_rate[t]
        best, k = _best_power(
            d, power[:n_j], rate, (v, r_dis, r_chg), lo, hi, soc, dt, capacity, grid, cost_to_go[t + 1], step, wear
        )
        if best >= INFEASIBLE_G / 10:
            return fuel, soc, t
        pb = min(max(d - power[k], lo), hi)
        fuel += rate[k] * dt
        r = r_dis if pb >= 0 else r_chg
        disc = v * v - 4.0 * r * pb * 1000.0
        current = 2.0 * pb * 1000.0 / (v + math.sqrt(disc))
        if priced:
            fuel += step_wear(current, wear)
        soc -= current * dt / capacity
    return fuel, soc, -1


@njit(cache=True)
def ramp_backward_pass(
    grid: np.ndarray,
    step: float,
    demand: np.ndarray,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    ocv: np.ndarray,
    r_dis: np.ndarray,
    r_chg: np.ndarray,
    row: np.ndarray,
    dt: float,
    capacity: float,
    ctg: np.ndarray,
    reach: np.ndarray,
    no_wear: tuple,
) -> None:
    """Fill ``ctg[t, j, :]`` for t = T-1..0 from ``ctg[T]``, with the engine power delivered over the last step (its
    grid index j) a state: from state j the step may use any engine power up to ``engine[reach[j]]`` (a genset that
    takes time to answer, ``model.components.genset_response``), and the power it uses is the next state.

    Per stage, the cost of every (engine power, grid SOC) pair, fuel + the cost-to-go of its own power at the next
    SOC (the arithmetic of :func:`_points_min`), then its running minimum over the engine powers: state j's value is
    that minimum up to ``reach[j]``. ``no_wear``: the life law's kernel terms at price 0 (no wear term).
    """
    n_t, n = demand.size, grid.size
    n_rows, n_e = lo.size, engine.size
    delta = np.empty((n_e, n_rows))
    cap = np.empty((n_e, n_rows))
    best = np.empty((n_e, n))
    scale = dt / capacity / step
    for t in range(n_t - 1, -1, -1):
        _shifts(demand[t], engine, lo, hi, ocv, r_dis, r_chg, scale, no_wear, delta, cap)
        for j in range(n_e):
            v = ctg[t + 1, j]
            c = fuel_dt[j]
            for i in range(n):
                k = row[i]
                m0 = int(math.floor(delta[j, k]))
                w = delta[j, k] - m0
                upper = min(max(i - m0, 0), n - 1)
                lower = min(max(i - m0 - 1, 0), n - 1)
                cost = c + cap[j, k] + ((1.0 - w) * v[upper] + w * v[lower])
                if j > 0 and best[j - 1, i] < cost:
                    cost = best[j - 1, i]
                best[j, i] = cost
        for j in range(n_e):
            r = reach[j]
            for i in range(n):
                ctg[t, j, i] = min(best[r, i], INFEASIBLE_G)


@njit(cache=True)
def ramp_forward(
    cost_to_go: np.ndarray,
    grid: np.ndarray,
    step: float,
    engine: np.ndarray,
    fuel_rate: np.ndarray,
    demand: np.ndarray,
    soc_start: float,
    dt: float,
    capacity: float,
    tables: tuple,
    limits: tuple,
    reach: np.ndarray,
) -> tuple:
    """Apply the policy of :func:`ramp_backward_pass`'s ``cost_to_go`` from ``soc_start`` with nothing delivered before
    the first step: (fuel [g], final SOC, first infeasible step or -1). As :func:`forward`, the engine's powers
    limited to those its last one reaches and its cost-to-go read at the power chosen."""
    current_min, current_max, soc_min, soc_max = limits
    q = capacity / dt
    soc, fuel, state = soc_start, 0.0, 0
    for t in range(demand.size):
        v, r_dis, r_chg = _battery_at(soc, tables)
        top = reach[state]
        most = engine[top] + power_at(v, r_dis, r_chg, current_max)
        d = min(demand[t], most)
        i_lo = min(max(current_min, (soc - soc_max) * q), 0.0)
        i_up = max(min(current_max, (soc - soc_min) * q), 0.0)
        lo = power_at(v, r_dis, r_chg, i_lo)
        hi = power_at(v, r_dis, r_chg, i_up)
        best, k = np.inf, -1
        for j in range(top + 1):
            pb_raw = d - engine[j]
            if pb_raw > hi + 1e-12:
                continue
            pb = min(max(pb_raw, lo), hi)
            r = r_dis if pb >= 0 else r_chg
            p = pb * 1000.0
            current = 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p))
            cost = fuel_rate[j] * dt + interp(soc - current * dt / capacity, grid, cost_to_go[t + 1, j], step)
            if cost < best:
                best, k = cost, j
        if k < 0 or best >= INFEASIBLE_G / 10:
            return fuel, soc, t
        pb = min(max(d - engine[k], lo), hi)
        fuel += fuel_rate[k] * dt
        r = r_dis if pb >= 0 else r_chg
        current = 2.0 * pb * 1000.0 / (v + math.sqrt(v * v - 4.0 * r * pb * 1000.0))
        soc -= current * dt / capacity
        state = k
    return fuel, soc, -1
