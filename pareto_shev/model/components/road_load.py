"""Road load: the force that resists the vehicle, as c0(grade) + c1 v + c2 v^2, in two forms.

Both forms give the plant, the controller's linearisation, the exact problem and the DP the same
three coefficients, so they cannot drift apart:

* :class:`PhysicalRoadLoad` (the paper): m g (f cos(theta) + sin(theta)) + C_A v^2;
* :class:`CoastDownRoadLoad`: f0 + f1 v + f2 v^2 from a coast-down test, plus m g sin(theta).

The traction force at the wheels is F_t = m u + road load at v_p, the speed the power of the step is
evaluated at (``model.components.vehicle.speed_factor``). Wheel power F_t v_p vanishes at v_p = 0, so the
coast-down's "applied while moving" needs no switch: a vehicle at rest does no work against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.checks import check_non_negative, check_number, check_positive

MASS_MAX_KG = 1.0e5
"""The heaviest vehicle a road load takes [kg] (a road tractor with its trailer is 4e4 kg)."""


def road_force_n(road_load: Any, accel: Any, vp: Any, constant_n: Any) -> Any:
    """F_t = m_i u + c2 v_p^2 + c1 v_p + c0 [N] (m_i the inertial mass): the one traction-force law, for floats,
    numpy arrays and casadi expressions alike (the plant, the controller's linearisation and the exact problem all
    call it)."""
    m, c2, c1 = road_load.inertial_mass_kg, road_load.quadratic_n_per_mps2, road_load.linear_n_per_mps
    return m * accel + c2 * vp * vp + c1 * vp + constant_n


@dataclass(frozen=True, kw_only=True)
class PhysicalRoadLoad:
    """m g (f cos(theta) + sin(theta)) + C_A v^2 (the paper's longitudinal model).

    Attributes
    ----------
    mass_kg : vehicle mass m [kg].
    drag_coeff_n_per_mps2 : C_A [N/(m/s)^2].
    rolling_coeff : f [-].
    gravity_mps2 : g [m/s^2].
    rotating_mass_kg : the inertial mass of the rotating parts (wheels, shafts: sum J / r^2) [kg], in m u only
        (not in rolling resistance or grade).
    """

    mass_kg: float
    drag_coeff_n_per_mps2: float
    rolling_coeff: float
    gravity_mps2: float = 9.81
    rotating_mass_kg: float = 0.0

    def __post_init__(self) -> None:
        check_number("road_load.mass_kg", self.mass_kg, low=0.0, high=MASS_MAX_KG, open_low=True)
        check_positive("road_load.gravity_mps2", self.gravity_mps2)
        check_non_negative("road_load.drag_coeff_n_per_mps2", self.drag_coeff_n_per_mps2)
        check_non_negative("road_load.rolling_coeff", self.rolling_coeff)
        check_non_negative("road_load.rotating_mass_kg", self.rotating_mass_kg)

    @property
    def inertial_mass_kg(self) -> float:
        """m + the rotating parts' inertial mass: what accelerates in m u [kg]."""
        return self.mass_kg + self.rotating_mass_kg

    def constant_n(self, grade: float | np.ndarray) -> float | np.ndarray:
        """c0: the part that does not depend on speed [N]."""
        if isinstance(grade, float) or np.ndim(grade) == 0:
            theta = math.atan(grade)
            return self.mass_kg * self.gravity_mps2 * (self.rolling_coeff * math.cos(theta) + math.sin(theta))
        theta = np.arctan(grade)
        return self.mass_kg * self.gravity_mps2 * (self.rolling_coeff * np.cos(theta) + np.sin(theta))

    @property
    def linear_n_per_mps(self) -> float:
        """c1 [N/(m/s)]."""
        return 0.0

    def scaled(self, mass_factor: float, rolling_factor: float, drag_factor: float) -> PhysicalRoadLoad:
        """This road load with the vehicle's mass, rolling resistance and drag scaled (``config.deviations``)."""
        return replace(
            self,
            mass_kg=self.mass_kg * mass_factor,
            rolling_coeff=self.rolling_coeff * rolling_factor,
            drag_coeff_n_per_mps2=self.drag_coeff_n_per_mps2 * drag_factor,
        )

    @property
    def quadratic_n_per_mps2(self) -> float:
        """c2 [N/(m/s)^2]."""
        return self.drag_coeff_n_per_mps2


@dataclass(frozen=True, kw_only=True)
class CoastDownRoadLoad:
    """f0 + f1 v + f2 v^2 (a coast-down fit) plus the grade force m g sin(theta).

    Attributes
    ----------
    mass_kg : vehicle mass [kg].
    f0_n, f1_n_per_mps, f2_n_per_mps2 : the coast-down coefficients [N, N/(m/s), N/(m/s)^2].
    gravity_mps2 : g [m/s^2].
    rotating_mass_kg : the rotating parts' inertial mass [kg], in m u only.
    """

    mass_kg: float
    f0_n: float
    f1_n_per_mps: float
    f2_n_per_mps2: float
    gravity_mps2: float = 9.81
    rotating_mass_kg: float = 0.0

    def __post_init__(self) -> None:
        check_number("road_load.mass_kg", self.mass_kg, low=0.0, high=MASS_MAX_KG, open_low=True)
        check_positive("road_load.gravity_mps2", self.gravity_mps2)
        for name in ("f0_n", "f1_n_per_mps", "f2_n_per_mps2", "rotating_mass_kg"):
            check_non_negative(f"road_load.{name}", getattr(self, name))

    @property
    def inertial_mass_kg(self) -> float:
        """m + the rotating parts' inertial mass [kg]."""
        return self.mass_kg + self.rotating_mass_kg

    def constant_n(self, grade: float | np.ndarray) -> float | np.ndarray:
        """c0 [N]."""
        if isinstance(grade, float) or np.ndim(grade) == 0:
            return self.f0_n + self.mass_kg * self.gravity_mps2 * math.sin(math.atan(grade))
        return self.f0_n + self.mass_kg * self.gravity_mps2 * np.sin(np.arctan(grade))

    @property
    def linear_n_per_mps(self) -> float:
        return self.f1_n_per_mps

    def scaled(self, mass_factor: float, rolling_factor: float, drag_factor: float) -> CoastDownRoadLoad:
        """This road load with the mass, f0 (the rolling resistance: with the mass and the rolling factor) and f2 (the
        drag) scaled; f1, which a coast-down fit leaves to neither, as it is."""
        return replace(
            self,
            mass_kg=self.mass_kg * mass_factor,
            f0_n=self.f0_n * mass_factor * rolling_factor,
            f2_n_per_mps2=self.f2_n_per_mps2 * drag_factor,
        )

    @property
    def quadratic_n_per_mps2(self) -> float:
        return self.f2_n_per_mps2


class RoadLoad(Protocol):
    """What every road load answers: F = m_i u + c2 v_p^2 + c1 v_p + c0(grade) (``road_force_n``)."""

    mass_kg: float
    gravity_mps2: float

    @property
    def inertial_mass_kg(self) -> float: ...

    def constant_n(self, grade: float | np.ndarray) -> float | np.ndarray: ...
    @property
    def linear_n_per_mps(self) -> float: ...
    @property
    def quadratic_n_per_mps2(self) -> float: ...
    def scaled(self, mass_factor: float, rolling_factor: float, drag_factor: float) -> RoadLoad: ...


ROAD_LOADS = {"physical": PhysicalRoadLoad, "coast_down": CoastDownRoadLoad}
"""The road-load forms a powertrain file may name (``[road_load] model = ...``)."""
