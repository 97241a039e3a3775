"""Longitudinal vehicle: traction force and wheel power over one sampling step.

Kinematics follow the paper (Euler): s+ = s + dt v, v+ = v + dt u, with u the acceleration.
The wheel power over a step is F_t v_p, where v_p is the speed the power is evaluated at:
the step midpoint (v + v+)/2 by default, which makes the kinetic-energy balance exact
(F_t v_p dt = m (v+^2 - v^2)/2 + resistive work), or the step start v (the paper's P = F v).
"""

from __future__ import annotations

import math

import numpy as np

from pareto_shev.config.parameters import Vehicle


def speed_factor(wheel_power_speed: str, dt_s: float) -> float:
    """kappa in v_p = v + kappa u: dt/2 for the midpoint rule, 0 for the step start."""
    return 0.5 * dt_s if wheel_power_speed == "midpoint" else 0.0


def resistance_force_n(vehicle: Vehicle, grade: float | np.ndarray) -> float | np.ndarray:
    """Rolling and grade force m g (f cos(theta) + sin(theta)), theta = atan(grade) [N]."""
    theta = np.arctan(grade)
    return vehicle.mass_kg * vehicle.gravity_mps2 * (vehicle.rolling_coeff * np.cos(theta) + np.sin(theta))


def resistance_scalar_n(vehicle: Vehicle, grade: float) -> float:
    """:func:`resistance_force_n` for one grade (scalar, fast)."""
    theta = math.atan(grade)
    return vehicle.mass_kg * vehicle.gravity_mps2 * (vehicle.rolling_coeff * math.cos(theta) + math.sin(theta))


def traction_force_n(vehicle: Vehicle, accel: float, speed: float, grade: float, kappa: float) -> float:
    """F_t = m u + C_A v_p^2 + m g (f cos(theta) + sin(theta)) for one step [N] (scalar, fast)."""
    vp = speed + kappa * accel
    theta = math.atan(grade)
    return (
        vehicle.mass_kg * accel
        + vehicle.drag_coeff_n_per_mps2 * vp * vp
        + vehicle.mass_kg * vehicle.gravity_mps2 * (vehicle.rolling_coeff * math.cos(theta) + math.sin(theta))
    )


def wheel_power_w(vehicle: Vehicle, accel: float, speed: float, grade: float, kappa: float) -> float:
    """P_w = F_t v_p over one step [W] (scalar)."""
    return traction_force_n(vehicle, accel, speed, grade, kappa) * (speed + kappa * accel)


def wheel_power_and_gradient(
    vehicle: Vehicle, accel: np.ndarray, speed: np.ndarray, resistance_n: np.ndarray, kappa: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Wheel power, traction force and their partial derivatives, vectorised.

    Returns
    -------
    power_w, dpower_daccel, dpower_dspeed, force_n, dforce_daccel, dforce_dspeed
    """
    m, ca = vehicle.mass_kg, vehicle.drag_coeff_n_per_mps2
    vp = speed + kappa * accel
    force = m * accel + ca * vp * vp + resistance_n
    df_du = m + 2.0 * ca * vp * kappa
    df_dv = 2.0 * ca * vp
    power = force * vp
    dp_du = df_du * vp + force * kappa
    dp_dv = df_dv * vp + force
    return power, dp_du, dp_dv, force, df_du, df_dv
