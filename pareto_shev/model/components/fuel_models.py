"""The genset's convex face: how its fuel enters the horizon QP, declared by the genset (``Genset.convex_fuel``).

An objective set asks for one of two terms and never what the genset is:

* :meth:`FuelModel.mass_term`: w sum_k dt fuel(P_e,k) (fuel mass; the energy set), the idle fuel left out;
* :meth:`FuelModel.mass_squared_term`: w R sum_k (dt fuel(P_e,k))^2 (the paper's J_f).

:class:`AffineFuel` (alpha P_e + beta, the paper's map) gives both exactly, with constant coefficients and no
parameters; :class:`LocalQuadraticFuel` (any convex curve) gives each to second order at the plan's engine
power, through the per-step blocks :data:`FUEL_LINEAR` and :data:`FUEL_QUADRATIC` (w folded in) that
:meth:`FuelModel.set_mass` / :meth:`FuelModel.set_mass_squared` fill every linearisation. ``parts`` is the
horizon problem's ``control.horizon.problem_parts.ProblemParts`` (read by its methods only: this layer imports no
solver).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from pareto_shev.model.components.step_blocks import StepBlock, StepValues

FUEL_LINEAR = StepBlock("fl", True, "g/kW", "the fuel term's slope in the engine power at the plan, weight folded in")
FUEL_QUADRATIC = StepBlock(
    "fq", True, "g/kW^2", "the fuel term's curvature in the engine power at the plan, weight folded in", weight=True
)

ENGINE_CURVATURE = 1e-5
"""[g/kW^2] The least curvature of the fuel mass term per step (times its weight): a linear fuel map leaves the
engine power without curvature, which an active-set QP cannot factor, and the split between engine and battery so
flat that two exact solvers disagree by 0.4 kW on US06 (1e-6 was measured too small for that); at 20 kW it adds
4e-3 g to a step's 1.2 g. :class:`AffineFuel` adds it as weight * ENGINE_CURVATURE P_e^2; :class:`LocalQuadraticFuel`
raises its own second-order term to it only where the curve is flatter, around the plan (its slope there kept), so
a curved genset's model is its exact second-order one: added on top, on ``ddp_shev``'s genset (curvature 1.06e-3
g/kW^2 a step) it moved the split by about 0.1 kW from the exact optimum's. The exact problem
(``control.exact.exact_problem``) has no such term."""


class FuelModel(Protocol):
    """The convex model of a genset's fuel in the horizon QP (see module docstring)."""

    step_blocks: tuple[StepBlock, ...]
    """The horizon problem's step values its terms use (filled by :meth:`set_mass` or :meth:`set_mass_squared`)."""
    dp_grid_points: tuple[int, int]
    """(SOC points, engine-power points) of a DP that resolves this fuel model to 0.05 % (the energy KPI's grid,
    ``simulation.energy_value``), as measured against a 2001 x 61 DP on whole UDDS, US06 and WLTC 3b runs."""

    def mass_term(self, parts: Any, weight: Any, dt_s: float) -> Any:
        """weight sum_k dt fuel(P_e,k), up to a constant, with at least weight * :data:`ENGINE_CURVATURE` of
        curvature in each P_e,k."""
        ...

    def mass_squared_term(self, parts: Any, weight: Any, r_per_g2: float, dt_s: float) -> Any:
        """weight R sum_k (dt fuel(P_e,k))^2, up to a constant."""
        ...

    def set_mass(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> None:
        """Fill this model's parameters for :meth:`mass_term` at the plan's engine power."""
        ...

    def set_mass_squared(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> None:
        """Fill this model's parameters for :meth:`mass_squared_term` at the plan's engine power."""
        ...

    def mass_constant(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> np.ndarray:
        """Per step, what :meth:`mass_term` leaves out (after :meth:`set_mass` at ``pe_bar``): the term plus this
        is weight dt fuel(P_e) at ``pe_bar`` itself (the idle fuel for an affine map), the cost of running there."""
        ...

    def mass_squared_constant(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> np.ndarray:
        """Per step, what :meth:`mass_squared_term` leaves out (after :meth:`set_mass_squared` at ``pe_bar``): the
        term plus this is weight R (dt fuel(P_e))^2 at ``pe_bar`` (weight R (dt idle)^2 for an affine map)."""
        ...


@dataclass(frozen=True)
class AffineFuel:
    """fuel = alpha P_e + beta: both terms exact, constant coefficients."""

    alpha_gps_per_kw: float
    beta_gps: float
    step_blocks: ClassVar[tuple[StepBlock, ...]] = ()
    dp_grid_points: tuple[int, int] = (1501, 41)
    """Within 0.05 % of a 2001 x 61 DP on whole cycles (the engine grid matters where the battery limits bind)."""

    def mass_term(self, parts: Any, weight: Any, dt_s: float) -> Any:
        import cvxpy as cp

        curvature = parts.quadratic([(parts.index("pe"), ENGINE_CURVATURE, 1.0, 0.0)])  # at P_e = 0: no parameter
        return weight * (dt_s * self.alpha_gps_per_kw * cp.sum(parts.blocks["pe"]) + curvature)

    def mass_squared_term(self, parts: Any, weight: Any, r_per_g2: float, dt_s: float) -> Any:
        a, b = dt_s * self.alpha_gps_per_kw, dt_s * self.beta_gps
        return weight * parts.quadratic([(parts.index("pe"), r_per_g2, a, b)])

    def set_mass(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> None:
        return None

    def set_mass_squared(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> None:
        return None

    def mass_constant(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> np.ndarray:
        return np.full(np.shape(pe_bar), weight * dt_s * self.beta_gps)

    def mass_squared_constant(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> np.ndarray:
        return np.full(np.shape(pe_bar), weight * r_per_g2 * (dt_s * self.beta_gps) ** 2)


@dataclass(frozen=True)
class LocalQuadraticFuel:
    """Any convex fuel curve, each term to second order at the plan's engine power (``genset`` gives the curve)."""

    genset: Any
    step_blocks: ClassVar[tuple[StepBlock, ...]] = (FUEL_LINEAR, FUEL_QUADRATIC)
    dp_grid_points: tuple[int, int] = (501, 61)
    """The engine grid matters (the DP can only mix neighbouring grid powers): on ddp_shev within 0.013 % (1001 x 61
    0.007 %, 1001 x 41 0.049 %, 1001 x 31 0.18 %); against 4001 x 481 on whole UDDS (energy set) 1001 x 61 gave
    dp_fuel_g +0.03 % and fuel_equivalent_g -0.007 %."""

    def mass_term(self, parts: Any, weight: Any, dt_s: float) -> Any:
        p = parts.p
        return p[FUEL_LINEAR] @ parts.blocks["pe"] + parts.per_step_square(p[FUEL_QUADRATIC], "pe")

    def mass_squared_term(self, parts: Any, weight: Any, r_per_g2: float, dt_s: float) -> Any:
        p = parts.p
        return p[FUEL_LINEAR] @ parts.blocks["pe"] + parts.per_step_square(p[FUEL_QUADRATIC], "pe")

    def set_mass(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> None:
        """Second order at the plan, the curvature at least :data:`ENGINE_CURVATURE` (the slope at the plan kept)."""
        d1, d2 = self.genset.derivatives(pe_bar)
        fq = weight * np.maximum(dt_s * 0.5 * np.maximum(d2, 0.0), ENGINE_CURVATURE)
        values[FUEL_LINEAR] = weight * dt_s * d1 - 2.0 * fq * pe_bar
        values[FUEL_QUADRATIC] = fq

    def mass_constant(self, values: StepValues, weight: float, dt_s: float, pe_bar: np.ndarray) -> np.ndarray:
        term = values[FUEL_LINEAR] * pe_bar + values[FUEL_QUADRATIC] * pe_bar * pe_bar
        return weight * dt_s * self.genset.fuel_gps(pe_bar) - term

    def mass_squared_constant(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> np.ndarray:
        term = values[FUEL_LINEAR] * pe_bar + values[FUEL_QUADRATIC] * pe_bar * pe_bar
        return weight * r_per_g2 * (dt_s * self.genset.fuel_gps(pe_bar)) ** 2 - term

    def set_mass_squared(
        self, values: StepValues, weight: float, r_per_g2: float, dt_s: float, pe_bar: np.ndarray
    ) -> None:
        f = self.genset.fuel_gps(pe_bar)
        d1, d2 = self.genset.derivatives(pe_bar)
        g1 = 2.0 * r_per_g2 * dt_s * dt_s * f * d1
        g2 = 2.0 * r_per_g2 * dt_s * dt_s * (d1 * d1 + f * d2)
        values[FUEL_LINEAR] = weight * (g1 - g2 * pe_bar)
        values[FUEL_QUADRATIC] = weight * 0.5 * g2
