"""A DP lower bound on a run's fuel at its battery wear (Lagrangian duality).

For a price lambda of the wear (grams per unit of the pack's life), the always-on DP on the run's own speed trace
minimises fuel + lambda wear (``control.dp.soc_dp``, ``DpSettings.wear_price_g_per_life``) to the run's final SOC:
J*_lambda. Every way of driving the trace to that SOC has fuel + lambda wear >= J*_lambda, so a run with wear W
(``battery_life_used_ppm``) has

    fuel >= max over lambda of (J*_lambda - lambda W),

the price 0 giving ``dp_fuel_g`` itself. The bound is compared at the run's final SOC as ``dp_fuel_g`` is
(``simulation.energy_value.energy_kpi``), and it holds to the DP's own resolution (0.05 % on whole cycles).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.simulation.energy_value import energy_kpi, kpi_settings
from pareto_shev.simulation.objectives import battery_life

BOUND_PRICES_G_PER_PPM = (0.3, 1.0, 3.0)
"""The wear prices the bound tries besides 0 [g per ppm of life]."""


ZERO_FUEL_G = 1e-9
"""Fuel [g] below which a bound counts as none (the rounding of J*_lambda - lambda W on a run that burns nothing)."""


@dataclass(frozen=True)
class WearBound:
    """A run's fuel against the DP's least fuel at its wear.

    Attributes
    ----------
    fuel_g : the run's fuel [g].
    wear_ppm : the run's wear, ``battery_life_used_ppm`` [ppm].
    bound_g : max over the prices of (J*_lambda - lambda wear) [g].
    price_g_per_ppm : the price that gives it (0: the fuel-only DP, ``dp_fuel_g``).
    per_price : J*_lambda - lambda wear at each price tried [g].
    """

    fuel_g: float
    wear_ppm: float
    bound_g: float
    price_g_per_ppm: float
    per_price: dict[float, float]

    @property
    def above_bound_pct(self) -> float:
        """100 (fuel - bound) / bound: what the run's fuel is above the least the DP needs at its wear [%]; 0 where
        neither the run nor the bound needs fuel (a bound within :data:`ZERO_FUEL_G` of 0 is J*_lambda - lambda W
        rounded, not fuel), NaN where only the run burns some (no ratio to 0 g)."""
        if self.bound_g > ZERO_FUEL_G:
            return 100.0 * (self.fuel_g - self.bound_g) / self.bound_g
        return 0.0 if self.fuel_g <= ZERO_FUEL_G else math.nan


def wear_bound(
    subject: Scenario | Case, trajectory: pd.DataFrame, prices: tuple[float, ...] = BOUND_PRICES_G_PER_PPM
) -> WearBound:
    """The bound of a run (see module docstring) from its trajectory, on its case's powertrain (not a genset with a
    response that is always on: the ramped DP has no wear term; an engine that may stop is bounded by the
    engine-state DP, which ignores the response, so its bound is a relaxation and still a bound)."""
    case = resolve_case(subject)
    pt = case.powertrain
    distance = float(trajectory["position_m"].iloc[-1] - trajectory["position_m"].iloc[0])
    wear = battery_life(trajectory, pt, distance)["battery_life_used_ppm"]
    base = energy_kpi(case, trajectory)
    per_price = {0.0: base.dp_fuel_g}
    for price in prices:
        settings = dataclasses.replace(kpi_settings(case), wear_price_g_per_life=price * 1e6)
        per_price[float(price)] = energy_kpi(case, trajectory, settings).dp_fuel_g - price * wear
    best = max(per_price, key=lambda p: per_price[p])
    return WearBound(base.fuel_g, wear, per_price[best], best, per_price)
