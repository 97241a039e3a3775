"""The value of stored energy, from the optimum itself: the consistent energy KPI ``fuel_equivalent_g``.

A run that ends with less charge than it started with has used energy that fuel must replace. How
much fuel depends on how the energy is managed and on the speed driven, so the value comes from the
fuel-optimal energy management (dynamic programming, ``control.dp.soc_dp``) on the run's own speed trace:
F(s0 -> sT) is the least fuel that drives the trace from SOC s0 to SOC sT. With a constant-OCV battery
the plant does not depend on the SOC level away from the SOC box, so F depends on d = s0 - sT only, and
one backward pass (to mid - d/2, with mid the middle of the SOC box, as far from its limits as possible)
gives both numbers needed; with OCV(SOC) it depends on the level, and the charge-sustaining reference is
held at the run's SOC(0) (s = SOC(0) below; two backward passes). The battery declares which
(``battery.charge_valuation``, ``model.components.charge_valuation``):

    dp_fuel_g                    = F(SOC(0) -> SOC(T))   the optimum at the run's own final SOC
    dp_fuel_charge_sustaining_g  = F(s -> s)             the optimum that draws no net charge
    fuel_equivalent_g            = fuel_g + dp_fuel_charge_sustaining_g - dp_fuel_g
    dp_gap_pct                   = 100 (fuel_g - dp_fuel_g) / dp_fuel_g

So the charge a run drew is valued at what the optimum pays for it on the same trace (the integral of
the DP co-state, not a constant: F is convex, the first kilojoules drawn replace the least efficient
engine use), and ``fuel_equivalent_g`` = the charge-sustaining optimum on the run's trace + the fuel
the run lost by its energy management. It is the same for every optimal run whatever SOC it ends at
(a test holds DP runs ending anywhere in the SOC window within 0.5 % of each other, on both shipped
powertrains). The SAE J1711-style
``fuel_corrected_g`` (a constant alpha at open-circuit voltage) is kept beside it as the simple figure.

The energy objective set's controller needs a price of charge before it runs: the co-state of the
charge-sustaining optimum on the cycle made drivable (:func:`cycle_energy_price_g_per_soc`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pareto_shev.cache import MemoryCache
from pareto_shev.config.scenario import Scenario
from pareto_shev.control.dp.dp_terminal import DpTerminal
from pareto_shev.control.dp.engine_dp import EngineDpPolicy
from pareto_shev.control.dp.soc_dp import DpPolicy, DpSettings, dp_backward
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.control.preview import preview_of
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import Case, content_parts, resolve_case
from pareto_shev.model.speed_trace import SpeedTrace, check_drivable, drivable_trace
from pareto_shev.simulation.inputs import prepare_cycle

KPI_DP = DpSettings(soc_points=1501, engine_points=41, soc_final_tolerance=0.002)
"""The DP grid of the energy KPI for an affine genset: SOC step 3.3e-4 over the paper's SOC box, engine step
0.29 kW, terminal window +-2e-3: within 0.05 % of a 2001 x 61 DP on whole UDDS, US06 and WLTC 3b runs of both
objective sets, in each of fuel_equivalent_g, dp_fuel_g and dp_fuel_charge_sustaining_g (a slow test)."""
KPI_DP_CURVED = DpSettings(soc_points=501, engine_points=61, soc_final_tolerance=0.002)
"""The KPI's grid for a convex genset, where the engine grid matters (the DP can only mix neighbouring grid
powers): on ddp_shev within 0.05 % of 2001 x 61 on the same kinds of run; its SOC window (0.4 wide) moves more
per step than the paper's, so half the SOC points do."""


def kpi_settings(subject: Scenario | Case) -> DpSettings:
    """The KPI's DP grid: the one the genset's fuel model declares (``FuelModel.dp_grid_points``: ``KPI_DP``'s
    for the paper's affine map, ``KPI_DP_CURVED``'s for a convex curve), with a +-0.002 terminal window for the
    always-on DP; the engine-state DP values the final charge at a price instead (its own end condition,
    ``control.dp.dp_terminal.PricedSoc``)."""
    soc_points, engine_points = resolve_case(subject).powertrain.genset.convex_fuel().dp_grid_points
    return DpSettings(soc_points=soc_points, engine_points=engine_points, soc_final_tolerance=0.002)


@dataclass(frozen=True)
class EnergyKpi:
    """The DP figures of one run on its own speed trace (see module docstring)."""

    fuel_g: float
    dp_fuel_g: float
    dp_fuel_charge_sustaining_g: float

    @property
    def fuel_equivalent_g(self) -> float:
        return self.fuel_g + self.dp_fuel_charge_sustaining_g - self.dp_fuel_g

    @property
    def dp_gap_pct(self) -> float:
        """100 (fuel - dp_fuel) / dp_fuel; 0 where neither burns fuel, NaN where only the run does (no ratio to
        0 g: :attr:`message` says so)."""
        if self.dp_fuel_g > 0:
            return 100.0 * (self.fuel_g - self.dp_fuel_g) / self.dp_fuel_g
        return 0.0 if self.fuel_g <= 0 else math.nan

    @property
    def message(self) -> str:
        """'' when every figure is defined, else what is not and why."""
        if math.isnan(self.dp_gap_pct):
            return (
                f"dp_gap_pct undefined: the DP optimum burns no fuel on this trace and the run burnt "
                f"{self.fuel_g:.4g} g (dp_fuel_g is 0: compare in grams)"
            )
        return ""

    def as_dict(self) -> dict[str, float]:
        return {
            "fuel_equivalent_g": self.fuel_equivalent_g,
            "dp_fuel_g": self.dp_fuel_g,
            "dp_fuel_charge_sustaining_g": self.dp_fuel_charge_sustaining_g,
            "dp_gap_pct": self.dp_gap_pct,
            "energy_kpi_message": self.message,
        }


NAN_KPI = {
    "fuel_equivalent_g": math.nan,
    "dp_fuel_g": math.nan,
    "dp_fuel_charge_sustaining_g": math.nan,
    "dp_gap_pct": math.nan,
}


def energy_kpi(subject: Scenario | Case, trajectory: pd.DataFrame, settings: DpSettings | None = None) -> EnergyKpi:
    """The energy KPI of a run from its trajectory (speeds, grade, SOC and fuel columns); ``settings`` default
    :func:`kpi_settings`."""
    case = resolve_case(subject)
    settings = settings or kpi_settings(case)
    dt = case.scenario.controller.dt_s
    speeds = trajectory["speed_mps"].to_numpy(float)
    grade = trajectory["grade"].to_numpy(float) if "grade" in trajectory else np.zeros(len(speeds))
    trace = SpeedTrace("run", dt, speeds, np.nan_to_num(grade), None)  # type: ignore[arg-type]
    soc0, soc_t = float(trajectory["soc"].iloc[0]), float(trajectory["soc"].iloc[-1])
    fuel = float(np.sum(trajectory["fuel_rate_gps"].to_numpy()[:-1]) * dt)
    if "start_fuel_g" in trajectory:  # the engine's starts (older stored trajectories have none)
        fuel += float(np.nansum(trajectory["start_fuel_g"].to_numpy(float)[:-1]))
    demand = check_drivable(case, trace)
    pt = case.powertrain
    fuel_bound = len(demand) * dt * float(pt.genset.fuel_gps(pt.genset.power_max_kw))

    def solve(soc_final: float) -> _Optimum:
        aimed = dataclasses.replace(settings, soc_final=soc_final)

        def resolve(end: DpTerminal) -> DpPolicy | EngineDpPolicy:
            return dp_backward(case, demand, dataclasses.replace(aimed, terminal=end))

        return _Optimum(dp_backward(case, demand, aimed), demand, fuel_bound, resolve)

    dp_fuel, dp_fuel_cs = pt.battery.charge_valuation.optimum_fuel_g(solve, soc0, soc_t)
    # the least fuel that drives a trace is never negative: a value below 0 is the linear correction to the target
    # carried past the point where the optimum burns nothing
    return EnergyKpi(fuel, max(dp_fuel, 0.0), max(dp_fuel_cs, 0.0))


@dataclass
class _Optimum:
    """A DP policy on one run's demands, as ``model.components.charge_valuation.ChargeOptimum``: each forward pass
    lands near the target (``DpTerminal.land``, which may solve again with the end priced anew) and its end is
    valued with the policy that made it."""

    policy: DpPolicy | EngineDpPolicy
    demand: np.ndarray
    fuel_bound_g: float
    resolve: Callable[[DpTerminal], DpPolicy | EngineDpPolicy]
    landed: dict[float, DpPolicy | EngineDpPolicy] = dataclasses.field(default_factory=dict)

    def forward(self, soc_start: float) -> tuple[float, float]:
        policy, fuel, end = self.policy.end.land(self.policy, self.resolve, lambda p: p.forward(self.demand, soc_start))
        self.landed[end] = policy
        return fuel, end

    def end_price(self, end_soc: float) -> float:
        return self.landed.get(end_soc, self.policy).end_price(end_soc, self.fuel_bound_g)


@dataclass(frozen=True)
class CycleEnergy:
    """The fuel-optimal energy management on a cycle made drivable (the reference of every front).

    Attributes
    ----------
    fuel_charge_sustaining_g : DP-optimal fuel on the drivable cycle, no net charge drawn [g].
    price_g_per_soc : its co-state, the value of one unit of SOC [g].
    trace : what it was computed on.
    fuel_always_on_g : the same with the engine always on (for an engine that can stop: what start-stop is worth is
        the difference; else equal to ``fuel_charge_sustaining_g``) [g].
    lag_max_mps : how far the drivable cycle falls below the cycle's speed at worst: 0 where the powertrain at full
        power (genset and battery within its current limit) follows the cycle [m/s].
    lag_steps : the samples at which it is more than ``LAG_TOLERANCE_MPS`` below.
    samples : the cycle's samples.
    """

    fuel_charge_sustaining_g: float
    price_g_per_soc: float
    trace: str
    fuel_always_on_g: float = math.nan
    lag_max_mps: float = 0.0
    lag_steps: int = 0
    samples: int = 0

    def to_dict(self) -> dict[str, float | str]:
        return dataclasses.asdict(self)


LAG_TOLERANCE_MPS = 0.01
"""A drivable cycle this far below the cycle's speed counts as not following it [m/s]."""


def trace_lag(trace: SpeedTrace, cycle: Cycle) -> tuple[float, int]:
    """The largest shortfall of ``trace``'s speed below ``cycle``'s [m/s], and the samples short by more than
    :data:`LAG_TOLERANCE_MPS`."""
    short = np.asarray(cycle.speed_mps, dtype=float) - np.asarray(trace.speed_mps, dtype=float)
    return max(float(np.max(short)), 0.0), int(np.sum(short > LAG_TOLERANCE_MPS))


CYCLE_ENERGIES: MemoryCache[CycleEnergy] = MemoryCache("cycle-energy", size=32)


def cycle_energy(subject: Scenario | Case, cycle: Cycle | None = None) -> CycleEnergy:
    """DP on the scenario's cycle made drivable, charge-sustaining: its fuel and its co-state.

    The co-state is -dF/d(s0 - sT) at s0 = sT, by a central difference of the DP optimum driven from
    mid -+ 0.02 to mid (mid the middle of the SOC box; SOC_r for a battery whose OCV depends on the SOC);
    where the cycle is too short to move the charge that much, the J1711 value alpha Q_b V_oc. Cached per
    process, keyed by the scenario's content and the cycle's samples (``pareto_shev.cache``).
    """
    case = resolve_case(subject)
    cyc = prepare_cycle(case, cycle)
    key = CYCLE_ENERGIES.key(content_parts(case, exclude=("weights", "soc_initial", "cycle")), cyc)
    return CYCLE_ENERGIES.get_or_build(key, lambda: _cycle_energy(case, cyc))


def _cycle_energy(case: Case, cyc: Cycle) -> CycleEnergy:
    pt = case.powertrain
    own = _cycle_energy_of(case, cyc, case)
    always_on = dataclasses.replace(pt, engine=pt.engine.without_stops())
    on = own if always_on == pt else _cycle_energy_of(case, cyc, Case(case.scenario, always_on))
    return dataclasses.replace(own, fuel_always_on_g=on.fuel_charge_sustaining_g)


def _cycle_energy_of(case: Case, cyc: Cycle, dp_case: Case) -> CycleEnergy:
    """The charge-sustaining DP and its co-state on the cycle made drivable by ``case``'s powertrain, the DP on
    ``dp_case``'s (the same, or its always-on variant)."""
    scenario, pt = case.scenario, dp_case.powertrain
    trace = drivable_trace(case, cyc)
    mid = pt.battery.charge_valuation.cycle_soc(scenario.controller.soc_ref)
    demand = check_drivable(case, trace)
    step = 0.02
    policy = dp_backward(dp_case, demand, dataclasses.replace(kpi_settings(case), soc_final=mid))
    fuel_cs, end_cs = policy.forward(demand, mid)
    price = float("nan")
    try:
        (f_lo, e_lo), (f_hi, e_hi) = policy.forward(demand, mid - step), policy.forward(demand, mid + step)
        drawn = (mid + step - e_hi) - (mid - step - e_lo)
        if drawn > 0.01:
            price = float((f_lo - f_hi) / drawn)
    except ConfigError:
        pass
    if not price > 0:  # the cycle is too short to move the charge by +-0.02: the J1711 value
        price = pt.j1711_price_g_per_soc(mid)
    lag_max, lag_steps = trace_lag(trace, cyc)
    return CycleEnergy(
        fuel_cs + price * (mid - end_cs),
        price,
        trace.name,
        lag_max_mps=lag_max,
        lag_steps=lag_steps,
        samples=int(np.size(cyc.speed_mps)),
    )


def cycle_energy_price_g_per_soc(subject: Scenario | Case, cycle: Cycle | None = None) -> float:
    """The co-state of the charge-sustaining optimum on the cycle made drivable [g per unit SOC]."""
    return cycle_energy(subject, cycle).price_g_per_soc


def with_energy_price(scenario: Scenario, cycle: Cycle | None = None) -> Scenario:
    """``scenario`` with its energy objective set's price of charge calibrated, when it needs one.

    The objective set decides (``control.objective_sets``): the paper set needs nothing, the energy set a price
    when ``controller.energy.energy_price_g_per_soc`` is 0, and its ``price_feedback_per_soc`` None becomes the
    engine rule's (1 always on, 0 where the engine may stop).
    """
    return priced_case(scenario, cycle).scenario


def priced_case(subject: Scenario | Case, cycle: Cycle | None = None) -> Case:
    """:func:`with_energy_price` on a case (the powertrain resolved once, kept), and the energy set's SOC feedback of
    its price resolved where the settings leave it to the engine rule (None)."""
    case = resolve_case(subject)
    scenario = case.scenario
    scenario = objective_set(scenario.controller.objectives).calibrate(
        scenario, case.powertrain, lambda: _calibration_price(case, cycle)
    )
    return case.with_scenario(scenario)


def _calibration_price(case: Case, cycle: Cycle | None) -> float:
    """The price of charge a run is calibrated with [g per unit SOC]: the cycle's co-state where the controller's
    preview knows the cycle (``control.preview``), else the powertrain's J1711 price at the cycle's SOC level."""
    known = preview_of(case.scenario.controller).planning_cycle(prepare_cycle(case, cycle))
    if known is not None:
        return cycle_energy_price_g_per_soc(case, known)
    pt = case.powertrain
    return pt.j1711_price_g_per_soc(pt.battery.charge_valuation.cycle_soc(case.scenario.controller.soc_ref))
