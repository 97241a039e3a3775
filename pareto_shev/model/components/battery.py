"""The battery: an open-circuit voltage behind an internal resistance, in two forms.

* :class:`ConstantBattery` (the paper): V_oc and R_b constant;
* :class:`TabulatedBattery`: V_oc(SOC) and R(SOC) by linear interpolation (R may differ for charge and
  discharge), from pack values or from cells in series and parallel.

Both give the exact current I_b = (V_oc - sqrt(V_oc^2 - 4 R P_b)) / (2 R) at the SOC at the start of
the step (explicit Euler in SOC, as the paper and fmiretti/ddp-shev), positive when discharging, and
SOC+ = SOC - I_b dt / Q_b. The controller's convex model is I_b to second order at the plan's battery
power and predicted SOC (:meth:`current_derivative_a_per_kw`, :meth:`current_curvature_a_per_kw2`); its
battery power box is the current box at the SOC window's least favourable voltage (:meth:`qp_power_box_kw`,
exact for a constant battery; the plant applies the exact box at the actual SOC).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.config.parameters import Battery
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.charge_valuation import ByChargeDrawn, ByLevel, ChargeValuation
from pareto_shev.model.components.tables import INTERPOLANTS, CasadiTables, Table1D


def _cell_slope(table: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    """The slope of a linear interpolation's cell holding each x (the outer cells' beyond the grid)."""
    grid, slope = table
    return slope[np.minimum(np.maximum(np.searchsorted(grid, x, side="right") - 1, 0), slope.size - 1)]


@dataclass(frozen=True, kw_only=True)
class ConstantBattery:
    """V_oc and R_b constant (the paper's battery; ``config.parameters.Battery`` holds its numbers)."""

    params: Battery

    @property
    def charge_valuation(self) -> ChargeValuation:
        """Nothing of it depends on the SOC level, so the fuel to move the charge depends on the charge alone."""
        return ByChargeDrawn(self.soc_min, self.soc_max)

    def dp_rows(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A DP grid's battery power intervals as their distinct rows: (lo, hi) per row [kW], each grid point's row,
        and a SOC per row at which the row's current is evaluated. Nothing here depends on the SOC, so the grid
        points share a few rows (the interval is the same everywhere but within about 1e-3 of the SOC box)."""
        lo, hi = self.power_bounds_kw_vec(soc, dt_s)
        if soc.size == 1:
            return lo, hi, np.zeros(1, dtype=int), np.zeros(1)
        pairs, row = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
        return pairs[:, 0], pairs[:, 1], row.ravel(), np.zeros(pairs.shape[0])

    def dp_tables(self) -> tuple[np.ndarray, ...]:
        """V_oc, R_discharge, R_charge against SOC as (x, y) arrays for the compiled DP: one point each."""
        v = self.ocv_v(0.5)
        r_dis, r_chg = self.resistance_ohm(0.5, 1.0), self.resistance_ohm(0.5, -1.0)
        return tuple(np.array([x], dtype=float) for x in (0.0, v, 0.0, r_dis, 0.0, r_chg))

    def deviated(self, resistance_factor: float, capacity_factor: float, ocv_offset_v: float) -> ConstantBattery:
        """This pack aged or mis-modelled: its resistance and charge capacity scaled, its open-circuit voltage offset
        (``config.deviations``)."""
        b = self.params
        return replace(
            self,
            params=replace(
                b,
                open_circuit_voltage_v=b.open_circuit_voltage_v + ocv_offset_v,
                resistance_ohm=b.resistance_ohm * resistance_factor,
                capacity_ah=b.capacity_ah * capacity_factor,
            ),
        )

    @property
    def soc_min(self) -> float:
        return self.params.soc_min

    @property
    def soc_max(self) -> float:
        return self.params.soc_max

    @property
    def current_min_a(self) -> float:
        return self.params.current_min_a

    @property
    def current_max_a(self) -> float:
        return self.params.current_max_a

    @property
    def capacity_c(self) -> float:
        return self.params.capacity_c

    def ocv_v(self, soc: Any) -> Any:
        v = self.params.open_circuit_voltage_v
        return v if np.ndim(soc) == 0 else np.full(np.shape(soc), v)

    def resistance_ohm(self, soc: Any, power_kw: Any) -> Any:
        r = self.params.resistance_ohm
        shape = np.broadcast_shapes(np.shape(soc), np.shape(power_kw))
        return r if not shape else np.full(shape, r)

    def current_a(self, power_kw: Any, soc: Any = None) -> Any:
        """I_b [A] for terminal power ``power_kw`` (rationalised root: no cancellation at small P_b)."""
        v, r = self.params.open_circuit_voltage_v, self.params.resistance_ohm
        if np.ndim(power_kw) == 0:
            disc = v * v - 4.0 * r * power_kw * 1000.0
            if disc < 0:
                raise ValueError(f"battery power {power_kw!r} kW exceeds the maximum V_oc^2/(4 R_b)")
            return 2.0 * power_kw * 1000.0 / (v + math.sqrt(disc))
        p = np.asarray(power_kw, dtype=float) * 1000.0
        return 2.0 * p / (v + np.sqrt(v * v - 4.0 * r * p))

    def current_derivative_a_per_kw(self, power_kw: Any, soc: Any = None) -> Any:
        """dI_b/dP_b = 1000 / sqrt(V_oc^2 - 4 R_b P_b) [A/kW]."""
        v, r = self.params.open_circuit_voltage_v, self.params.resistance_ohm
        return 1000.0 / np.sqrt(v * v - 4.0 * r * np.asarray(power_kw, dtype=float) * 1000.0)

    def current_curvature_a_per_kw2(self, power_kw: Any, soc: Any = None) -> Any:
        """Half of d^2 I_b / dP_b^2: 1e6 R_b / (V_oc^2 - 4000 R_b P_b)^1.5 [A/kW^2]."""
        v, r = self.params.open_circuit_voltage_v, self.params.resistance_ohm
        return 1e6 * r / (v**2 - 4000.0 * r * np.asarray(power_kw, dtype=float)) ** 1.5

    def current_terms(self, power_kw: np.ndarray, soc: Any = None) -> tuple[np.ndarray, ...]:
        """(current, its derivative, half its second derivative, its SOC slope: 0) at each P_b (the methods, to the
        bit)."""
        return (
            self.current_a(power_kw),
            self.current_derivative_a_per_kw(power_kw),
            self.current_curvature_a_per_kw2(power_kw),
            np.zeros(len(power_kw)),
        )

    def power_at_current_kw(self, current_a: Any, soc: Any = None) -> Any:
        """P_b = V_oc I - R_b I^2 [kW]."""
        return self.params.power_at_current_kw(current_a)

    def current_bounds_a(self, soc: float, dt_s: float) -> tuple[float, float]:
        """The current box, narrowed so that SOC+ stays inside the SOC box."""
        q = self.capacity_c / dt_s
        b = self.params
        lo = max(b.current_min_a, (soc - b.soc_max) * q)
        hi = min(b.current_max_a, (soc - b.soc_min) * q)
        return min(lo, 0.0), max(hi, 0.0)

    def power_bounds_kw(self, soc: float, dt_s: float) -> tuple[float, float]:
        """Battery power interval for one step (P_b is increasing in I below V_oc/(2 R_b))."""
        lo, hi = self.current_bounds_a(soc, dt_s)
        return self.params.power_at_current_kw(lo), self.params.power_at_current_kw(hi)

    def power_bounds_kw_vec(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        q = self.capacity_c / dt_s
        b = self.params
        lo = np.minimum(np.maximum(b.current_min_a, (soc - b.soc_max) * q), 0.0)
        hi = np.maximum(np.minimum(b.current_max_a, (soc - b.soc_min) * q), 0.0)
        return b.power_at_current_kw(lo), b.power_at_current_kw(hi)

    def qp_power_box_kw(self) -> tuple[float, float]:
        """The controller's constant battery power box: the current box (exact here)."""
        return self.params.power_min_kw, self.params.power_max_kw

    def chemical_energy_kj(self, soc: np.ndarray, current: np.ndarray, dt_s: float) -> float:
        """Energy drawn from the cell chemistry: (SOC(0) - SOC(T)) Q_b V_oc [kJ]."""
        return (float(soc[0]) - float(soc[-1])) * self.capacity_c * self.params.open_circuit_voltage_v / 1000.0

    def loss_kj(self, current_a: np.ndarray, soc: np.ndarray, dt_s: float) -> float:
        """Internal loss over a run, sum R_b I^2 dt [kJ]."""
        return float(np.sum(self.params.resistance_ohm * np.asarray(current_a, dtype=float) ** 2) * dt_s / 1000.0)

    def casadi_current(self, ca: Any, power_kw: Any, soc: Any, tables: CasadiTables = INTERPOLANTS) -> Any:
        v, r = self.params.open_circuit_voltage_v, self.params.resistance_ohm
        return 2000.0 * power_kw / (v + ca.sqrt(v**2 - 4000.0 * r * power_kw))


@dataclass(frozen=True, kw_only=True)
class TabulatedBattery:
    """V_oc(SOC), R(SOC) for discharge and for charge, pack values (see module docstring).

    Attributes
    ----------
    ocv : pack open-circuit voltage [V] against SOC.
    resistance_discharge, resistance_charge : pack resistance [ohm] against SOC.
    capacity_ah : Q_b [A h].
    current_min_a, current_max_a : current box [A] (negative charges).
    soc_min, soc_max : SOC window [-].
    """

    ocv: Table1D
    resistance_discharge: Table1D
    resistance_charge: Table1D
    capacity_ah: float
    current_min_a: float
    current_max_a: float
    soc_min: float
    soc_max: float

    @property
    def charge_valuation(self) -> ChargeValuation:
        """The fuel to move the charge depends on the SOC level (OCV and resistance tables)."""
        return ByLevel(self.soc_min, self.soc_max)

    def dp_rows(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`ConstantBattery.dp_rows`; the interval's powers move with the OCV: one row per grid point."""
        lo, hi = self.power_bounds_kw_vec(soc, dt_s)
        return lo, hi, np.arange(soc.size), np.asarray(soc, dtype=float)

    def dp_tables(self) -> tuple[np.ndarray, ...]:
        """V_oc, R_discharge, R_charge against SOC as (x, y) arrays for the compiled DP."""
        tables = (self.ocv, self.resistance_discharge, self.resistance_charge)
        return tuple(np.asarray(a, dtype=float) for t in tables for a in (t.x, t.y))

    def __post_init__(self) -> None:
        check_number("battery.capacity_ah", self.capacity_ah, low=0.0, open_low=True)
        if not 0 <= self.soc_min < self.soc_max <= 1:
            raise ConfigError(
                f"battery.soc_min: must satisfy 0 <= soc_min < soc_max <= 1, got {self.soc_min!r}, {self.soc_max!r}"
            )
        if not self.current_min_a < 0 < self.current_max_a:
            raise ConfigError(
                f"battery.current_min_a: must satisfy current_min_a < 0 < current_max_a, got "
                f"{self.current_min_a!r}, {self.current_max_a!r}"
            )
        for name, table in (
            ("ocv_v", self.ocv),
            ("resistance_discharge_ohm", self.resistance_discharge),
            ("resistance_charge_ohm", self.resistance_charge),
        ):
            for i, y in enumerate(table.y):
                check_number(f"battery.{name}: row {i + 1}", float(y), low=0.0, open_low=True)
        falls = np.flatnonzero(np.diff(self.ocv.y) < 0)
        if falls.size:
            i = int(falls[0])
            raise ConfigError(
                f"battery.ocv_v: row {i + 2}: falls with SOC ({self.ocv.y[i]:.6g} V at SOC "
                f"{self.ocv.x[i]:g}, {self.ocv.y[i + 1]:.6g} V at {self.ocv.x[i + 1]:g}); an OCV "
                "rises with SOC"
            )
        for name, table in (
            ("ocv_v", self.ocv),
            ("resistance_discharge_ohm", self.resistance_discharge),
            ("resistance_charge_ohm", self.resistance_charge),
        ):
            if self.soc_min < table.x[0] or self.soc_max > table.x[-1]:
                raise ConfigError(
                    f"battery.soc_min: the SOC window [{self.soc_min!r}, {self.soc_max!r}] is not "
                    f"inside the {name} table's SOC range [{table.x[0]!r}, {table.x[-1]!r}]"
                )
        soc = np.linspace(self.soc_min, self.soc_max, 201)
        limit = float(np.min(self.ocv(soc) / (2.0 * self.resistance_discharge(soc))))
        if self.current_max_a > limit:
            raise ConfigError(
                f"battery.current_max_a: {self.current_max_a!r} A exceeds the maximum-power current "
                f"V_oc/(2 R) = {limit:.1f} A somewhere in the SOC window"
            )

    def deviated(self, resistance_factor: float, capacity_factor: float, ocv_offset_v: float) -> TabulatedBattery:
        """This pack aged or mis-modelled: its resistance and charge capacity scaled, its open-circuit voltage offset
        (``config.deviations``)."""

        def scaled(t: Table1D, factor: float, offset: float = 0.0) -> Table1D:
            return Table1D(t.x, tuple(y * factor + offset for y in t.y))

        return replace(
            self,
            ocv=scaled(self.ocv, 1.0, ocv_offset_v),
            resistance_discharge=scaled(self.resistance_discharge, resistance_factor),
            resistance_charge=scaled(self.resistance_charge, resistance_factor),
            capacity_ah=self.capacity_ah * capacity_factor,
        )

    @property
    def capacity_c(self) -> float:
        return self.capacity_ah * 3600.0

    def ocv_v(self, soc: Any) -> Any:
        return self.ocv(soc)

    def resistance_ohm(self, soc: Any, power_kw: Any) -> Any:
        if isinstance(soc, float) and isinstance(power_kw, float):
            return self.resistance_discharge(soc) if power_kw >= 0 else self.resistance_charge(soc)
        out = np.where(np.asarray(power_kw) >= 0, self.resistance_discharge(soc), self.resistance_charge(soc))
        return float(out) if np.ndim(out) == 0 else out

    def current_a(self, power_kw: Any, soc: Any) -> Any:
        v, r = self.ocv_v(soc), self.resistance_ohm(soc, power_kw)
        if np.ndim(power_kw) == 0 and np.ndim(soc) == 0:
            disc = v * v - 4.0 * r * power_kw * 1000.0
            if disc < 0:
                raise ValueError(f"battery power {power_kw!r} kW exceeds the maximum V_oc^2/(4 R_b) at SOC {soc!r}")
            return 2.0 * power_kw * 1000.0 / (v + math.sqrt(disc))
        p = np.asarray(power_kw, dtype=float) * 1000.0
        return 2.0 * p / (v + np.sqrt(v * v - 4.0 * r * p))

    def current_derivative_a_per_kw(self, power_kw: Any, soc: Any) -> Any:
        v, r = self.ocv_v(soc), self.resistance_ohm(soc, power_kw)
        return 1000.0 / np.sqrt(v * v - 4.0 * r * np.asarray(power_kw, dtype=float) * 1000.0)

    @functools.cached_property
    def _slopes(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """(grid, per-cell slope) of the OCV, discharge and charge resistance tables (made once)."""
        out = []
        for table in (self.ocv, self.resistance_discharge, self.resistance_charge):
            x, y = np.asarray(table.x, dtype=float), np.asarray(table.y, dtype=float)
            out.append((x, np.diff(y) / np.diff(x)))
        return tuple(out)

    def current_terms(self, power_kw: np.ndarray, soc: np.ndarray) -> tuple[np.ndarray, ...]:
        """(current, its derivative, half its second derivative, its SOC slope) at each (P_b, SOC): the first three
        the methods' values, the OCV and resistance looked up once (the controller's linearisation, every solve);
        the slope dI/dV_oc V_oc'(SOC) + dI/dR R'(SOC), the tables' slopes in the cell the SOC lies in (on a grid
        point, the cell above it). Compiled (``model.components.battery_kernels``), equal to :meth:`current_terms_numpy`
        to the last bit."""
        from pareto_shev.model.components import (
            battery_kernels,  # numba: imported when a tabulated battery is linearised
        )

        p = np.asarray(power_kw, dtype=float).reshape(-1)
        s = np.asarray(soc, dtype=float).reshape(-1)
        current, i1, slope, r, base = battery_kernels.current_terms(p, s, *self._kernel_tables)
        return current, i1, 1e6 * r / base**1.5, slope

    @functools.cached_property
    def _kernel_tables(self) -> tuple[np.ndarray, ...]:
        """The three tables' grids and values, then their per-cell slopes, as the compiled kernel takes them."""
        (gv, sv), (gd, sd), (gc, sc) = self._slopes
        return (
            gv,
            np.asarray(self.ocv.y, dtype=float),
            gd,
            np.asarray(self.resistance_discharge.y, dtype=float),
            gc,
            np.asarray(self.resistance_charge.y, dtype=float),
            sv,
            sd,
            sc,
        )

    def current_terms_numpy(self, power_kw: np.ndarray, soc: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`current_terms` in numpy (its reference)."""
        p = np.asarray(power_kw, dtype=float)
        soc = np.asarray(soc, dtype=float)
        v = self.ocv(soc)
        discharging = p >= 0
        r = np.where(discharging, self.resistance_discharge(soc), self.resistance_charge(soc))
        disc = v * v - 4.0 * r * p * 1000.0
        root = np.sqrt(v * v - 4.0 * r * (p * 1000.0))
        current = 2.0 * (p * 1000.0) / (v + root)
        dv = _cell_slope(self._slopes[0], soc)
        dr = np.where(discharging, _cell_slope(self._slopes[1], soc), _cell_slope(self._slopes[2], soc))
        slope = (1.0 - v / root) / (2.0 * r) * dv + (p * 1000.0 / (r * root) - current / r) * dr
        return current, 1000.0 / np.sqrt(disc), 1e6 * r / (v**2 - 4000.0 * r * p) ** 1.5, slope

    def current_curvature_a_per_kw2(self, power_kw: Any, soc: Any) -> Any:
        v, r = self.ocv_v(soc), self.resistance_ohm(soc, power_kw)
        return 1e6 * r / (v**2 - 4000.0 * r * np.asarray(power_kw, dtype=float)) ** 1.5

    def power_at_current_kw(self, current_a: Any, soc: Any) -> Any:
        if isinstance(current_a, float) and isinstance(soc, float):
            r = self.resistance_discharge(soc) if current_a >= 0 else self.resistance_charge(soc)
            return (self.ocv(soc) * current_a - r * (current_a * current_a)) / 1000.0
        i = np.asarray(current_a, dtype=float)
        v = self.ocv_v(soc)
        r = np.where(i >= 0, self.resistance_discharge(soc), self.resistance_charge(soc))
        out = (v * i - r * (i * i)) / 1000.0  # I squared first, as the constant battery's V I - R I^2
        return float(out) if np.ndim(out) == 0 else out

    def current_bounds_a(self, soc: float, dt_s: float) -> tuple[float, float]:
        q = self.capacity_c / dt_s
        lo = max(self.current_min_a, (soc - self.soc_max) * q)
        hi = min(self.current_max_a, (soc - self.soc_min) * q)
        return min(lo, 0.0), max(hi, 0.0)

    def power_bounds_kw(self, soc: float, dt_s: float) -> tuple[float, float]:
        lo, hi = self.current_bounds_a(soc, dt_s)
        return self.power_at_current_kw(lo, soc), self.power_at_current_kw(hi, soc)

    def power_bounds_kw_vec(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        q = self.capacity_c / dt_s
        lo = np.minimum(np.maximum(self.current_min_a, (soc - self.soc_max) * q), 0.0)
        hi = np.maximum(np.minimum(self.current_max_a, (soc - self.soc_min) * q), 0.0)
        return self.power_at_current_kw(lo, soc), self.power_at_current_kw(hi, soc)

    def qp_power_box_kw(self) -> tuple[float, float]:
        """The current box at the SOC window's least favourable voltage: inside the exact box everywhere."""
        soc = np.linspace(self.soc_min, self.soc_max, 201)
        lo = self.power_at_current_kw(np.full_like(soc, self.current_min_a), soc)
        hi = self.power_at_current_kw(np.full_like(soc, self.current_max_a), soc)
        return float(np.max(lo)), float(np.min(hi))

    def chemical_energy_kj(self, soc: np.ndarray, current: np.ndarray, dt_s: float) -> float:
        """sum V_oc(SOC(t)) I_b(t) dt [kJ] (``soc`` has one sample more than ``current``)."""
        return float(np.sum(self.ocv_v(np.asarray(soc[: len(current)])) * current) * dt_s / 1000.0)

    def loss_kj(self, current_a: np.ndarray, soc: np.ndarray, dt_s: float) -> float:
        """Internal loss over a run, sum R(SOC, sign I) I^2 dt [kJ] (``soc`` at the start of each step)."""
        i = np.asarray(current_a, dtype=float)
        r = np.where(i >= 0, self.resistance_discharge(soc), self.resistance_charge(soc))
        return float(np.sum(r * i * i) * dt_s / 1000.0)

    def casadi_current(self, ca: Any, power_kw: Any, soc: Any, tables: CasadiTables = INTERPOLANTS) -> Any:
        """The exact current, its tables read through ``tables`` (one resistance where charge and discharge share
        it: no switch at zero power)."""
        v = tables.line(ca, self.ocv, "ocv")(soc)
        r_dis = tables.line(ca, self.resistance_discharge, "r_dis")(soc)
        if self.resistance_charge == self.resistance_discharge:
            r = r_dis
        else:
            r = ca.if_else(power_kw >= 0, r_dis, tables.line(ca, self.resistance_charge, "r_chg")(soc))
        return 2000.0 * power_kw / (v + ca.sqrt(v**2 - 4000.0 * r * power_kw))


class BatteryModel(Protocol):
    """What every battery answers (the plant, the DP, the exact problem and the QP ask only this)."""

    capacity_ah: float
    current_min_a: float
    current_max_a: float
    soc_min: float
    soc_max: float

    @property
    def capacity_c(self) -> float: ...
    def ocv_v(self, soc: Any) -> Any: ...
    def resistance_ohm(self, soc: Any, power_kw: Any) -> Any: ...
    def current_a(self, power_kw: Any, soc: Any) -> Any: ...
    def current_terms(self, power_kw: np.ndarray, soc: Any) -> tuple[np.ndarray, ...]:
        """(I_b, dI_b/dP_b, half d^2I_b/dP_b^2, dI_b/dSOC) at each (P_b, SOC): the controller's linearisation."""
        ...

    def power_bounds_kw(self, soc: float, dt_s: float) -> tuple[float, float]: ...
    def power_bounds_kw_vec(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]: ...
    def qp_power_box_kw(self) -> tuple[float, float]: ...
    def deviated(self, resistance_factor: float, capacity_factor: float, ocv_offset_v: float) -> BatteryModel: ...
    def chemical_energy_kj(self, soc: np.ndarray, current: np.ndarray, dt_s: float) -> float: ...
    def loss_kj(self, current_a: np.ndarray, soc: np.ndarray, dt_s: float) -> float: ...
    def casadi_current(self, ca: Any, power_kw: Any, soc: Any, tables: CasadiTables = INTERPOLANTS) -> Any: ...
    def dp_rows(self, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    def dp_tables(self) -> tuple[np.ndarray, ...]: ...
    @property
    def charge_valuation(self) -> ChargeValuation:
        """Where the DP's optima of a run are evaluated for its energy KPI (``model.components.charge_valuation``)."""
        ...


def next_soc(battery: BatteryModel, soc: float, current: float, dt_s: float) -> float:
    """SOC+ = SOC - I_b dt / Q_b."""
    return soc - current * dt_s / battery.capacity_c
