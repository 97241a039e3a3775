"""Engine-generator: operating line and linear fuel map (the paper's dm_f/dt = alpha P_e + beta)."""

from __future__ import annotations

import math

import numpy as np

from pareto_shev.config.parameters import Engine


def fuel_rate_gps(engine: Engine, power_kw: float | np.ndarray) -> float | np.ndarray:
    """alpha P_e + beta [g/s]; the engine idles (burns beta) at every instant, as in the paper."""
    return engine.fuel_alpha_gps_per_kw * power_kw + engine.fuel_beta_gps


def operating_point(engine: Engine, power_kw: float) -> tuple[float, float]:
    """Engine speed [rad/s] and torque [N m] on the operating line, with w tau = P_e.

    The default line is w = max(w_min, w_max sqrt(P/P_max)), which keeps both limits; a table
    (``operating_line_power_kw`` / ``operating_line_speed_radps``) replaces it by interpolation.
    """
    p = min(max(power_kw, 0.0), engine.power_max_kw)
    if engine.operating_line_power_kw:
        w = float(np.interp(p, engine.operating_line_power_kw, engine.operating_line_speed_radps))
    else:
        w = max(engine.speed_min_radps, engine.speed_max_radps * math.sqrt(p / engine.power_max_kw))
    tau = p * 1000.0 / w if w > 0 else 0.0
    return w, tau
