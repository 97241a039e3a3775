"""The engine-generator set: fuel rate as a function of its electric power P_e, in three forms.

* :class:`AffineGenset` (the paper): alpha P_e + beta, with the paper's engine speed and torque
  limits and its operating line;
* :class:`PolynomialGenset`: sum_i c_i (P_e / P_scale)^i, e.g. a quadratic fitted to the optimal
  operating line (fmiretti/ddp-shev's genset);
* :class:`TabulatedGenset`: fuel rate by linear interpolation of a table over P_e, optionally with
  the engine speed and torque along it (:func:`genset_from_engine_map` derives one from an engine
  fuel map and a generator efficiency map by finding the optimal operating line).

Whether the engine may switch off is the powertrain's engine rule (``model.components.engine_rules``), not the genset's:
while on, the fuel at zero power (idle) is burned. Each genset checks its own numbers when it is made (finite,
in range: ``config.checks``). The controller needs a convex fuel curve (marginal fuel non-decreasing): the
affine and polynomial forms must be convex (each says where it fails); a table need not be (real engines'
curves are not: a FASTSim engine's marginal fuel falls steeply at low power), and its convex model is then its
lower convex hull, while the plant, the DP and the exact problem burn the table itself
(:attr:`TabulatedGenset.hull_gap_gps` is the largest difference). The convex model is the (hull) curve
to second order at the plan (:meth:`derivatives`): exact for the affine and quadratic forms.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.checks import check_number, check_positive
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.fuel_models import AffineFuel, FuelModel, LocalQuadraticFuel
from pareto_shev.model.components.tables import INTERPOLANTS, CasadiTables, Table1D, Table2D, check_values


def check_convex(power_kw: np.ndarray, fuel_gps: np.ndarray, where: str) -> None:
    """The fuel curve sampled at ``power_kw`` has a non-decreasing slope (to rounding), else a ConfigError."""
    slope = np.diff(fuel_gps) / np.diff(power_kw)
    drop = np.flatnonzero(np.diff(slope) < -1e-9 * max(1.0, float(np.max(np.abs(slope)))))
    if drop.size:
        i = int(drop[0])
        raise ConfigError(
            f"{where}: not convex on its range: the marginal fuel falls from {slope[i]:.4g} to {slope[i + 1]:.4g} "
            f"g/s per kW at {power_kw[i + 1]:.4g} kW (the controller's QP needs a convex fuel curve)"
        )


def lower_hull_indices(x: np.ndarray, y: np.ndarray) -> list[int]:
    """The points of (x, y) (x increasing) on the lower convex hull, collinear points kept (Andrew's chain)."""
    keep: list[int] = []
    for i in range(len(x)):
        while len(keep) >= 2:
            a, b = keep[-2], keep[-1]
            cross = (x[b] - x[a]) * (y[i] - y[a]) - (y[b] - y[a]) * (x[i] - x[a])
            if cross < -1e-12 * max(1.0, abs(y[i]) + abs(y[a])) * (x[i] - x[a]):  # b lies above the chord a..i
                keep.pop()
            else:
                break
        keep.append(i)
    return keep


def _horner(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``np.polynomial.polynomial.polyval(x, c)``, its arithmetic to the bit, without its checks and reshapes
    (the controller's linearisation asks every solve)."""
    out = c[-1] + x * 0
    for a in c[-2::-1]:
        out = a + out * x
    return out


@dataclass(frozen=True, kw_only=True)
class AffineGenset:
    """dm_f/dt = alpha P_e + beta, the engine on its operating line (the paper's Engine).

    Attributes
    ----------
    alpha_gps_per_kw, beta_gps : the fuel map [g/s per kW, g/s].
    power_max_kw : largest electric power [kW].
    speed_min_radps, speed_max_radps, torque_min_nm, torque_max_nm : the engine's box.
    line_power_kw, line_speed_radps : the operating line as a table (empty: w = w_max sqrt(P / P_max)).
    """

    alpha_gps_per_kw: float
    beta_gps: float
    power_max_kw: float
    speed_min_radps: float = 0.0
    speed_max_radps: float = math.nan
    torque_min_nm: float = 0.0
    torque_max_nm: float = math.nan
    line_power_kw: tuple[float, ...] = ()
    line_speed_radps: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check_number("genset.alpha_gps_per_kw", self.alpha_gps_per_kw, low=0.0)
        check_number("genset.beta_gps", self.beta_gps, low=0.0)
        check_number("genset.power_max_kw", self.power_max_kw, low=0.0, open_low=True)
        for name in ("speed_min_radps", "speed_max_radps", "torque_min_nm", "torque_max_nm"):
            check_number(f"genset.{name}", getattr(self, name), low=0.0, nan_ok=True)

    def fuel_gps(self, power_kw: Any) -> Any:
        """alpha P_e + beta [g/s]."""
        return self.alpha_gps_per_kw * power_kw + self.beta_gps

    def derivatives(self, power_kw: Any) -> tuple[Any, Any]:
        """(d fuel / dP_e [g/s per kW], d^2 fuel / dP_e^2 [g/s per kW^2]) at ``power_kw``."""
        p = np.asarray(power_kw, dtype=float)
        return np.full_like(p, self.alpha_gps_per_kw), np.zeros_like(p)

    def with_fuel_factor(self, factor: float) -> AffineGenset:
        """This genset with its fuel rate times ``factor`` at every power (``config.deviations``)."""
        return replace(self, alpha_gps_per_kw=self.alpha_gps_per_kw * factor, beta_gps=self.beta_gps * factor)

    def affine(self) -> tuple[float, float] | None:
        """(alpha, beta) (the rule-based baselines' closed form; the QP asks :meth:`convex_fuel`)."""
        return self.alpha_gps_per_kw, self.beta_gps

    def convex_fuel(self) -> FuelModel:
        """The QP's fuel terms: exact, with the paper's constant coefficients."""
        return self._fuel_model

    @functools.cached_property
    def _fuel_model(self) -> FuelModel:  # made once: the controller asks at every linearisation
        return AffineFuel(self.alpha_gps_per_kw, self.beta_gps)

    def most_efficient_kw(self) -> float:
        """The power of least fuel per kJ: the maximum, for an affine map with idle fuel."""
        return self.power_max_kw

    def operating_point(self, power_kw: float) -> tuple[float, float]:
        """Engine speed [rad/s] and torque [N m] with w tau = P_e (see the paper's Engine)."""
        p = min(max(power_kw, 0.0), self.power_max_kw)
        if self.line_power_kw:
            w = float(np.interp(p, self.line_power_kw, self.line_speed_radps))
        else:
            w = max(self.speed_min_radps, self.speed_max_radps * math.sqrt(p / self.power_max_kw))
        tau = p * 1000.0 / w if w > 0 else 0.0
        return w, tau

    def casadi_fuel(self, ca: Any, power_kw: Any, tables: CasadiTables = INTERPOLANTS) -> Any:
        return self.fuel_gps(power_kw)


@dataclass(frozen=True, kw_only=True)
class PolynomialGenset:
    """sum_i c_i x^i with x = P_e / P_scale (coefficients lowest order first), on [0, P_max].

    Attributes
    ----------
    coefficients_gps : c_0, c_1, ... [g/s].
    power_scale_kw : P_scale [kW].
    power_max_kw : largest electric power [kW].
    """

    coefficients_gps: tuple[float, ...]
    power_scale_kw: float
    power_max_kw: float

    def __post_init__(self) -> None:
        check_positive("genset.power_scale_kw", self.power_scale_kw)
        check_positive("genset.power_max_kw", self.power_max_kw)
        if not self.coefficients_gps:
            raise ConfigError("genset.coefficients_gps: give at least one coefficient")
        check_values(self.coefficients_gps, "genset.coefficients_gps")
        d1 = np.polynomial.polynomial.polyder(self.coefficients_gps)
        object.__setattr__(self, "_d1", d1)
        object.__setattr__(self, "_d2", np.polynomial.polynomial.polyder(d1))
        p = np.linspace(0.0, self.power_max_kw, 201)
        fuel = self.fuel_gps(p)
        if np.any(fuel < 0):
            raise ConfigError(f"genset.coefficients_gps: negative fuel rate at {p[np.argmax(fuel < 0)]:.4g} kW")
        check_convex(p, fuel, "genset.coefficients_gps")

    def fuel_gps(self, power_kw: Any) -> Any:
        if isinstance(power_kw, float):  # Horner, as numpy's polyval
            x = power_kw / self.power_scale_kw
            out = 0.0
            for c in reversed(self.coefficients_gps):
                out = out * x + c
            return out
        x = np.asarray(power_kw, dtype=float) / self.power_scale_kw
        out = np.polynomial.polynomial.polyval(x, self.coefficients_gps)
        return float(out) if np.ndim(out) == 0 else out

    def derivatives(self, power_kw: Any) -> tuple[Any, Any]:
        x = np.asarray(power_kw, dtype=float) / self.power_scale_kw
        s = self.power_scale_kw
        return (_horner(x, self._d1) / s, _horner(x, self._d2) / s**2)  # type: ignore[attr-defined]

    def with_fuel_factor(self, factor: float) -> PolynomialGenset:
        """This genset with its fuel rate times ``factor`` at every power (``config.deviations``)."""
        return replace(self, coefficients_gps=tuple(c * factor for c in self.coefficients_gps))

    def affine(self) -> tuple[float, float] | None:
        return None

    def convex_fuel(self) -> FuelModel:
        """The QP's fuel terms to second order at the plan's engine power."""
        return self._fuel_model

    @functools.cached_property
    def _fuel_model(self) -> FuelModel:  # made once: the controller asks at every linearisation
        return LocalQuadraticFuel(self)

    def most_efficient_kw(self) -> float:
        p = np.linspace(self.power_max_kw / 400, self.power_max_kw, 400)
        return float(p[np.argmin(self.fuel_gps(p) / p)])

    def operating_point(self, power_kw: float) -> tuple[float, float]:
        return math.nan, math.nan

    def casadi_fuel(self, ca: Any, power_kw: Any, tables: CasadiTables = INTERPOLANTS) -> Any:
        x = power_kw / self.power_scale_kw
        out = 0
        for c in reversed(self.coefficients_gps):  # Horner
            out = out * x + c
        return out


@dataclass(frozen=True, kw_only=True)
class TabulatedGenset:
    """Fuel rate by linear interpolation over electric power, optionally with the engine's speed and torque
    along the line (NaN when not given).

    Attributes
    ----------
    fuel : fuel rate [g/s] against electric power [kW] (from 0 to the maximum).
    speed_radps, torque_nm : the engine on the line against the same powers (empty: unknown).
    """

    fuel: Table1D
    speed_radps: tuple[float, ...] = ()
    torque_nm: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        p = np.asarray(self.fuel.x)
        if p[0] != 0:
            raise ConfigError(f"genset.power_kw: row 1: the table must start at 0 kW (idle), got {p[0]!r}")
        check_values(self.fuel.y, "genset.fuel_gps", low=0.0)
        for name in ("speed_radps", "torque_nm"):
            values = getattr(self, name)
            if values and len(values) != len(p):
                raise ConfigError(f"genset.{name}: needs one value per power, got {len(values)} for {len(p)}")

    @property
    def power_max_kw(self) -> float:
        return float(self.fuel.x[-1])

    def fuel_gps(self, power_kw: Any) -> Any:
        return self.fuel(power_kw)

    def derivatives(self, power_kw: Any) -> tuple[Any, Any]:
        p = np.asarray(power_kw, dtype=float)
        x = np.asarray(self.fuel.x)
        slope = np.diff(self.fuel.y) / np.diff(x)
        i = np.clip(np.searchsorted(x, p, side="right") - 1, 0, slope.size - 1)
        return slope[i], np.zeros_like(p)

    def with_fuel_factor(self, factor: float) -> TabulatedGenset:
        """This genset with its fuel rate times ``factor`` at every power (``config.deviations``)."""
        return replace(self, fuel=Table1D(self.fuel.x, tuple(y * factor for y in self.fuel.y)))

    def affine(self) -> tuple[float, float] | None:
        return None

    def convex_fuel(self) -> FuelModel:
        """The QP's fuel terms to second order at the plan's engine power, on the table's lower convex hull (the
        table itself when it is convex)."""
        return self._fuel_model

    @functools.cached_property
    def _fuel_model(self) -> FuelModel:  # made once: the controller asks at every linearisation
        return LocalQuadraticFuel(self.convex_hull)

    @functools.cached_property
    def convex_hull(self) -> TabulatedGenset:
        """The table's lower convex hull as a genset (this genset when its table is convex)."""
        x, y = np.asarray(self.fuel.x), np.asarray(self.fuel.y)
        keep = lower_hull_indices(x, y)
        if len(keep) == len(x):
            return self
        return TabulatedGenset(fuel=Table1D(tuple(self.fuel.x[i] for i in keep), tuple(self.fuel.y[i] for i in keep)))

    @property
    def hull_gap_gps(self) -> float:
        """The largest amount by which the table burns more than its convex hull, at the table's powers [g/s]."""
        hull = self.convex_hull
        return float(np.max(np.asarray(self.fuel.y) - np.asarray(hull.fuel_gps(np.asarray(self.fuel.x)))))

    def most_efficient_kw(self) -> float:
        p = np.asarray(self.fuel.x[1:])
        return float(p[np.argmin(np.asarray(self.fuel.y[1:]) / p)])

    def operating_point(self, power_kw: float) -> tuple[float, float]:
        if not self.speed_radps:
            return math.nan, math.nan
        p = min(max(power_kw, 0.0), self.power_max_kw)
        return float(np.interp(p, self.fuel.x, self.speed_radps)), float(np.interp(p, self.fuel.x, self.torque_nm))

    def casadi_fuel(self, ca: Any, power_kw: Any, tables: CasadiTables = INTERPOLANTS) -> Any:
        return tables.line(ca, self.fuel, "genset_fuel")(power_kw)


class Genset(Protocol):
    """What every genset answers (the plant, the DP, the exact problem and the QP ask only this)."""

    power_max_kw: float

    def fuel_gps(self, power_kw: Any) -> Any: ...
    def derivatives(self, power_kw: Any) -> tuple[Any, Any]: ...
    def most_efficient_kw(self) -> float: ...
    def operating_point(self, power_kw: float) -> tuple[float, float]: ...
    def casadi_fuel(self, ca: Any, power_kw: Any, tables: CasadiTables = INTERPOLANTS) -> Any: ...
    def convex_fuel(self) -> FuelModel: ...
    def with_fuel_factor(self, factor: float) -> Genset: ...


def genset_from_engine_map(
    fuel_map: Table2D,
    generator_efficiency: Table2D | float,
    torque_max: Table1D,
    *,
    speed_idle_radps: float,
    points: int = 41,
    speed_samples: int = 400,
) -> TabulatedGenset:
    """The optimal operating line of an engine fuel map and a generator: for each electric power, the least fuel
    rate over engine speeds (the torque that gives that power at each speed, within the torque curve).

    Parameters
    ----------
    fuel_map : fuel rate [g/s] over engine speed [rad/s] and torque [N m].
    generator_efficiency : efficiency over the same speed and torque (the generator on the engine's shaft),
        or one number.
    torque_max : the engine's largest torque against speed [N m].
    speed_idle_radps : the lowest engine speed used [rad/s].

    Returns
    -------
    TabulatedGenset
        Fuel, speed and torque at ``points`` electric powers from 0 to the largest the line reaches.
    """
    w = np.linspace(max(speed_idle_radps, fuel_map.x[0]), fuel_map.x[-1], speed_samples)
    t_max = np.asarray(torque_max(w), dtype=float)

    def eff(ws: np.ndarray, ts: np.ndarray) -> np.ndarray:
        if isinstance(generator_efficiency, Table2D):
            return np.asarray(generator_efficiency(ws, ts), dtype=float)
        return np.full_like(ws, float(generator_efficiency))

    p_most = float(np.max(eff(w, t_max) * w * t_max / 1000.0))
    powers = np.linspace(0.0, p_most, points)
    fuel, speed, torque = [], [], []
    for p in powers:
        lo, hi = np.zeros_like(w), t_max.copy()  # bisection on torque: eta w T is increasing in T
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            short = eff(w, mid) * w * mid / 1000.0 < p
            lo, hi = np.where(short, mid, lo), np.where(short, hi, mid)
        tq = 0.5 * (lo + hi)
        reach = eff(w, t_max) * w * t_max / 1000.0 >= p - 1e-9
        f = np.where(reach, np.asarray(fuel_map(w, tq), dtype=float), np.inf)
        k = int(np.argmin(f))
        fuel.append(float(f[k]))
        speed.append(float(w[k]))
        torque.append(float(tq[k]))
    return TabulatedGenset(fuel=Table1D(tuple(powers), tuple(fuel)), speed_radps=tuple(speed), torque_nm=tuple(torque))
