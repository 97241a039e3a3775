"""The engine-state DP's backward pass, compiled (numba): the same operations on the same numbers as the numpy
reference (``control.dp.engine_dp.engine_dp_backward_numpy``), so the same cost-to-go to the last bit (a test).

With a wear price (``wear[0]`` > 0, ``BatteryLife.kernel_terms``) each step's priced wear of its battery current
is added to its cost, running or stopped (and the forward pass's "fuel" is fuel + priced wear, the objective the
policy minimises); at price 0 nothing is added and every number is the unpriced pass's."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pareto_shev.control.dp.soc_dp_kernels import INFEASIBLE_G, _battery_at, cell, interp, power_at, step_wear


@njit(cache=True, inline="always")
def _next_soc(soc: float, pb: float, v: float, r_dis: float, r_chg: float, dt: float, q: float) -> float:
    r = r_dis if pb >= 0.0 else r_chg
    p = pb * 1000.0
    return soc - 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p)) * dt / q


@njit(cache=True, inline="always")
def _interp_sloped(x: float, xp: np.ndarray, fp: np.ndarray, slopes: np.ndarray, inv_step: float) -> float:
    """``dp_kernels.interp`` with the slopes of the stage's cost-to-go computed once (the same expression, so the
    same number to the last bit: ``np.interp``'s arithmetic) and the first guess by a multiplication."""
    n = xp.size
    if n == 1 or x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    j = cell(x, xp, int((x - xp[0]) * inv_step))
    if xp[j] == x:
        return fp[j]
    return slopes[j] * (x - xp[j]) + fp[j]


@njit(cache=True, inline="always")
def _slopes(xp: np.ndarray, fp: np.ndarray, out: np.ndarray) -> None:
    for j in range(xp.size - 1):
        out[j] = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])


@njit(cache=True, inline="always")
def _grid_index(x: float, grid: np.ndarray, inv_step: float) -> int:
    n = grid.size
    if x <= grid[0]:
        return 0
    if x >= grid[n - 1]:
        return n - 1
    return cell(x, grid, int((x - grid[0]) * inv_step))


@njit(cache=True, inline="always")
def _floor_to_go(grid: np.ndarray, fp: np.ndarray, inv_step: float, x_low: float, x_high: float) -> float:
    """A lower bound on the cost-to-go interpolated anywhere in [x_low, x_high], as computed: the least grid value
    over the cells that span it, widened by a cell each side, less 1e-12 of the largest there and 1e-9 g (more
    than an interpolation's rounding). The next SOC of every battery power of the step lies in that range, so an
    engine power whose fuel plus this exceeds the best found cannot be the least, and is skipped: the minimum is
    the full loop's to the last bit."""
    a, b = _grid_index(x_low, grid, inv_step), _grid_index(x_high, grid, inv_step)
    lo_i, hi_i = max(min(a, b) - 1, 0), min(max(a, b) + 2, grid.size - 1)
    least, largest = fp[lo_i], abs(fp[lo_i])
    for k in range(lo_i + 1, hi_i + 1):
        least = fp[k] if fp[k] < least else least
        largest = abs(fp[k]) if abs(fp[k]) > largest else largest
    return least - 1e-12 * largest - 1e-9


@njit(cache=True, inline="always")
def _least_on(
    cell_i: tuple,
    d: float,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    p_min: float,
    grid: np.ndarray,
    v_on: np.ndarray,
    s_on: np.ndarray,
    inv_step: float,
    dt: float,
    q: float,
    wear: tuple,
) -> float:
    """The least cost of running the step from grid SOC ``cell_i = (soc, lo, hi, v, r_dis, r_chg)`` into the
    cost-to-go ``v_on``, over the engine powers (:func:`engine_backward`'s inner loop, with its pruning: the priced
    wear is >= 0, so the floor stays a lower bound)."""
    soc, lo, hi, v, r_dis, r_chg = cell_i
    priced = wear[0] > 0.0
    best = INFEASIBLE_G
    feasible = False
    clipped = math.nan  # the cost-to-go where the battery power clips at its charge limit
    floor = _floor_to_go(
        grid,
        v_on,
        inv_step,
        _next_soc(soc, hi, v, r_dis, r_chg, dt, q),
        _next_soc(soc, min(lo, hi), v, r_dis, r_chg, dt, q),
    )
    for j in range(engine.size):
        pb_raw = d - engine[j]
        if not pb_raw <= hi + 1e-12 or (engine[j] < p_min and not pb_raw < lo):
            continue
        if feasible and fuel_dt[j] + floor > best:  # it cannot be the least: not computed
            continue
        if pb_raw < lo and clipped == clipped:  # every power that clips there gives the same next SOC
            cost = fuel_dt[j] + clipped
        else:
            pb = min(max(pb_raw, lo), hi)
            to_go = _interp_sloped(_next_soc(soc, pb, v, r_dis, r_chg, dt, q), grid, v_on, s_on, inv_step)
            if priced:
                to_go += step_wear(_current(pb, v, r_dis, r_chg), wear)
            if pb_raw < lo:
                clipped = to_go
            cost = fuel_dt[j] + to_go
        if not feasible or cost < best:
            best = cost
            feasible = True
    return best


@njit(cache=True)
def engine_backward(
    grid: np.ndarray,
    step: float,
    demand: np.ndarray,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    v: np.ndarray,
    r_dis: np.ndarray,
    r_chg: np.ndarray,
    dt: float,
    q: float,
    start_fuel: float,
    p_min: float,
    off: np.ndarray,
    on: np.ndarray,
    wear: tuple,
) -> None:
    """Fill ``off[k]`` and ``on[k]`` (V_k(., e_{k-1})) for k = T-1 .. 0 from their rows T (the terminal cost); an
    engine power below ``p_min`` (the rule's least power while on) only where the battery clips at its charge
    limit (the plant's least power yields there)."""
    n_t, n_s = demand.size, grid.size
    inv_step = 1.0 / step
    s_on, s_off = np.empty(max(n_s - 1, 1)), np.empty(max(n_s - 1, 1))
    for k in range(n_t - 1, -1, -1):
        d = demand[k]
        v_on, v_off = on[k + 1], off[k + 1]
        _slopes(grid, v_on, s_on)
        _slopes(grid, v_off, s_off)
        for i in range(n_s):
            cell_i = (grid[i], lo[i], hi[i], v[i], r_dis[i], r_chg[i])
            best = _least_on(cell_i, d, engine, fuel_dt, p_min, grid, v_on, s_on, inv_step, dt, q, wear)
            stop = INFEASIBLE_G
            if d <= hi[i] + 1e-12:
                pb = min(max(d, lo[i]), hi[i])
                stop = _interp_sloped(
                    _next_soc(grid[i], pb, v[i], r_dis[i], r_chg[i], dt, q), grid, v_off, s_off, inv_step
                )
                if wear[0] > 0.0:
                    stop += step_wear(_current(pb, v[i], r_dis[i], r_chg[i]), wear)
            on[k, i] = min(min(stop, best), INFEASIBLE_G)
            off[k, i] = min(min(stop, best + start_fuel), INFEASIBLE_G)


@njit(cache=True, inline="always")
def _best_running(
    engine_ok: np.ndarray,
    soc_next: np.ndarray,
    fuel_dt: np.ndarray,
    grid: np.ndarray,
    v_to: np.ndarray,
    slopes: np.ndarray,
    inv_step: float,
    floor_range: tuple,
) -> float:
    """The least cost of running the step into the cost-to-go ``v_to``, over the engine powers allowed
    (``engine_ok``) with their next SOCs (``soc_next``): the minimum of :func:`engine_backward`'s loop, with its
    pruning (a power whose fuel plus a lower bound of the cost-to-go exceeds the best is not interpolated)."""
    best = INFEASIBLE_G
    feasible = False
    floor = _floor_to_go(grid, v_to, inv_step, floor_range[0], floor_range[1])
    for j in range(fuel_dt.size):
        if not engine_ok[j]:
            continue
        if feasible and fuel_dt[j] + floor > best:
            continue
        cost = fuel_dt[j] + _interp_sloped(soc_next[j], grid, v_to, slopes, inv_step)
        if not feasible or cost < best:
            best = cost
            feasible = True
    return best


@njit(cache=True)
def engine_backward_timed(
    grid: np.ndarray,
    step: float,
    demand: np.ndarray,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    v: np.ndarray,
    r_dis: np.ndarray,
    r_chg: np.ndarray,
    dt: float,
    q: float,
    start_fuel: float,
    p_min: float,
    m_off: int,
    m_on: int,
    ctg: np.ndarray,
    wear: tuple,
) -> None:
    """Fill ``ctg[state, k]`` for k = T-1 .. 0 from its rows T, with minimum times as timer states (off for
    1 .. m_off steps at 0 .. m_off - 1, on for 1 .. m_on at m_off .. m_off + m_on - 1): the arithmetic of
    ``control.dp.engine_dp.engine_dp_backward_timed`` (a test holds them equal to the last bit)."""
    n_t, n_s = demand.size, grid.size
    inv_step = 1.0 / step
    slopes = np.empty((m_off + m_on, max(n_s - 1, 1)))
    on_to = np.empty(m_on + 1)  # index a: running the step into "on for a steps"
    off_to = np.empty(m_off + 1)
    engine_ok = np.empty(engine.size, dtype=np.bool_)
    soc_next = np.empty(engine.size)
    priced = wear[0] > 0.0
    step_cost = np.empty(engine.size)  # fuel, and with a wear price the priced wear
    step_cost[:] = fuel_dt
    for k in range(n_t - 1, -1, -1):
        d = demand[k]
        for state in range(m_off + m_on):
            _slopes(grid, ctg[state, k + 1], slopes[state])
        for i in range(n_s):
            cell_i = (grid[i], lo[i], hi[i], v[i], r_dis[i], r_chg[i])
            _running_options(cell_i, d, engine, fuel_dt, p_min, dt, q, wear, engine_ok, soc_next, step_cost)
            span = (
                _next_soc(grid[i], hi[i], v[i], r_dis[i], r_chg[i], dt, q),
                _next_soc(grid[i], min(lo[i], hi[i]), v[i], r_dis[i], r_chg[i], dt, q),
            )
            for a in range(1, m_on + 1):
                row = m_off + a - 1
                on_to[a] = _best_running(
                    engine_ok, soc_next, step_cost, grid, ctg[row, k + 1], slopes[row], inv_step, span
                )
            can_off = d <= hi[i] + 1e-12
            pb0 = min(max(d, lo[i]), hi[i])
            soc0 = _next_soc(grid[i], pb0, v[i], r_dis[i], r_chg[i], dt, q)
            wear0 = step_wear(_current(pb0, v[i], r_dis[i], r_chg[i]), wear) if priced else 0.0
            for a in range(1, m_off + 1):
                off_to[a] = (
                    _interp_sloped(soc0, grid, ctg[a - 1, k + 1], slopes[a - 1], inv_step) if can_off else INFEASIBLE_G
                )
                if priced and can_off:
                    off_to[a] += wear0
            _timer_values(ctg[:, k, i], on_to, off_to, m_off, m_on, on_to[1] + start_fuel, can_off)


@njit(cache=True, inline="always")
def _running_options(
    cell_i: tuple,
    d: float,
    engine: np.ndarray,
    fuel_dt: np.ndarray,
    p_min: float,
    dt: float,
    q: float,
    wear: tuple,
    engine_ok: np.ndarray,
    soc_next: np.ndarray,
    step_cost: np.ndarray,
) -> None:
    """The step's battery power and next SOC of each engine power from grid SOC ``cell_i = (soc, lo, hi, v, r_dis,
    r_chg)``, once for every timer state: whether it is allowed, its next SOC and (with a wear price) its fuel +
    priced wear (``step_cost`` holds the fuel alone otherwise)."""
    soc, lo, hi, v, r_dis, r_chg = cell_i
    priced = wear[0] > 0.0
    for j in range(engine.size):
        pb_raw = d - engine[j]
        engine_ok[j] = pb_raw <= hi + 1e-12 and (engine[j] >= p_min or pb_raw < lo)
        soc_next[j] = _next_soc(soc, min(max(pb_raw, lo), hi), v, r_dis, r_chg, dt, q)
        if priced:
            pb_j = min(max(pb_raw, lo), hi)
            step_cost[j] = fuel_dt[j] + step_wear(_current(pb_j, v, r_dis, r_chg), wear)


@njit(cache=True, inline="always")
def _timer_values(
    out: np.ndarray, on_to: np.ndarray, off_to: np.ndarray, m_off: int, m_on: int, start: float, can_off: bool
) -> None:
    """Each timer state's value at one (k, SOC) from the costs of running into ``on_to[a]`` and stopping into
    ``off_to[a]`` (``start``: running from a stop, the start fuel in it)."""
    for age in range(1, m_on + 1):  # running, for ``age`` steps
        value = on_to[min(age + 1, m_on)]
        if age >= m_on:
            value = min(value, off_to[1])
        out[m_off + age - 1] = min(value, INFEASIBLE_G)
    for age in range(1, m_off + 1):  # stopped, for ``age`` steps
        stay = off_to[min(age + 1, m_off)]
        if age >= m_off:
            value = min(stay, start)
        else:  # too young to start: only where the battery alone cannot supply the step (forced)
            value = stay if can_off else start
        out[age - 1] = min(value, INFEASIBLE_G)


@njit(cache=True, inline="always")
def _best_power(
    at: tuple,
    d: float,
    engine: np.ndarray,
    fuel_on: np.ndarray,
    p_min: float,
    grid: np.ndarray,
    to_go: np.ndarray,
    step: float,
    dt: float,
    capacity: float,
    wear: tuple,
) -> tuple:
    """(least cost, its engine power's index) of running the step at ``at = (soc, lo, hi, v, r_dis, r_chg)``
    into the cost-to-go ``to_go``: :func:`engine_forward`'s choice, np.argmin's first least."""
    soc, lo, hi, v, r_dis, r_chg = at
    best, k = np.inf, -1
    for j in range(engine.size):
        pb_raw = d - engine[j]
        pb = min(max(pb_raw, lo), hi)
        current = _current(pb, v, r_dis, r_chg)
        cost = fuel_on[j] + interp(soc - current * dt / capacity, grid, to_go, step)
        if wear[0] > 0.0:
            cost += step_wear(current, wear)
        if not pb_raw <= hi + 1e-12 or (engine[j] < p_min and not pb_raw < lo):
            cost = INFEASIBLE_G
        if cost < best:
            best, k = cost, j
    return best, k


@njit(cache=True, inline="always")
def _stop_option(
    at: tuple, d: float, grid: np.ndarray, to_go: np.ndarray, step: float, dt: float, capacity: float, wear: tuple
) -> tuple:
    """(cost, battery power, priced wear) of the engine off over the step at ``at = (soc, lo, hi, v, r_dis,
    r_chg)`` into the cost-to-go ``to_go``: :func:`engine_forward`'s off option (infeasible where the battery alone
    cannot give the demand)."""
    soc, lo, hi, v, r_dis, r_chg = at
    pb_off = min(max(d, lo), hi)
    off_cost = 0.0 + interp(soc - _current(pb_off, v, r_dis, r_chg) * dt / capacity, grid, to_go, step)
    off_wear = step_wear(_current(pb_off, v, r_dis, r_chg), wear) if wear[0] > 0.0 else 0.0
    off_cost += off_wear
    if not d <= hi + 1e-12:
        off_cost = INFEASIBLE_G
    return off_cost, pb_off, off_wear


@njit(cache=True, inline="always")
def _timer_moves(state: int, m_off: int, m_on: int) -> tuple:
    """(running before, the state a stop leads to, the state running leads to, may start, may stop) from a timer
    state (off for 1 .. m_off steps at 0 .. m_off - 1, on for 1 .. m_on at m_off ..)."""
    was_on = state >= m_off
    age = state - m_off + 1 if was_on else state + 1
    off_target = 0 if was_on else min(age + 1, m_off) - 1
    on_target = m_off + (min(age + 1, m_on) if was_on else 1) - 1
    return was_on, off_target, on_target, (not was_on) and age >= m_off, was_on and age >= m_on


@njit(cache=True, inline="always")
def _power_box(soc: float, v: float, r_dis: float, r_chg: float, limits: tuple, q: float) -> tuple:
    """The battery power box [kW] at ``soc``: the current limits, and the currents that keep the SOC in its
    limits over the step (``q``: capacity per step [A])."""
    current_min, current_max, soc_min, soc_max = limits
    i_lo = min(max(current_min, (soc - soc_max) * q), 0.0)
    i_up = max(min(current_max, (soc - soc_min) * q), 0.0)
    return power_at(v, r_dis, r_chg, i_lo), power_at(v, r_dis, r_chg, i_up)


@njit(cache=True)
def engine_forward(
    ctg: np.ndarray,
    m_off: int,
    m_on: int,
    grid: np.ndarray,
    step: float,
    engine: np.ndarray,
    fuel_on: np.ndarray,
    demand: np.ndarray,
    soc_start: float,
    before: int,
    dt: float,
    capacity: float,
    tables: tuple,
    limits: tuple,
    start_fuel: float,
    p_min: float,
    wear: tuple,
) -> tuple:
    """Apply the policy from ``soc_start`` over the engine states (``control.dp.engine_dp.EngineStates``: off for
    1 .. m_off steps at 0 .. m_off - 1, on for 1 .. m_on at m_off ..; one each without minimum times): (fuel [g],
    final SOC, starts, engine-on steps, first infeasible step or -1, the state before it); the arithmetic of
    ``EngineDpPolicy.decide`` step by step (a test holds them equal to the last bit, with and without timers)."""
    q = capacity / dt
    soc, fuel, state, starts, on_steps = soc_start, 0.0, before, 0, 0
    for t in range(demand.size):
        was_on, off_target, on_target, may_start, may_stop = _timer_moves(state, m_off, m_on)
        v, r_dis, r_chg = _battery_at(soc, tables)
        lo, hi = _power_box(soc, v, r_dis, r_chg, limits, q)
        d, at = demand[t], (soc, lo, hi, v, r_dis, r_chg)
        off_cost, pb_off, off_wear = _stop_option(at, d, grid, ctg[off_target, t + 1], step, dt, capacity, wear)
        best, k = _best_power(at, d, engine, fuel_on, p_min, grid, ctg[on_target, t + 1], step, dt, capacity, wear)
        start = 0.0 if was_on else start_fuel
        forced = (not was_on) and off_cost >= INFEASIBLE_G / 10
        off_ok = (not was_on) or may_stop
        on_ok = was_on or may_start or forced
        chosen = np.inf
        if off_ok:  # min() over the options in order (off, on): the first least, off on a tie
            chosen, pb, step_fuel, nxt = off_cost, pb_off, off_wear, off_target
        if on_ok and (not off_ok or best + start < chosen):
            chosen, pb, nxt = best + start, min(max(d - engine[k], lo), hi), on_target
            step_fuel = fuel_on[k] + start
            if wear[0] > 0.0:
                step_fuel += step_wear(_current(pb, v, r_dis, r_chg), wear)
        if chosen >= INFEASIBLE_G / 10:
            return fuel, soc, starts, on_steps, t, state
        now_on = nxt >= m_off
        starts += 1 if now_on and not was_on else 0
        on_steps += 1 if now_on else 0
        fuel += step_fuel
        r = r_dis if pb >= 0 else r_chg
        disc = v * v - 4.0 * r * pb * 1000.0
        soc -= 2.0 * pb * 1000.0 / (v + math.sqrt(disc)) * dt / capacity
        state = nxt
    return fuel, soc, starts, on_steps, -1, state


@njit(cache=True, inline="always")
def _current(pb: float, v: float, r_dis: float, r_chg: float) -> float:
    """The battery current of a candidate power, in the array path's order (P in W first)."""
    r = r_dis if pb >= 0 else r_chg
    p = pb * 1000.0
    return 2.0 * p / (v + math.sqrt(v * v - 4.0 * r * p))
