"""Dynamic programming over SOC for a known sequence of electric demands: the fuel-optimal split.

The backward pass over a SOC grid (linear interpolation of the cost-to-go) and an engine power grid
minimises total fuel sum fuel(P_e) dt on the powertrain's exact battery and genset (exact current at
each grid SOC, with OCV(SOC) and R(SOC) where the battery has them, current and SOC limits, friction
for any braking surplus), with an end condition (``control.dp.dp_terminal``): a terminal SOC window
|SOC(T) - target| <= tolerance enforced by a steep penalty outside it, or (the engine-state DP's own) the
final charge valued at a price. :class:`DpPolicy` then gives the optimal battery command at any (t, SOC),
re-evaluated at the actual SOC. Driving a speed trace with it is ``baselines.dp.solve_dp``; the value of
stored energy is ``simulation.energy_value``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.dp.dp_terminal import PENALTY_G_PER_SOC as PENALTY_G_PER_SOC  # re-exported
from pareto_shev.control.dp.dp_terminal import DpTerminal, PricedSoc, SocWindow
from pareto_shev.control.dp.engine_dp import EngineDpPolicy, engine_dp_backward, wear_terms
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery import BatteryModel
from pareto_shev.model.components.engine_rules import EngineRule
from pareto_shev.model.components.genset_response import RampResponse
from pareto_shev.model.powertrain import Powertrain
from pareto_shev.model.scenario_powertrain import Case, resolve_case

INFEASIBLE_G = 1e9
"""Cost of a state with no feasible control (finite, so that interpolation between grid points stays defined)."""


@dataclass(frozen=True, kw_only=True)
class DpSettings:
    """Grid and terminal condition of the DP.

    Attributes
    ----------
    soc_points : SOC grid points between soc_min and soc_max.
    engine_points : engine power grid points between 0 and P_e,max.
    soc_final : target final SOC (None: the initial SOC).
    soc_final_tolerance : half width of the terminal window (of :class:`SocWindow`, the always-on DP's own).
    terminal : the end condition (``control.dp.dp_terminal``); None: each DP's own, a window of
        ``soc_final_tolerance`` for the always-on DP, :class:`PricedSoc` for the engine-state DP.
    wear_price_g_per_life : a price of the battery's wear (the powertrain's ``battery_life`` law) in grams per
        unit of the pack's life: the always-on DP then minimises fuel + the priced wear, and its "fuel" figures
        are that sum (``simulation.wear_bound``); 0: fuel alone.
    """

    soc_points: int = 1201
    engine_points: int = 61
    soc_final: float | None = None
    soc_final_tolerance: float = 0.002
    terminal: DpTerminal | None = None
    wear_price_g_per_life: float = 0.0

    def __post_init__(self) -> None:
        for name in ("soc_points", "engine_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ConfigError(f"dp.{name}: must be an integer >= 2, got {v!r}")
        if not self.soc_final_tolerance > 0:
            raise ConfigError(f"dp.soc_final_tolerance: must be > 0, got {self.soc_final_tolerance!r}")
        if not (math.isfinite(self.wear_price_g_per_life) and self.wear_price_g_per_life >= 0):
            raise ConfigError(
                f"dp.wear_price_g_per_life: must be a finite number >= 0, got {self.wear_price_g_per_life!r}"
            )


@dataclass(frozen=True)
class _Bounds:
    """The battery's power interval at every SOC of a grid, as its few distinct rows (the interval is
    the same everywhere but within about 1e-3 of the SOC box), so that a stage evaluates the exact
    current once per distinct interval instead of once per grid point."""

    lo: np.ndarray  # (k,) distinct lower bounds [kW]
    hi: np.ndarray  # (k,)
    row: np.ndarray  # (n,) index of each grid point's interval
    soc: np.ndarray  # (k,) the SOC at which each row's current is evaluated

    @classmethod
    def of(cls, battery: BatteryModel, soc: np.ndarray, dt_s: float) -> _Bounds:
        return cls(*battery.dp_rows(soc, dt_s))


def _stage(
    pt: Powertrain,
    dt: float,
    soc: np.ndarray,
    demand: float,
    engine: np.ndarray,
    soc_grid,
    v_next,
    bounds: _Bounds | None = None,
):
    """Cost of every (soc, engine power) pair at one step: fuel + interpolated cost-to-go."""
    battery = pt.battery
    b = bounds or _Bounds.of(battery, soc, dt)
    pb_raw = demand - engine[None, :]
    pb_k = np.minimum(np.maximum(pb_raw, b.lo[:, None]), b.hi[:, None])  # a surplus goes to friction
    feasible = (pb_raw <= b.hi[:, None] + 1e-12)[b.row]
    pb = pb_k[b.row]
    current = battery.current_a(pb_k, b.soc[:, None])[b.row]
    soc_next = soc[:, None] - current * dt / battery.capacity_c
    fuel = pt.genset.fuel_gps(engine[None, :]) * dt
    cost = fuel + np.interp(soc_next.ravel(), soc_grid, v_next).reshape(soc_next.shape)
    return np.where(feasible, cost, INFEASIBLE_G), pb


def _backward_stage(
    soc: np.ndarray,
    demand: float,
    engine: np.ndarray,
    fuel: np.ndarray,
    v_next: np.ndarray,
    b: _Bounds,
    battery: BatteryModel,
    dt: float,
    capacity: float,
) -> np.ndarray:
    """:func:`_stage`'s cost alone, with every per-interval quantity computed before the gather.

    The same operations on the same numbers as :func:`_stage` (so the same cost to the last bit), without
    the battery powers the backward pass does not need.
    """
    pb_raw = demand - engine[None, :]
    pb_k = np.minimum(np.maximum(pb_raw, b.lo[:, None]), b.hi[:, None])
    delta_k = battery.current_a(pb_k, b.soc[:, None]) * dt / capacity
    soc_next = soc[:, None] - delta_k[b.row]
    cost = fuel + np.interp(soc_next.ravel(), soc, v_next).reshape(soc_next.shape)
    feasible_k = pb_raw <= b.hi[:, None] + 1e-12
    if not feasible_k.all():
        cost = np.where(feasible_k[b.row], cost, INFEASIBLE_G)
    return cost


def battery_rows(battery: BatteryModel, grid: np.ndarray, b: _Bounds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-circuit voltage, discharge and charge resistance of each row of ``b`` (for the compiled stage)."""
    soc = b.soc
    v = np.asarray(battery.ocv_v(soc), dtype=float) * np.ones(b.lo.size)
    r_dis = np.asarray(battery.resistance_ohm(soc, np.ones(b.lo.size)), dtype=float) * np.ones(b.lo.size)
    r_chg = np.asarray(battery.resistance_ohm(soc, -np.ones(b.lo.size)), dtype=float) * np.ones(b.lo.size)
    return v, r_dis, r_chg


def battery_tables(battery: BatteryModel) -> tuple[np.ndarray, ...]:
    """The battery's V_oc, R_discharge, R_charge against SOC as (x, y) arrays (one point when constant)."""
    return battery.dp_tables()


@dataclass
class DpPolicy:
    """The cost-to-go of one backward pass and the optimal battery command it implies."""

    scenario: Scenario
    cost_to_go: np.ndarray  # (T + 1, soc_points) [g]
    soc_grid: np.ndarray
    engine_grid: np.ndarray
    target_soc: float
    solve_time_s: float
    pt: Powertrain
    end: DpTerminal = SocWindow()
    """The end condition the cost-to-go holds."""
    wear_price_g_per_life: float = 0.0
    """The wear price the cost-to-go holds (``DpSettings.wear_price_g_per_life``)."""

    def wear_terms(self) -> tuple:
        """The compiled passes' wear numbers (the price 0: none)."""
        return wear_terms(self.pt, self.scenario.controller.dt_s, self.wear_price_g_per_life)

    def following(self, demand_kw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The engine power that meets each step's demand with the battery at rest, and its fuel rate [kW, g/s]."""
        power = np.clip(np.asarray(demand_kw, dtype=float), 0.0, self.pt.genset.power_max_kw)
        return power, np.asarray(self.pt.genset.fuel_gps(power), dtype=float)

    def fuel_to_go_g(self, t: int, soc: float | np.ndarray) -> float | np.ndarray:
        """Optimal fuel from (t, SOC) to the end, with the end condition's cost [g]."""
        return np.interp(soc, self.soc_grid, self.cost_to_go[t])

    def end_price(self, end_soc: float, fuel_bound_g: float) -> float:
        """The price that brings a forward pass ending at ``end_soc`` to the target (``DpTerminal.end_price``)."""
        return self.end.end_price(self, end_soc, fuel_bound_g)

    def split_kw(self, t: int, soc: float, demand_kw: float) -> tuple[float, float]:
        """The optimal (battery power, engine power) at step t and this SOC for electric demand ``demand_kw``."""
        pt = self.pt
        most = pt.genset.power_max_kw + pt.battery.power_at_current_kw(pt.battery.current_max_a, soc)
        cost, pb = _stage(
            pt,
            self.scenario.controller.dt_s,
            np.array([soc]),
            min(demand_kw, most),
            self.engine_grid,
            self.soc_grid,
            self.cost_to_go[t + 1],
        )
        k = int(np.argmin(cost[0]))
        if cost[0, k] >= INFEASIBLE_G / 10:
            raise ConfigError(
                f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal window cannot be met"
            )
        return float(pb[0, k]), float(self.engine_grid[k])

    def battery_command_kw(self, t: int, soc: float, demand_kw: float) -> float:
        """The optimal battery power at step t and this SOC for electric demand ``demand_kw``."""
        return self.split_kw(t, soc, demand_kw)[0]

    def command(self, t: int, soc: float, demand_kw: float, was_on: bool) -> tuple[float, bool]:
        """(battery power [kW], engine on) at step t: the engine always on."""
        return self.battery_command_kw(t, soc, demand_kw), True

    def forward(self, demand_kw: np.ndarray, soc_start: float) -> tuple[float, float]:
        """Apply the policy from ``soc_start`` over the demands: (fuel [g], final SOC) (compiled; see
        :meth:`forward_numpy`, its reference)."""
        from pareto_shev.control.dp import soc_dp_kernels as kernels  # numba: imported when a DP runs

        pt = self.pt
        b = pt.battery
        step = float(self.soc_grid[1] - self.soc_grid[0]) if self.soc_grid.size > 1 else 1.0
        fuel, soc, failed = kernels.forward(
            self.cost_to_go,
            self.soc_grid,
            step,
            self.engine_grid,
            np.asarray(pt.genset.fuel_gps(self.engine_grid)),
            np.asarray(demand_kw, dtype=float),
            float(soc_start),
            self.scenario.controller.dt_s,
            b.capacity_c,
            battery_tables(b),
            (b.current_min_a, b.current_max_a, b.soc_min, b.soc_max),
            pt.genset.power_max_kw,
            self.wear_terms(),
            *self.following(demand_kw),
        )
        if failed >= 0:
            self.split_kw(int(failed), soc, float(demand_kw[failed]))  # raises, naming the step and the SOC
        return float(fuel), float(soc)

    def forward_numpy(self, demand_kw: np.ndarray, soc_start: float) -> tuple[float, float]:
        """Apply the policy from ``soc_start`` over the demands: (fuel [g], final SOC).

        The same split the plant's power manager would apply (engine from the grid, battery the rest
        within its limits, friction any surplus), re-evaluated at the actual SOC every step, with the
        exact battery current; the cost-to-go's interpolation error near the edge of the reachable set
        (where the backward pass's value is unreliable) does not enter the result.
        """
        pt = self.pt
        dt, q = self.scenario.controller.dt_s, pt.battery.capacity_c
        soc, fuel = soc_start, 0.0
        for t, demand in enumerate(demand_kw):
            pb, pe = self.split_kw(t, soc, float(demand))
            fuel += float(pt.genset.fuel_gps(pe)) * dt
            soc -= pt.battery.current_a(pb, soc) * dt / q
        return fuel, soc


@dataclass
class RampDpPolicy(DpPolicy):
    """The cost-to-go of the DP of a genset that takes time to answer: (T + 1, engine powers, SOC points), the
    second index the engine power delivered over the step before (grid index 0: nothing, as before the first step).

    Its run and its values start with nothing delivered (:meth:`forward`, :meth:`fuel_to_go_g`)."""

    reach: np.ndarray = None  # type: ignore[assignment]
    """For each delivered grid power, the highest grid power the next step may use."""
    _delivered: int = 0
    """The grid power the last :meth:`split_kw` chose (a drive's state: 0 at t = 0)."""

    def fuel_to_go_g(self, t: int, soc: float | np.ndarray) -> float | np.ndarray:
        """Optimal fuel from (t, SOC) to the end with nothing delivered over the step before t [g]."""
        return np.interp(soc, self.soc_grid, self.cost_to_go[t, 0])

    def split_kw(self, t: int, soc: float, demand_kw: float) -> tuple[float, float]:
        """The optimal (battery power, engine power) at step t and this SOC, the engine's powers those its ramp
        reaches from the power this policy chose at step t - 1 (nothing at t = 0): call it step by step."""
        pt, dt = self.pt, self.scenario.controller.dt_s
        state = 0 if t == 0 else self._delivered
        top = int(self.reach[state])
        most = float(self.engine_grid[top]) + pt.battery.power_at_current_kw(pt.battery.current_max_a, soc)
        demand = min(demand_kw, most)
        options = [  # each engine power with its own cost-to-go: the next state is the power used
            _stage(
                pt, dt, np.array([soc]), demand, self.engine_grid[j : j + 1], self.soc_grid, self.cost_to_go[t + 1, j]
            )
            for j in range(top + 1)
        ]
        cost = np.array([c[0, 0] for c, _ in options])
        k = int(np.argmin(cost))
        if cost[k] >= INFEASIBLE_G / 10:
            raise ConfigError(
                f"dp: no feasible split at t = {t} (SOC {soc:.4f}): the trace or the terminal window cannot be met"
            )
        self._delivered = k
        return float(options[k][1][0, 0]), float(self.engine_grid[k])

    def forward(self, demand_kw: np.ndarray, soc_start: float) -> tuple[float, float]:
        """Apply the policy from ``soc_start`` with nothing delivered before: (fuel [g], final SOC)."""
        from pareto_shev.control.dp import soc_dp_kernels as kernels  # numba: imported when a DP runs

        pt = self.pt
        b = pt.battery
        fuel, soc, failed = kernels.ramp_forward(
            self.cost_to_go,
            self.soc_grid,
            float(self.soc_grid[1] - self.soc_grid[0]),
            self.engine_grid,
            np.asarray(pt.genset.fuel_gps(self.engine_grid)),
            np.asarray(demand_kw, dtype=float),
            float(soc_start),
            self.scenario.controller.dt_s,
            b.capacity_c,
            battery_tables(b),
            (b.current_min_a, b.current_max_a, b.soc_min, b.soc_max),
            self.reach,
        )
        if failed >= 0:
            raise ConfigError(
                f"dp: no feasible split at t = {failed} (SOC {soc:.4f}): the trace or the terminal window cannot be met"
            )
        return float(fuel), float(soc)


def dp_backward(
    subject: Scenario | Case, demand_kw: np.ndarray, settings: DpSettings | None = None
) -> DpPolicy | EngineDpPolicy:
    """The backward pass for the electric demands of steps 0..T-1 (see module docstring), on the case's powertrain
    (a scenario is resolved here)."""
    settings = settings or DpSettings()
    started = time.perf_counter()
    case = resolve_case(subject)
    scenario, pt = case.scenario, case.powertrain
    b = pt.battery
    target = scenario.soc_initial if settings.soc_final is None else settings.soc_final
    if not b.soc_min <= target <= b.soc_max:
        raise ConfigError(f"dp.soc_final: must lie within the SOC limits, got {target!r}")
    grid = np.linspace(b.soc_min, b.soc_max, settings.soc_points)
    return pt.engine.choose(_Backward(scenario, pt, demand_kw, grid, settings, target, started))


@dataclass(frozen=True)
class _Backward:
    """The backward pass for each way the engine may behave (``engine_rules.RuleCases``)."""

    scenario: Scenario
    pt: Powertrain
    demand_kw: np.ndarray
    grid: np.ndarray
    settings: DpSettings
    target: float
    started: float

    def may_stop(self, rule: EngineRule) -> EngineDpPolicy:
        """The engine's state is a DP state too (``control.dp.engine_dp``), the end priced (and the wear, with a
        price)."""
        pt, grid, target = self.pt, self.grid, self.target
        end = self.settings.terminal or PricedSoc()
        return engine_dp_backward(
            self.scenario,
            pt,
            self.demand_kw,
            grid,
            self.settings.engine_points,
            end.cost_g(grid, target, pt),
            target,
            end,
            self.settings.wear_price_g_per_life,
        )

    def always_on(self) -> DpPolicy:
        """The SOC is the state (and, for a genset that takes time to answer, the power it delivered last); the
        end held in a window."""
        return self.pt.genset_response.choose(self)

    def ramped(self, response: RampResponse) -> RampDpPolicy:
        """The engine power delivered over the last step a state too: each step's powers those its ramp reaches
        (``RampResponse.grid_reach``: rounded up to the grid, so the DP is never tighter than the plant)."""
        scenario, pt, demand_kw, grid = self.scenario, self.pt, self.demand_kw, self.grid
        settings, b, dt = self.settings, self.pt.battery, self.scenario.controller.dt_s
        if settings.wear_price_g_per_life > 0:
            raise ConfigError(
                "dp.wear_price_g_per_life: the DP of a genset with a [genset.response] has no wear term (instant "
                "gensets only)"
            )
        engine = np.linspace(0.0, pt.genset.power_max_kw, settings.engine_points)
        reach = response.grid_reach(engine, dt, pt.genset.power_max_kw)
        end = settings.terminal or SocWindow(settings.soc_final_tolerance)
        n = len(demand_kw)
        ctg = np.empty((n + 1, engine.size, grid.size))
        ctg[n] = end.cost_g(grid, self.target, pt)[None, :]
        bounds = _Bounds.of(b, grid, dt)
        from pareto_shev.control.dp import soc_dp_kernels as kernels  # numba: imported when a DP runs

        kernels.ramp_backward_pass(
            grid,
            float(grid[1] - grid[0]),
            np.asarray(demand_kw, dtype=float),
            engine,
            pt.genset.fuel_gps(engine) * dt,
            bounds.lo,
            bounds.hi,
            *battery_rows(b, grid, bounds),
            bounds.row,
            dt,
            b.capacity_c,
            ctg,
            reach,
            wear_terms(pt, dt, 0.0),
        )
        policy = RampDpPolicy(scenario, ctg, grid, engine, self.target, 0.0, pt, end, reach=reach)
        policy.solve_time_s = time.perf_counter() - self.started
        return policy

    def instant(self) -> DpPolicy:
        """The SOC alone is the state."""
        scenario, pt, demand_kw, grid = self.scenario, self.pt, self.demand_kw, self.grid
        settings, target, started, b = self.settings, self.target, self.started, self.pt.battery
        engine = np.linspace(0.0, pt.genset.power_max_kw, settings.engine_points)
        n = len(demand_kw)
        end = settings.terminal or SocWindow(settings.soc_final_tolerance)
        terminal = end.cost_g(grid, target, pt)
        ctg = np.empty((n + 1, grid.size))
        ctg[n] = terminal
        bounds = _Bounds.of(b, grid, scenario.controller.dt_s)
        fuel = pt.genset.fuel_gps(engine[None, :]) * scenario.controller.dt_s
        dt, capacity = scenario.controller.dt_s, b.capacity_c
        from pareto_shev.control.dp import soc_dp_kernels as kernels  # numba: imported when a DP runs

        rows = battery_rows(b, grid, bounds)
        step = float(grid[1] - grid[0])
        policy = DpPolicy(scenario, ctg, grid, engine, target, 0.0, pt, end, settings.wear_price_g_per_life)
        follow = policy.following(demand_kw)
        kernels.backward_pass(
            grid,
            step,
            np.asarray(demand_kw, dtype=float),
            engine,
            fuel[0],
            bounds.lo,
            bounds.hi,
            *rows,
            bounds.row,
            dt,
            capacity,
            ctg,
            policy.wear_terms(),
            follow[0],
            follow[1] * dt,
        )
        policy.solve_time_s = time.perf_counter() - started
        return policy
