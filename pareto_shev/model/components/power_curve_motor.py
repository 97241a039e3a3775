"""A motor whose efficiency is a curve over the fraction of its rated power (FASTSim's electric machine).

eta(x), x = P_m / P_rated, by linear interpolation of a table (held at its ends). A table whose fractions start
at 0 is mirrored: generating at -x has the efficiency of motoring at x (physical for a machine whose losses
depend on the power it converts). A table that starts below 0 gives generating its own efficiency; FASTSim 3.1,
whose curves start at 0, evaluates generating power at the efficiency of zero power (it clamps the fraction at
0), and ``model.files.fastsim_import`` writes that rule out as such a table, so that both tools compute the same power.

P_el = P_m / eta motoring, P_m eta generating; |P_m| <= P_rated at every speed (no torque or speed envelope:
FASTSim's machine has none; the tyres' adhesion bounds the force at low speed). The controller's convex
model is the one of the mapped motor: the tangents of P_el(P_m) on each branch at the plan
(``model.components.motor.tangent_lines``). P_el is not convex where eta rises with power (a typical curve rises from
0.85 at no load to 0.94 at 40 %), so away from the plan the tangents are a first-order model; ``docs/powertrain.md``
gives its error on the FASTSim vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.motor import (
    MIN_SPEED_RADPS,
    kink_lines_of,
    mechanical_by_bisection,
    plan_mech_kw,
    scaled_efficiency,
    speed_independent_slopes,
    tangent_lines,
)
from pareto_shev.model.components.tables import INTERPOLANTS, CasadiTables, Table1D, mirrored_line


@dataclass(frozen=True, kw_only=True)
class PowerCurveMotor:
    """Efficiency against the fraction of rated power (see module docstring).

    Attributes
    ----------
    efficiency : eta against P_m / P_rated [-]; fractions from 0 (mirrored for generating) or from -1 .. 0.
    power_max_kw : P_rated, the largest mechanical power motoring and generating [kW].
    """

    efficiency: Table1D
    power_max_kw: float
    speed_max_radps: float = field(default=math.inf, init=False)

    def __post_init__(self) -> None:
        check_number("motor.power_max_kw", self.power_max_kw, low=0.0, open_low=True)
        x = self.efficiency.x
        if not x[0] <= 0.0 <= x[-1]:
            raise ConfigError(
                f"motor.power_fraction: must span 0 (from 0, or from below 0 for generating), got {x[0]!r} .. {x[-1]!r}"
            )
        for i, e in enumerate(self.efficiency.y):
            check_number(f"motor.efficiency: row {i + 1}", float(e), low=0.0, high=1.0, open_low=True)

    def with_loss_factor(self, factor: float) -> PowerCurveMotor:
        """This motor with its losses scaled: 1 - eta times ``factor`` at every point (``config.deviations``)."""
        t = self.efficiency
        return replace(self, efficiency=Table1D(t.x, tuple(scaled_efficiency(e, factor) for e in t.y)))

    @property
    def mirrored(self) -> bool:
        """True when the curve starts at 0: generating at -x is motoring's efficiency at x."""
        return self.efficiency.x[0] >= 0

    def eta(self, mech_kw: Any) -> Any:
        frac = np.asarray(mech_kw, dtype=float) / self.power_max_kw
        return self.efficiency(np.abs(frac) if self.mirrored else frac)

    def electric_kw(self, mech_kw: Any, speed_radps: Any = None) -> Any:
        """P_m / eta (motoring) or P_m eta (generating) [kW] (the speed does not matter)."""
        if isinstance(mech_kw, float):
            frac = mech_kw / self.power_max_kw
            eta = self.efficiency(abs(frac) if self.mirrored else frac)
            return mech_kw / eta if mech_kw >= 0 else mech_kw * eta
        m = np.asarray(mech_kw, dtype=float)
        eta = self.eta(m)
        out = np.where(m >= 0, m / eta, m * eta)
        return float(out) if np.ndim(out) == 0 else out

    def mechanical_kw(self, electric_kw: float, speed_radps: float = 0.0) -> float:
        """The inverse of :meth:`electric_kw` (bisection: P_el is increasing in P_m)."""
        return mechanical_by_bisection(self.electric_kw, electric_kw, speed_radps)

    def torque_limit_nm(self, speed_radps: float) -> float:
        """P_rated / w: the power limit as a torque (no torque limit of its own) [N m]."""
        return self.power_max_kw * 1000.0 / max(speed_radps, MIN_SPEED_RADPS)

    def power_limit_kw(self, speed_radps: float) -> float:
        """P_rated at every speed [kW]."""
        return self.power_max_kw

    def plan_lines(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]:
        """The tangents of P_el at the plan's mechanical power on each branch, against wheel power [W]."""
        mech = plan_mech_kw(driveline_efficiency, brake_share, wheel_power_w)
        return tangent_lines(self.electric_kw, driveline_efficiency, brake_share, mech, speed_radps)

    def power_breaks_kw(self, speed_radps: Any) -> np.ndarray:
        """The mechanical powers of the curve's grid points (both signs where mirrored, 0 aside) [kW], one row
        per speed (the same at every speed)."""
        x = np.asarray(mirrored_line(self.efficiency).x if self.mirrored else self.efficiency.x) * self.power_max_kw
        x = x[x != 0.0]
        return np.broadcast_to(x, (np.size(speed_radps), x.size)).copy()

    def plan_kink_lines(
        self,
        driveline_efficiency: float,
        brake_share: float,
        wheel_power_w: Any,
        speed_radps: Any,
        lines: tuple[Any, Any, Any, Any],
    ) -> tuple[Any, ...]:
        """``lines`` and the line across the curve's kink nearest the plan (``motor.with_kink_line``)."""
        return kink_lines_of(self, driveline_efficiency, brake_share, wheel_power_w, speed_radps, lines)

    def plan_line_speed_slopes(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any, kinked: bool
    ) -> tuple[Any, ...]:
        """The curve does not depend on the speed: zeros, one array per line."""
        return speed_independent_slopes(wheel_power_w, kinked)

    def casadi_electric(
        self, ca: Any, mech_kw: Any, speed_radps: Any, tables: CasadiTables = INTERPOLANTS
    ) -> tuple[Any, Any]:
        """(motoring, generating) branch expressions of P_el (the exact curve, read through ``tables``)."""
        e = tables.line(ca, self.efficiency, "motor_eta", mirrored=self.mirrored)(mech_kw / self.power_max_kw)
        return mech_kw / e, mech_kw * e
