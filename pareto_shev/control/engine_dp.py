"""Dynamic programming with the engine's state: a genset that may switch off, with a start fuel.

The state is (SOC, e_{k-1}), e in {off, on} (``model.engine_rules``). At step k the engine is switched on
(electric power on the grid [power_min_kw, power_max_kw], fuel(P) dt, plus the start fuel when e_{k-1} = off)
or off (no power, no fuel: the battery gives the whole demand within its limits, friction takes a braking
surplus). With V_k(s, e) the least fuel from step k at SOC s after state e::

    on_k(s)    = min_P [fuel(P) dt + V_{k+1}(s'(s, P), on)]
    off_k(s)   = V_{k+1}(s'(s, 0), off)                     (infeasible where the battery cannot supply the demand)
    V_k(s, on)  = min(off_k(s), on_k(s))
    V_k(s, off) = min(off_k(s), on_k(s) + start_fuel_g)

with the always-on DP's SOC grid, its linear interpolation of the cost-to-go, exact currents and terminal
window (``control.dp``); the final engine state is free. Minimum on and off times are not modelled by this
DP yet: a rule that sets them is refused here (one line naming the field) rather than solved as if it had none.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.powertrain import Powertrain

OFF, ON = 0, 1


@dataclass
class EngineDpPolicy:
    """The cost-to-go of one backward pass with the engine state, and the policy it implies.

    ``cost_to_go[e]`` is V_k(., e) for e = off, on: shape (2, T + 1, soc_points) [g].
    """

    scenario: Scenario
    cost_to_go: np.ndarray
    soc_grid: np.ndarray
    engine_grid: np.ndarray
    target_soc: float
    solve_time_s: float
    pt: Powertrain
    engine_before: int
    """e_{-1}: off, unless the scenario's ``engine_on_initial``."""

    def fuel_to_go_g(self, t: int, soc: float | np.ndarray) -> float | np.ndarray:
        """Optimal fuel from (t, SOC) to the end [g], the engine in its state before t = 0 (at t = 0) or off."""
        state = self.engine_before if t == 0 else OFF
        return np.interp(soc, self.soc_grid, self.cost_to_go[state, t])

    def decide(self, t: int, soc: float, demand_kw: float, before: int) -> tuple[int, float, float, float]:
        """(e_t, battery power [kW], engine power [kW], fuel of the step incl. a start [g]) at (t, SOC, e_{t-1})."""
        pt, dt = self.pt, self.scenario.controller.dt_s
        start = pt.engine.start_fuel_g if before == OFF else 0.0
        fuel_on = np.asarray(pt.genset.fuel_gps(self.engine_grid), dtype=float) * dt
        on_cost, on_pb = _row(pt, dt, soc, demand_kw, self.engine_grid, fuel_on, self.soc_grid,
                              self.cost_to_go[ON, t + 1])  # fmt: skip
        k = int(np.argmin(on_cost))
        off_cost, off_pb = _row(pt, dt, soc, demand_kw, np.zeros(1), np.zeros(1), self.soc_grid,
                                self.cost_to_go[OFF, t + 1])  # fmt: skip
        if off_cost[0] <= on_cost[k] + start:
            if off_cost[0] >= INFEASIBLE_G / 10:
                raise ConfigError(f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal "
                                  "window cannot be met")  # fmt: skip
            return OFF, float(off_pb[0]), 0.0, 0.0
        if on_cost[k] >= INFEASIBLE_G / 10:
            raise ConfigError(f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal window "
                              "cannot be met")  # fmt: skip
        return ON, float(on_pb[k]), float(self.engine_grid[k]), float(fuel_on[k]) + start

    def command(self, t: int, soc: float, demand_kw: float, was_on: bool) -> tuple[float, bool]:
        """(battery power [kW], engine on) at step t, SOC and the engine's last state (for driving a trace)."""
        state, pb, _, _ = self.decide(t, soc, demand_kw, ON if was_on else OFF)
        return pb, state == ON

    def forward_detail(self, demand_kw: np.ndarray, soc_start: float) -> dict[str, float]:
        """Apply the policy from ``soc_start``: fuel (starts included) [g], final SOC, starts, engine-on steps."""
        pt, dt = self.pt, self.scenario.controller.dt_s
        q = pt.battery.capacity_c
        soc, fuel, before, starts, on_steps = soc_start, 0.0, self.engine_before, 0, 0
        for t, demand in enumerate(demand_kw):
            state, pb, _, step_fuel = self.decide(t, soc, float(demand), before)
            starts += int(state == ON and before == OFF)
            on_steps += int(state == ON)
            fuel += step_fuel
            soc -= pt.battery.current_a(pb, soc) * dt / q
            before = state
        return {"fuel_g": fuel, "soc_final": soc, "engine_starts": starts, "engine_on_s": on_steps * dt}

    def forward(self, demand_kw: np.ndarray, soc_start: float) -> tuple[float, float]:
        """Apply the policy from ``soc_start`` over the demands: (fuel [g], final SOC)."""
        d = self.forward_detail(demand_kw, soc_start)
        return d["fuel_g"], d["soc_final"]


INFEASIBLE_G = 1e9


def _row(pt: Powertrain, dt: float, soc: float, demand: float, engine: np.ndarray, fuel: np.ndarray,
         grid: np.ndarray, v_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Cost of each engine power at one SOC: fuel + interpolated cost-to-go, and the battery powers."""
    b = pt.battery
    lo, hi = b.power_bounds_kw(soc, dt)
    pb_raw = demand - engine
    pb = np.minimum(np.maximum(pb_raw, lo), hi)
    soc_next = soc - np.asarray(b.current_a(pb, np.full(pb.shape, soc)), dtype=float) * dt / b.capacity_c
    cost = fuel + np.interp(soc_next, grid, v_next)
    return np.where(pb_raw <= hi + 1e-12, cost, INFEASIBLE_G), pb


def _check_rule(pt: Powertrain) -> None:
    for field in ("min_on_s", "min_off_s"):
        if getattr(pt.engine, field) > 0:
            raise ConfigError(f"genset.start_stop.{field}: minimum times are not in the DP yet; got "
                              f"{getattr(pt.engine, field)!r} s (set it to 0)")  # fmt: skip


def engine_dp_backward(scenario: Scenario, pt: Powertrain, demand_kw: np.ndarray, grid: np.ndarray,
                       engine_points: int, terminal: np.ndarray, target: float) -> EngineDpPolicy:  # fmt: skip
    """The backward pass with the engine state (see module docstring), on the always-on DP's SOC grid; compiled
    (``control.engine_dp_kernels``), equal to :func:`engine_dp_backward_numpy` to the last bit."""
    from pareto_shev.control import engine_dp_kernels as kernels  # numba: imported when a DP runs

    _check_rule(pt)
    started = time.perf_counter()
    b, dt = pt.battery, scenario.controller.dt_s
    engine = np.linspace(pt.engine.power_min_kw, pt.genset.power_max_kw, engine_points)
    fuel = np.asarray(pt.genset.fuel_gps(engine), dtype=float) * dt
    lo, hi = (np.asarray(x, dtype=float) for x in b.power_bounds_kw_vec(grid, dt))
    v = np.asarray(b.ocv_v(grid), dtype=float) * np.ones(grid.size)
    r_dis = np.asarray(b.resistance_ohm(grid, np.ones(grid.size)), dtype=float) * np.ones(grid.size)
    r_chg = np.asarray(b.resistance_ohm(grid, -np.ones(grid.size)), dtype=float) * np.ones(grid.size)
    n = len(demand_kw)
    ctg = np.empty((2, n + 1, grid.size))
    ctg[:, n] = terminal
    step = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    kernels.engine_backward(grid, step, np.asarray(demand_kw, dtype=float), engine, fuel, lo, hi, v, r_dis, r_chg,
                            dt, b.capacity_c, float(pt.engine.start_fuel_g), ctg[OFF], ctg[ON])  # fmt: skip
    before = ON if scenario.engine_on_initial else OFF
    return EngineDpPolicy(scenario, ctg, grid, engine, target, time.perf_counter() - started, pt, before)


def engine_dp_backward_numpy(scenario: Scenario, pt: Powertrain, demand_kw: np.ndarray, grid: np.ndarray,
                             engine_points: int, terminal: np.ndarray, target: float) -> EngineDpPolicy:  # fmt: skip
    """:func:`engine_dp_backward` in numpy (the reference of the compiled pass)."""
    _check_rule(pt)
    rule, dt = pt.engine, scenario.controller.dt_s
    started = time.perf_counter()
    b = pt.battery
    engine = np.linspace(rule.power_min_kw, pt.genset.power_max_kw, engine_points)
    fuel = np.asarray(pt.genset.fuel_gps(engine), dtype=float)[None, :] * dt
    lo, hi = b.power_bounds_kw_vec(grid, dt)
    lo, hi = lo[:, None], hi[:, None]
    n = len(demand_kw)
    ctg = np.empty((2, n + 1, grid.size))
    ctg[:, n] = terminal
    q = b.capacity_c
    soc_col = grid[:, None]
    for k in range(n - 1, -1, -1):
        d = float(demand_kw[k])
        pb_raw = d - engine[None, :]
        pb = np.minimum(np.maximum(pb_raw, lo), hi)
        soc_next = soc_col - b.current_a(pb, np.broadcast_to(soc_col, pb.shape)) * dt / q
        on = fuel + np.interp(soc_next.ravel(), grid, ctg[ON, k + 1]).reshape(soc_next.shape)
        on = np.where(pb_raw <= hi + 1e-12, on, INFEASIBLE_G).min(axis=1)
        pb0 = np.minimum(np.maximum(d, lo[:, 0]), hi[:, 0])
        soc0 = grid - b.current_a(pb0, grid) * dt / q
        off = np.where(d <= hi[:, 0] + 1e-12, np.interp(soc0, grid, ctg[OFF, k + 1]), INFEASIBLE_G)
        ctg[ON, k] = np.minimum(np.minimum(off, on), INFEASIBLE_G)
        ctg[OFF, k] = np.minimum(np.minimum(off, on + rule.start_fuel_g), INFEASIBLE_G)
    before = ON if scenario.engine_on_initial else OFF
    return EngineDpPolicy(scenario, ctg, grid, engine, target, time.perf_counter() - started, pt, before)
