"""Dynamic programming with the engine's state: a genset that may switch off, with a start fuel.

The state is (SOC, e_{k-1}), e in {off, on} (``model.components.engine_rules``). At step k the engine is switched on
(electric power on the grid [power_min_kw, power_max_kw], fuel(P) dt, plus the start fuel when e_{k-1} = off)
or off (no power, no fuel: the battery gives the whole demand within its limits, friction takes a braking
surplus). With V_k(s, e) the least fuel from step k at SOC s after state e::

    on_k(s)    = min_P [fuel(P) dt + V_{k+1}(s'(s, P), on)]
    off_k(s)   = V_{k+1}(s'(s, 0), off)                     (infeasible where the battery cannot supply the demand)
    V_k(s, on)  = min(off_k(s), on_k(s))
    V_k(s, off) = min(off_k(s), on_k(s) + start_fuel_g)

with the always-on DP's SOC grid, its linear interpolation of the cost-to-go and exact currents (``control.dp.soc_dp``),
and an end condition (``control.dp.dp_terminal``: its own the final charge valued at a price, since a window's edge
makes an engine that is off at the end start again for the last 1e-4 of charge); the final engine state is free.
Minimum on and off times are timer states (:class:`EngineStates`: off for 1 .. m_off steps, on for 1 .. m_on
steps). The backward pass is compiled (``control.dp.engine_dp_kernels``) with and without them, and so is the
forward pass, each equal to its numpy reference to the last bit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.dp.dp_terminal import DpTerminal, SocWindow
from pareto_shev.errors import ConfigError
from pareto_shev.model.powertrain import Powertrain

OFF, ON = 0, 1


@dataclass
class EngineDpPolicy:
    """The cost-to-go of one backward pass with the engine state, and the policy it implies.

    ``cost_to_go[state]`` is V_k(., state) for the engine states of :class:`EngineStates` (off for 1 .. m_off
    steps, then on for 1 .. m_on steps; with no minimum times one each: index 0 off, 1 on): shape
    (m_off + m_on, T + 1, soc_points) [g].
    """

    scenario: Scenario
    cost_to_go: np.ndarray
    soc_grid: np.ndarray
    engine_grid: np.ndarray
    target_soc: float
    solve_time_s: float
    pt: Powertrain
    engine_before: int
    """The state before t = 0: off (free to start), unless the scenario's ``engine_on_initial`` (free to stop)."""
    states: EngineStates | None = None
    end: DpTerminal = SocWindow()
    """The end condition the cost-to-go holds (``control.dp.dp_terminal``)."""
    wear_price_g_per_life: float = 0.0
    """The price of the battery's wear in the cost [g per unit of life] (0: fuel alone); with a price, costs and the
    forward pass's "fuel" are fuel + the priced wear."""

    def __post_init__(self) -> None:
        if self.states is None:
            self.states = EngineStates(1, 1)
        self._driving = self.engine_before
        # the fuel of one step at each grid power: the same at every step (decide runs once a controller step)
        dt = self.scenario.controller.dt_s
        self._fuel_on = np.asarray(self.pt.genset.fuel_gps(self.engine_grid), dtype=float) * dt
        self._wear = wear_terms(self.pt, dt, self.wear_price_g_per_life)

    def fuel_to_go_g(self, t: int, soc: float | np.ndarray) -> float | np.ndarray:
        """Optimal fuel from (t, SOC) to the end [g], the engine in its state before t = 0 (at t = 0) or off."""
        state = self.engine_before if t == 0 else self.states.off(self.states.m_off)
        return np.interp(soc, self.soc_grid, self.cost_to_go[state, t])

    def end_price(self, end_soc: float, fuel_bound_g: float) -> float:
        """The price that brings a forward pass ending at ``end_soc`` to the target (``DpTerminal.end_price``)."""
        return self.end.end_price(self, end_soc, fuel_bound_g)

    def decide(self, t: int, soc: float, demand_kw: float, before: int) -> tuple[int, float, float, float]:
        """(state after step t, battery power [kW], engine power [kW], fuel of the step incl. a start [g]) at
        (t, SOC, the engine's state before t)."""
        pt, dt, st = self.pt, self.scenario.controller.dt_s, self.states
        fuel_on = self._fuel_on
        options = []  # (cost, next state, battery power, engine power, step fuel)
        off_next, on_next, start_allowed, stop_allowed = st.moves(before)
        off_cost, off_pb, off_wear = _row(
            pt,
            dt,
            soc,
            demand_kw,
            np.zeros(1),
            np.zeros(1),
            self.soc_grid,
            self.cost_to_go[st.off(1) if st.is_on(before) else off_next, t + 1],
            wear_price=self.wear_price_g_per_life,
        )
        if not st.is_on(before) or stop_allowed:
            options.append((off_cost[0], st.off(1) if st.is_on(before) else off_next, off_pb[0], 0.0, off_wear[0]))
        target = st.on(1) if not st.is_on(before) else on_next
        on_cost, on_pb, on_wear = _row(
            pt,
            dt,
            soc,
            demand_kw,
            self.engine_grid,
            fuel_on,
            self.soc_grid,
            self.cost_to_go[target, t + 1],
            pt.engine.power_min_kw,
            wear_price=self.wear_price_g_per_life,
        )
        k = int(np.argmin(on_cost))
        start = pt.engine.start_fuel_g if not st.is_on(before) else 0.0
        forced = not st.is_on(before) and off_cost[0] >= INFEASIBLE_G / 10
        if st.is_on(before) or start_allowed or forced:
            pe = float(self.engine_grid[k])
            # the step's "fuel" is the objective: fuel + the priced wear (none without a price)
            options.append((on_cost[k] + start, target, on_pb[k], pe, float(fuel_on[k]) + start + on_wear[k]))
        cost, nxt, pb, pe, fuel = min(options, key=lambda o: o[0])
        if cost >= INFEASIBLE_G / 10:
            raise ConfigError(
                f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal window cannot be met"
            )
        return nxt, float(pb), pe, fuel

    def command(self, t: int, soc: float, demand_kw: float, was_on: bool) -> tuple[float, bool]:
        """(battery power [kW], engine on) at step t, for driving a trace from t = 0 in order (the policy follows
        the engine's state, and its age, along the drive)."""
        if t == 0:
            self._driving = self.engine_before
        state, pb, _, _ = self.decide(t, soc, demand_kw, self._driving)
        self._driving = state
        return pb, self.states.is_on(state)

    def forward_detail(self, demand_kw: np.ndarray, soc_start: float) -> dict[str, float]:
        """Apply the policy from ``soc_start``: fuel (starts included) [g], final SOC, starts, engine-on steps
        (compiled, ``engine_dp_kernels.engine_forward``, with and without minimum times; equal to
        :meth:`forward_detail_numpy` to the last bit)."""
        from pareto_shev.control.dp import engine_dp_kernels as kernels

        b, dt = self.pt.battery, self.scenario.controller.dt_s
        step = float(self.soc_grid[1] - self.soc_grid[0]) if self.soc_grid.size > 1 else 1.0
        st = self.states
        fuel, soc, starts, on_steps, failed, state = kernels.engine_forward(
            self.cost_to_go,
            st.m_off,
            st.m_on,
            self.soc_grid,
            step,
            self.engine_grid,
            self._fuel_on,
            np.asarray(demand_kw, dtype=float),
            float(soc_start),
            int(self.engine_before),
            dt,
            b.capacity_c,
            b.dp_tables(),
            (b.current_min_a, b.current_max_a, b.soc_min, b.soc_max),
            float(self.pt.engine.start_fuel_g),
            float(self.pt.engine.power_min_kw),
            self._wear,
        )
        if failed >= 0:  # the step of the numpy pass raises, naming the step and the SOC
            self.decide(int(failed), float(soc), float(demand_kw[failed]), int(state))
        return {
            "fuel_g": float(fuel),
            "soc_final": float(soc),
            "engine_starts": int(starts),
            "engine_on_s": int(on_steps) * dt,
        }

    def forward_detail_numpy(self, demand_kw: np.ndarray, soc_start: float) -> dict[str, float]:
        """:meth:`forward_detail` step by step in numpy (the reference; the timer states' path)."""
        pt, dt, st = self.pt, self.scenario.controller.dt_s, self.states
        q = pt.battery.capacity_c
        soc, fuel, before, starts, on_steps = soc_start, 0.0, self.engine_before, 0, 0
        for t, demand in enumerate(demand_kw):
            state, pb, _, step_fuel = self.decide(t, soc, float(demand), before)
            starts += int(st.is_on(state) and not st.is_on(before))
            on_steps += int(st.is_on(state))
            fuel += step_fuel
            soc -= pt.battery.current_a(pb, soc) * dt / q
            before = state
        return {"fuel_g": fuel, "soc_final": soc, "engine_starts": starts, "engine_on_s": on_steps * dt}

    def forward(self, demand_kw: np.ndarray, soc_start: float) -> tuple[float, float]:
        """Apply the policy from ``soc_start`` over the demands: (fuel [g], final SOC)."""
        d = self.forward_detail(demand_kw, soc_start)
        return d["fuel_g"], d["soc_final"]


@dataclass(frozen=True)
class EngineStates:
    """The DP's engine states: off for 1 .. m_off steps (index 0 .. m_off - 1), on for 1 .. m_on steps (then
    m_off .. m_off + m_on - 1); the last age of each is "held long enough" (and stays so)."""

    m_off: int
    m_on: int

    @classmethod
    def of(cls, rule, dt_s: float) -> EngineStates:
        return cls(max(1, rule.min_off_steps(dt_s)), max(1, rule.min_on_steps(dt_s)))

    @property
    def count(self) -> int:
        return self.m_off + self.m_on

    def off(self, age: int) -> int:
        return min(age, self.m_off) - 1

    def on(self, age: int) -> int:
        return self.m_off + min(age, self.m_on) - 1

    def is_on(self, state: int) -> bool:
        return state >= self.m_off

    def moves(self, state: int) -> tuple[int, int, bool, bool]:
        """(the next off state if it stays off, the next on state if it stays on, may it start, may it stop)."""
        if self.is_on(state):
            age = state - self.m_off + 1
            return self.off(1), self.on(age + 1), False, age >= self.m_on
        age = state + 1
        return self.off(age + 1), self.on(1), age >= self.m_off, False


INFEASIBLE_G = 1e9

MAX_DP_VALUES = 250_000_000
"""The most cost-to-go values an engine-state DP may hold (2 GB of float64): states x (steps + 1) x SOC points."""


def check_engine_states(pt: Powertrain, dt_s: float, steps: int, soc_points: int) -> None:
    """Refuse, before anything is allocated, minimum on or off times that the DP of a run of ``steps`` steps cannot
    hold: longer than the run, or a state space above :data:`MAX_DP_VALUES`.

    Raises
    ------
    ConfigError
        Naming ``genset.start_stop.min_on_s`` or ``min_off_s`` and the limit.
    """
    rule = pt.engine
    for field, held, never in (
        ("min_on_s", rule.min_on_steps(dt_s), "stop"),
        ("min_off_s", rule.min_off_steps(dt_s), "start"),
    ):
        if held > steps:
            raise ConfigError(
                f"genset.start_stop.{field}: {held * dt_s:g} s is longer than the run "
                f"({steps * dt_s:g} s of the cycle): the engine could never {never} after it switches"
            )
    states = EngineStates.of(rule, dt_s).count
    values = states * (steps + 1) * soc_points
    if values > MAX_DP_VALUES:
        raise ConfigError(
            f"genset.start_stop.min_on_s, min_off_s: {rule.min_on_steps(dt_s)} + "
            f"{rule.min_off_steps(dt_s)} steps of minimum times make the DP's state space {states} x "
            f"{steps + 1} x {soc_points} = {values:.3g} values, above its limit of {MAX_DP_VALUES:.3g} "
            f"({MAX_DP_VALUES * 8 / 1e9:g} GB): shorten them or the cycle"
        )


def _row(
    pt: Powertrain,
    dt: float,
    soc: float,
    demand: float,
    engine: np.ndarray,
    fuel: np.ndarray,
    grid: np.ndarray,
    v_next: np.ndarray,
    p_min: float = 0.0,
    *,
    wear_price: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost of each engine power at one SOC: fuel + interpolated cost-to-go + the priced wear, the battery powers
    (a power below ``p_min`` only where the battery clips at its charge limit: :func:`engine_grid`) and the priced
    wear alone [g] (zeros without a price)."""
    b = pt.battery
    lo, hi = b.power_bounds_kw(soc, dt)
    pb_raw = demand - engine
    pb = np.minimum(np.maximum(pb_raw, lo), hi)
    current = np.asarray(b.current_a(pb, np.full(pb.shape, soc)), dtype=float)
    soc_next = soc - current * dt / b.capacity_c
    cost = fuel + np.interp(soc_next, grid, v_next)
    wear = np.zeros(pb.shape)
    if wear_price > 0:
        wear = wear_price * pt.battery_life.step_wear(current, dt, b.capacity_c / 3600.0)
        cost = cost + wear
    return np.where((pb_raw <= hi + 1e-12) & ((engine >= p_min) | (pb_raw < lo)), cost, INFEASIBLE_G), pb, wear


def wear_terms(pt: Powertrain, dt: float, price_g_per_life: float) -> tuple:
    """The compiled passes' wear terms at ``price_g_per_life`` (``BatteryLife.kernel_terms``; 0: none)."""
    return pt.battery_life.kernel_terms(float(price_g_per_life), dt, pt.battery.capacity_c / 3600.0)


def engine_grid(power_min_kw: float, power_max_kw: float, points: int) -> np.ndarray:
    """The DP's engine powers while on [kW]: ``points`` from the least power to the most, and below the least power
    as many at the same spacing down to 0 (ceil(points x least / most) of them). The plant's least power yields
    where the battery cannot take the surplus (``model.plant``), so a power below it is the DP's only where the
    battery's power clips at its charge limit: without them, a rule with a least power made the DP dearer than the
    plant (UDDS, least power = most: 4 % above the run it should bound)."""
    below = math.ceil(points * power_min_kw / power_max_kw - 1e-12) if power_max_kw > 0 else 0
    low = np.linspace(0.0, power_min_kw, below, endpoint=False)
    return np.concatenate([low, np.linspace(power_min_kw, power_max_kw, points)])


def engine_dp_backward(
    scenario: Scenario,
    pt: Powertrain,
    demand_kw: np.ndarray,
    grid: np.ndarray,
    engine_points: int,
    terminal: np.ndarray,
    target: float,
    end: DpTerminal | None = None,
    wear_price_g_per_life: float = 0.0,
) -> EngineDpPolicy:
    """The backward pass with the engine state (see module docstring), on the always-on DP's SOC grid; compiled
    (``control.dp.engine_dp_kernels``), equal to :func:`engine_dp_backward_numpy` (two states) and to
    :func:`engine_dp_backward_timed` (minimum times as timer states) to the last bit; with a wear price each
    step's priced wear in its cost."""
    from pareto_shev.control.dp import engine_dp_kernels as kernels  # numba: imported when a DP runs

    started = time.perf_counter()
    end = end or SocWindow()
    st = EngineStates.of(pt.engine, scenario.controller.dt_s)
    b, dt = pt.battery, scenario.controller.dt_s
    engine = engine_grid(pt.engine.power_min_kw, pt.genset.power_max_kw, engine_points)
    fuel = np.asarray(pt.genset.fuel_gps(engine), dtype=float) * dt
    lo, hi = (np.asarray(x, dtype=float) for x in b.power_bounds_kw_vec(grid, dt))
    v = np.asarray(b.ocv_v(grid), dtype=float) * np.ones(grid.size)
    r_dis = np.asarray(b.resistance_ohm(grid, np.ones(grid.size)), dtype=float) * np.ones(grid.size)
    r_chg = np.asarray(b.resistance_ohm(grid, -np.ones(grid.size)), dtype=float) * np.ones(grid.size)
    n = len(demand_kw)
    ctg = np.empty((st.count, n + 1, grid.size))
    ctg[:, n] = terminal
    step = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    common = (
        grid,
        step,
        np.asarray(demand_kw, dtype=float),
        engine,
        fuel,
        lo,
        hi,
        v,
        r_dis,
        r_chg,
        dt,
        b.capacity_c,
        float(pt.engine.start_fuel_g),
        float(pt.engine.power_min_kw),
    )
    wear = wear_terms(pt, dt, wear_price_g_per_life)
    price = float(wear_price_g_per_life)
    if st.count > 2:
        kernels.engine_backward_timed(*common, st.m_off, st.m_on, ctg, wear)
        before = st.on(st.m_on) if scenario.engine_on_initial else st.off(st.m_off)
        took = time.perf_counter() - started
        return EngineDpPolicy(scenario, ctg, grid, engine, target, took, pt, before, st, end, price)
    kernels.engine_backward(*common, ctg[OFF], ctg[ON], wear)
    before = ON if scenario.engine_on_initial else OFF
    took = time.perf_counter() - started
    return EngineDpPolicy(scenario, ctg, grid, engine, target, took, pt, before, end=end, wear_price_g_per_life=price)


def engine_dp_backward_numpy(
    scenario: Scenario,
    pt: Powertrain,
    demand_kw: np.ndarray,
    grid: np.ndarray,
    engine_points: int,
    terminal: np.ndarray,
    target: float,
    wear_price_g_per_life: float = 0.0,
) -> EngineDpPolicy:
    """:func:`engine_dp_backward` in numpy (the reference of the compiled pass): the timed pass with one off and
    one on state (no minimum times), which is the same arithmetic."""
    return engine_dp_backward_timed(
        scenario, pt, demand_kw, grid, engine_points, terminal, target, EngineStates(1, 1), wear_price_g_per_life
    )


def _stage_options(
    pt: Powertrain,
    st: EngineStates,
    grid: np.ndarray,
    engine: np.ndarray,
    fuel: np.ndarray,
    d: float,
    ctg_next: np.ndarray,
    dt: float,
    wear_price: float,
) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], np.ndarray]:
    """One stage of :func:`engine_dp_backward_timed` at demand ``d``: the cost of running the step into each on
    state (by age), of stopping into each off state, and where the battery alone can give the demand."""
    rule, b = pt.engine, pt.battery
    q = b.capacity_c
    lo, hi = b.power_bounds_kw_vec(grid, dt)
    lo, hi = lo[:, None], hi[:, None]
    soc_col = grid[:, None]
    pb_raw = d - engine[None, :]
    pb = np.minimum(np.maximum(pb_raw, lo), hi)
    current = b.current_a(pb, np.broadcast_to(soc_col, pb.shape))
    soc_next = soc_col - current * dt / q
    step_cost = fuel
    if wear_price > 0:
        step_cost = fuel + wear_price * pt.battery_life.step_wear(current, dt, q / 3600.0)
    feasible = (pb_raw <= hi + 1e-12) & ((engine[None, :] >= rule.power_min_kw) | (pb_raw < lo))
    on_to = {}
    for a in range(1, st.m_on + 1):
        cost = step_cost + np.interp(soc_next.ravel(), grid, ctg_next[st.on(a)]).reshape(soc_next.shape)
        on_to[a] = np.where(feasible, cost, INFEASIBLE_G).min(axis=1)
    pb0 = np.minimum(np.maximum(d, lo[:, 0]), hi[:, 0])
    current0 = b.current_a(pb0, grid)
    soc0 = grid - current0 * dt / q
    can_off = d <= hi[:, 0] + 1e-12
    wear0 = 0.0
    if wear_price > 0:
        wear0 = wear_price * pt.battery_life.step_wear(current0, dt, q / 3600.0)
    off_to = {
        a: np.where(can_off, np.interp(soc0, grid, ctg_next[st.off(a)]) + wear0, INFEASIBLE_G)
        for a in range(1, st.m_off + 1)
    }
    return on_to, off_to, can_off


def engine_dp_backward_timed(
    scenario: Scenario,
    pt: Powertrain,
    demand_kw: np.ndarray,
    grid: np.ndarray,
    engine_points: int,
    terminal: np.ndarray,
    target: float,
    states: EngineStates | None = None,
    wear_price_g_per_life: float = 0.0,
) -> EngineDpPolicy:
    """The backward pass with minimum on and off times as timer states (:class:`EngineStates`), in numpy (the
    reference of the compiled pass, :func:`engine_dp_backward`).

    A stopped engine younger than its minimum off time starts only where the battery alone cannot supply the
    step (a forced start, as the plant makes it); a running one younger than its minimum on time cannot stop.
    """
    rule, dt = pt.engine, scenario.controller.dt_s
    st = states or EngineStates.of(rule, dt)
    started = time.perf_counter()
    engine = engine_grid(rule.power_min_kw, pt.genset.power_max_kw, engine_points)
    fuel = np.asarray(pt.genset.fuel_gps(engine), dtype=float)[None, :] * dt
    n = len(demand_kw)
    ctg = np.empty((st.count, n + 1, grid.size))
    ctg[:, n] = terminal
    for k in range(n - 1, -1, -1):
        on_to, off_to, can_off = _stage_options(
            pt, st, grid, engine, fuel, float(demand_kw[k]), ctg[:, k + 1], dt, wear_price_g_per_life
        )
        for state in range(st.count):
            off_next, on_next, may_start, may_stop = st.moves(state)
            if st.is_on(state):
                age = state - st.m_off + 1
                value = on_to[min(age + 1, st.m_on)]
                if may_stop:
                    value = np.minimum(value, off_to[1])
            else:
                age = state + 1
                stay = off_to[min(age + 1, st.m_off)]
                start = on_to[1] + rule.start_fuel_g
                value = np.minimum(stay, start) if may_start else np.where(can_off, stay, start)  # forced
            ctg[state, k] = np.minimum(value, INFEASIBLE_G)
    before = st.on(st.m_on) if scenario.engine_on_initial else st.off(st.m_off)
    took = time.perf_counter() - started
    return EngineDpPolicy(
        scenario, ctg, grid, engine, target, took, pt, before, st, wear_price_g_per_life=wear_price_g_per_life
    )
