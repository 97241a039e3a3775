"""Longitudinal vehicle: traction force and wheel power over one sampling step, on any road load.

Kinematics follow the paper (Euler): s+ = s + dt v, v+ = v + dt u, with u the acceleration.
The wheel power over a step is F_t v_p, where v_p is the speed the power is evaluated at:
the step midpoint (v + v+)/2 by default, which makes the kinetic-energy balance exact
(F_t v_p dt = m (v+^2 - v^2)/2 + resistive work), or the step start v (the paper's P = F v).
F_t = m u + c2 v_p^2 + c1 v_p + c0(grade) (``model.components.road_load``).
"""

from __future__ import annotations

import numpy as np

from pareto_shev.model.components.road_load import RoadLoad, road_force_n


def speed_factor(wheel_power_speed: str, dt_s: float) -> float:
    """kappa in v_p = v + kappa u: dt/2 for the midpoint rule, 0 for the step start."""
    return 0.5 * dt_s if wheel_power_speed == "midpoint" else 0.0


def traction_force_n(road_load: RoadLoad, accel: float, speed: float, grade: float, kappa: float) -> float:
    """F_t = m u + c2 v_p^2 + c1 v_p + c0 for one step [N] (scalar, fast)."""
    return road_force_n(road_load, accel, speed + kappa * accel, road_load.constant_n(grade))


def wheel_power_and_gradient(
    road_load: RoadLoad, accel: np.ndarray, speed: np.ndarray, constant_n: np.ndarray, kappa: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Wheel power, traction force and their partial derivatives, vectorised (``constant_n`` is c0 per step).

    Returns
    -------
    power_w, dpower_daccel, dpower_dspeed, force_n, dforce_daccel, dforce_dspeed
    """
    m, c2, c1 = road_load.inertial_mass_kg, road_load.quadratic_n_per_mps2, road_load.linear_n_per_mps
    vp = speed + kappa * accel
    force = road_force_n(road_load, accel, vp, constant_n)
    df_du = m + 2.0 * c2 * vp * kappa + c1 * kappa
    df_dv = 2.0 * c2 * vp + c1
    power = force * vp
    dp_du = df_du * vp + force * kappa
    dp_dv = df_dv * vp + force
    return power, dp_du, dp_dv, force, df_du, df_dv
