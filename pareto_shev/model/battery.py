"""Battery: open-circuit voltage behind an internal resistance (the paper's model, exact)."""

from __future__ import annotations

import math

import numpy as np

from pareto_shev.config.parameters import Battery


def current_a(battery: Battery, power_kw: float) -> float:
    """I_b = (V_oc - sqrt(V_oc^2 - 4 R_b P_b)) / (2 R_b), P_b in kW, positive when discharging [A]."""
    v, r = battery.open_circuit_voltage_v, battery.resistance_ohm
    disc = v * v - 4.0 * r * power_kw * 1000.0
    if disc < 0:
        raise ValueError(f"battery power {power_kw!r} kW exceeds the maximum V_oc^2/(4 R_b)")
    # Rationalised form of the same root: no cancellation when P_b is small.
    return 2.0 * power_kw * 1000.0 / (v + math.sqrt(disc))


def current_a_vec(battery: Battery, power_kw: np.ndarray) -> np.ndarray:
    """Vectorised :func:`current_a`."""
    v, r = battery.open_circuit_voltage_v, battery.resistance_ohm
    p = np.asarray(power_kw, dtype=float) * 1000.0
    return 2.0 * p / (v + np.sqrt(v * v - 4.0 * r * p))


def current_derivative_a_per_kw(battery: Battery, power_kw: np.ndarray) -> np.ndarray:
    """dI_b/dP_b = 1000 / sqrt(V_oc^2 - 4 R_b P_b) [A/kW]."""
    v, r = battery.open_circuit_voltage_v, battery.resistance_ohm
    return 1000.0 / np.sqrt(v * v - 4.0 * r * np.asarray(power_kw, dtype=float) * 1000.0)


def power_kw(battery: Battery, current: float) -> float:
    """P_b = V_oc I - R_b I^2 (terminal power at current I) [kW]."""
    return battery.power_at_current_kw(current)


def next_soc(battery: Battery, soc: float, current: float, dt_s: float) -> float:
    """SOC+ = SOC - I_b dt / Q_b."""
    return soc - current * dt_s / battery.capacity_c


def current_bounds_a(battery: Battery, soc: float, dt_s: float) -> tuple[float, float]:
    """Current interval that respects the current box and keeps SOC+ inside the SOC box."""
    q = battery.capacity_c / dt_s
    lo = max(battery.current_min_a, (soc - battery.soc_max) * q)
    hi = min(battery.current_max_a, (soc - battery.soc_min) * q)
    return min(lo, 0.0), max(hi, 0.0)


def power_bounds_kw(battery: Battery, soc: float, dt_s: float) -> tuple[float, float]:
    """Battery power interval for one step (P_b is increasing in I below V_oc/(2 R_b))."""
    lo, hi = current_bounds_a(battery, soc, dt_s)
    return battery.power_at_current_kw(lo), battery.power_at_current_kw(hi)


def power_bounds_kw_vec(battery: Battery, soc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`power_bounds_kw` over an array of SOC values."""
    q = battery.capacity_c / dt_s
    lo = np.minimum(np.maximum(battery.current_min_a, (soc - battery.soc_max) * q), 0.0)
    hi = np.maximum(np.minimum(battery.current_max_a, (soc - battery.soc_min) * q), 0.0)
    return battery.power_at_current_kw(lo), battery.power_at_current_kw(hi)
