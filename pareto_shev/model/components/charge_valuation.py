"""How the fuel-optimal energy management values a run's charge, as its battery declares it.

The energy KPI (``simulation.energy_value``) needs two optima on a run's own trace: F(own), the least fuel that
drives it from the run's SOC(0) to its SOC(T), and F(sustaining), the least that draws no net charge. Where they
are evaluated is the battery's physics:

* :class:`ByChargeDrawn` (nothing of the battery depends on the SOC level: ``ConstantBattery``): F depends on the
  charge drawn d = SOC(0) - SOC(T) alone, so both are evaluated centred in the SOC box, as far from its limits as
  possible: from mid + d/2 to mid - d/2, and charge-sustaining at mid - d/2 (a run that ended near the box's
  floor could not sustain charge there; where mid - d/2 cannot be sustained, mid), one backward pass for both;
* :class:`ByLevel` (OCV(SOC), R(SOC): ``TabulatedBattery``): F depends on the level, so the charge-sustaining
  reference is held at one level for every run of a scenario, its SOC(0): F(SOC(0) -> SOC(0)) whatever SOC the
  run ends at (a backward pass to each). (Sustaining charge at the run's own final SOC instead made a run
  ending at the floor, where sustaining costs more, 1.1 % dearer.)

Each optimum ends near its target (inside the DP's terminal window, or where a priced end puts it) and is brought
to exactly the target with a co-state. The DP itself is the caller's (``ChargeDp``): this module holds no solver.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pareto_shev.errors import ConfigError


class ChargeOptimum(Protocol):
    """A DP solved to one final SOC."""

    def forward(self, soc_start: float) -> tuple[float, float]:
        """Its policy applied from ``soc_start``: (fuel [g], final SOC)."""
        ...

    def end_price(self, end_soc: float) -> float:
        """The price that brings a forward pass ending at ``end_soc`` to the target [g per unit SOC]."""
        ...


ChargeDp = Callable[[float], ChargeOptimum]
"""Solve the DP on the run's trace to this final SOC."""


class ChargeValuation(Protocol):
    """Where the DP's optima of a run are evaluated (the battery's ``charge_valuation``)."""

    def optimum_fuel_g(self, solve: ChargeDp, soc_start: float, soc_end: float) -> tuple[float, float]:
        """(F(own), F(sustaining)) [g] of a run from ``soc_start`` to ``soc_end``."""
        ...

    def cycle_soc(self, soc_ref: float) -> float:
        """The level at which a cycle's charge-sustaining optimum and its co-state are evaluated."""
        ...


@dataclass(frozen=True)
class ByChargeDrawn:
    """F depends on the charge drawn alone (see module docstring); ``soc_min``, ``soc_max``: the SOC box [-]."""

    soc_min: float
    soc_max: float

    def optimum_fuel_g(self, solve: ChargeDp, soc_start: float, soc_end: float) -> tuple[float, float]:
        d = soc_start - soc_end
        mid = 0.5 * (self.soc_min + self.soc_max)
        tau = mid - d / 2
        policy = solve(tau)
        fuel_own, end_own = policy.forward(tau + d)
        cs_level = tau
        try:
            fuel_cs, end_cs = policy.forward(tau)
        except ConfigError:  # cannot sustain charge at mid - d/2 (a long discharge): sustain it at mid
            cs_level = mid
            fuel_cs, end_cs = solve(mid).forward(mid)
        # one price for both: the average co-state between the two optima where they differ enough in charge
        # drawn, else the local one of the end condition
        drawn = (tau + d - end_own) - (cs_level - end_cs)
        price = (fuel_cs - fuel_own) / drawn if abs(drawn) > 0.01 else policy.end_price(end_own)
        return fuel_own + price * (tau - end_own), fuel_cs + price * (cs_level - end_cs)

    def cycle_soc(self, soc_ref: float) -> float:
        """The middle of the SOC box."""
        return 0.5 * (self.soc_min + self.soc_max)


@dataclass(frozen=True)
class ByLevel:
    """F depends on the SOC level (see module docstring); ``soc_min``, ``soc_max``: the SOC box [-]."""

    soc_min: float
    soc_max: float

    def optimum_fuel_g(self, solve: ChargeDp, soc_start: float, soc_end: float) -> tuple[float, float]:
        own = solve(soc_end)
        fuel_own, end_own = own.forward(soc_start)
        dp_fuel = fuel_own + own.end_price(end_own) * (soc_end - end_own)
        if abs(soc_end - soc_start) <= 1e-12:
            return dp_fuel, dp_fuel
        sustain = solve(soc_start)
        fuel_cs, end_cs = sustain.forward(soc_start)
        return dp_fuel, fuel_cs + sustain.end_price(end_cs) * (soc_start - end_cs)

    def cycle_soc(self, soc_ref: float) -> float:
        """Where the controller holds the charge, ``soc_ref``, at least 0.03 inside the SOC box."""
        return min(max(soc_ref, self.soc_min + 0.03), self.soc_max - 0.03)
