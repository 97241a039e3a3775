"""The DP's end condition: how the final SOC is held, and the price that brings a forward pass to its target.

Two conditions, behind :class:`DpTerminal`:

* :class:`SocWindow` (the always-on DP's): |SOC(T) - target| <= tolerance, a steep penalty outside. The
  optimum ends at the window's cheaper edge; the charge between there and the target is valued with the
  cost-to-go's own slope (its co-state).
* :class:`PricedSoc` (the engine-state DP's): no window; the final charge is valued at a price with a mild
  quadratic, lambda (target - SOC) + c (SOC - target)^2. In a window DP, an engine that is off at the end of
  a forward pass that drifts a few 1e-4 below the window's edge (the pass re-evaluates the interpolated
  cost-to-go at the exact SOC) starts again for that charge, appearing or not as the grid changes; valued at a
  price, the last 1e-4 of charge costs what it is worth and no start is made for it. With the optimum's end
  s*, stationarity gives the slope F'(s*) = lambda + 2 c (target - s*), and F(target) = fuel + F'(s*)
  (target - s*) to second order; a price off by d lambda moves the end by d lambda / 2c and the value by about
  d lambda^2 / 4c.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.model.powertrain import Powertrain

PENALTY_G_PER_SOC = 1e5
"""Cost-to-go slope outside the terminal window [g per unit SOC]."""

Resolve = Callable[["DpTerminal"], Any]
"""The DP's backward pass solved again with another end condition (same trace, grid and target)."""
Forward = Callable[[Any], tuple[float, float]]
"""A policy's forward pass from the run's start: (fuel [g], final SOC)."""


class DpTerminal(Protocol):
    """A DP's end condition (see module docstring)."""

    def cost_g(self, grid: np.ndarray, target: float, pt: Powertrain) -> np.ndarray:
        """The cost at the end [g] at each SOC of ``grid``."""
        ...

    def end_price(self, policy, end_soc: float, fuel_bound_g: float) -> float:
        """The price [g per unit SOC] that brings a forward pass of ``policy`` ending at ``end_soc`` to exactly its
        target: the target's fuel is ``fuel + end_price * (target - end_soc)``. ``fuel_bound_g``: the most fuel the
        trace could burn (a cost-to-go above it is a penalty, not fuel)."""
        ...


@dataclass(frozen=True)
class SocWindow:
    """|SOC(T) - target| <= ``tolerance``, a penalty of ``PENALTY_G_PER_SOC`` per unit SOC outside it."""

    tolerance: float = 0.002

    def __post_init__(self) -> None:
        check_number("dp.soc_final_tolerance", self.tolerance, low=0.0, open_low=True)

    def cost_g(self, grid: np.ndarray, target: float, pt: Powertrain) -> np.ndarray:
        return PENALTY_G_PER_SOC * np.maximum(0.0, np.abs(grid - target) - self.tolerance)

    def end_price(self, policy, end_soc: float, fuel_bound_g: float) -> float:
        """The cost-to-go's slope at (0, target) by central differences: the widest step (0.01, then narrower) at
        which both ends are reachable (a value above ``fuel_bound_g`` holds the terminal penalty, and a slope
        through it is the penalty's, not the co-state: a 40 s segment cannot move its SOC by 0.01). None
        reachable: 0, no correction (the window is +-tolerance wide)."""
        tau = policy.target_soc
        for step in (0.01, 0.005, 0.002, 0.001):
            lo, hi = policy.fuel_to_go_g(0, tau - step), policy.fuel_to_go_g(0, tau + step)
            if max(lo, hi) <= fuel_bound_g:
                return float((lo - hi) / (2 * step))
        return 0.0

    def land(self, policy, resolve: Resolve, forward: Forward) -> tuple[Any, float, float]:
        """The policy's own pass: the window's penalty holds its end within ``tolerance`` of the target."""
        fuel, end = forward(policy)
        return policy, fuel, end


@dataclass(frozen=True)
class PricedSoc:
    """The final charge valued at ``price_g_per_soc`` (None: the genset's marginal fuel at its most efficient
    power times the charge's energy at open-circuit voltage, the J1711 price) with ``stiffness_g_per_soc2``
    (SOC - target)^2 (see module docstring: 3e3 measured, below)."""

    stiffness_g_per_soc2: float = 3e3
    price_g_per_soc: float | None = None
    landing_tolerance: float = 0.002
    """How far from the target a forward pass may end before :meth:`land` prices the end again [-] (the always-on
    DP's window)."""
    landing_passes: int = 12
    """Backward passes :meth:`land` may add (bisection on the price; the closest end is kept after them)."""

    def __post_init__(self) -> None:
        check_number("dp.stiffness_g_per_soc2", self.stiffness_g_per_soc2, low=0.0, open_low=True)
        check_number("dp.landing_tolerance", self.landing_tolerance, low=0.0, open_low=True)
        if self.price_g_per_soc is not None:
            check_number("dp.price_g_per_soc", self.price_g_per_soc, low=0.0)

    def price(self, pt: Powertrain, target: float) -> float:
        return self.price_g_per_soc if self.price_g_per_soc is not None else pt.j1711_price_g_per_soc(target)

    def cost_g(self, grid: np.ndarray, target: float, pt: Powertrain) -> np.ndarray:
        return self.price(pt, target) * (target - grid) + self.stiffness_g_per_soc2 * (grid - target) ** 2

    def end_price(self, policy, end_soc: float, fuel_bound_g: float) -> float:
        """The fuel's slope at the optimum's end by stationarity: lambda + 2 c (target - end)."""
        lam, c = self.price(policy.pt, policy.target_soc), self.stiffness_g_per_soc2
        return lam + 2.0 * c * (policy.target_soc - end_soc)

    def land(self, policy, resolve: Resolve, forward: Forward) -> tuple[Any, float, float]:
        """The policy's own pass where it ends within ``landing_tolerance`` of the target; else the price is
        bisected (doubled until the end brackets the target) so that the end lands there.

        The stationarity slope of :meth:`end_price` is the fuel's slope at the end; carried over a long miss it
        is wrong wherever the fuel is not smooth in the final SOC (an engine with a least power, whose charge
        comes in lumps, ends 0.09 short of its target at the J1711 price and the slope there over-values the
        missing charge by half). The end moves monotonically with the price (a higher price pays more for
        charge), so bisection finds it."""
        fuel, end = forward(policy)
        target = policy.target_soc
        best = (abs(end - target), policy, fuel, end)
        price = self.price(policy.pt, target)
        lo, hi = (price, math.inf) if end < target else (0.0, price)
        for _ in range(self.landing_passes):
            if best[0] <= self.landing_tolerance:
                break
            trial = max(2.0 * lo, 1.0) if math.isinf(hi) else 0.5 * (lo + hi)
            candidate = resolve(dataclasses.replace(self, price_g_per_soc=trial))
            f, e = forward(candidate)
            if abs(e - target) < best[0]:
                best = (abs(e - target), candidate, f, e)
            lo, hi = (trial, hi) if e < target else (lo, trial)
        return best[1], best[2], best[3]
