"""What the controller measures: the SOC and the speed with a scenario's ``[measurement]`` error
(``config.deviations.MeasurementError``).

The estimate at sample t is SOC(t) + bias + drift t / 3600 + noise_t, clipped to [0, 1]; the measured speed
v(t) + noise_t, clipped at 0 from below. The noise is drawn once per run from the seed (SOC noise first, then
speed), so that a run's estimates do not depend on anything but its scenario. The plant and the trajectory's
``soc`` and ``speed_mps`` stay true; the estimates are recorded beside them (``trajectory_columns``).
"""

from __future__ import annotations

import numpy as np

from pareto_shev.config.deviations import MeasurementError

ESTIMATE_COLUMNS = ("soc_estimate", "speed_estimate_mps")
"""The trajectory columns of what the controller measured (recorded where the measurement is not exact)."""


class Sensors:
    """The run's SOC and speed measurements over ``samples`` samples ``dt_s`` apart (see module docstring)."""

    def __init__(self, error: MeasurementError, samples: int, dt_s: float) -> None:
        self.exact = error.exact
        self.trajectory_columns: tuple[str, ...] = () if self.exact else ESTIMATE_COLUMNS
        if self.exact:
            return
        rng = np.random.default_rng(error.seed)
        t_h = np.arange(samples) * dt_s / 3600.0
        soc_noise = error.soc_noise_std * rng.standard_normal(samples)
        self._soc_error = error.soc_bias + error.soc_drift_per_h * t_h + soc_noise
        self._speed_noise = error.speed_noise_std_mps * rng.standard_normal(samples)

    def measure(self, t: int, soc: float, speed_mps: float) -> tuple[float, float]:
        """(SOC estimate, measured speed) at sample t for the true SOC and speed."""
        if self.exact:
            return soc, speed_mps
        return (
            min(max(soc + float(self._soc_error[t]), 0.0), 1.0),
            max(speed_mps + float(self._speed_noise[t]), 0.0),
        )
