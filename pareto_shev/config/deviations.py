"""What the controller does not know: the plant's deviations from its model (``[plant]``) and the error of what it
measures (``[measurement]``).

Both are frozen dataclasses whose defaults are "none" (factors 1, offsets and spreads 0): a scenario without the
tables runs the controller's own model exactly, measured exactly, as before. The plant applies
:class:`PlantDeviations` to its copy of the powertrain only (``model.plant_truth``); the controller, its
calibration and its plan keep the nominal powertrain, and the KPI, the DP references and the audit judge the
plant's. :class:`MeasurementError` is what the controller sees of the SOC and the speed
(``simulation.measurement``); the plant and the trajectory's ``soc`` stay true.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pareto_shev.config.checks import check_non_negative, check_number, check_positive, check_seed
from pareto_shev.errors import ConfigError

FACTOR_MAX = 10.0
"""The largest factor a deviation takes: beyond it the plant is another vehicle, not a deviation [-]."""


@dataclass(frozen=True, kw_only=True)
class PlantDeviations:
    """The plant's deviations from the controller's powertrain (``[plant]``), all "none" by default.

    Attributes
    ----------
    mass_factor : the vehicle mass, in m u, the grade force and the rolling resistance (a coast-down road load's
        f0 scales with it; the rotating parts' inertial mass does not) [-].
    rolling_factor : the rolling resistance (f, or a coast-down's f0) [-].
    drag_factor : the aerodynamic drag (C_A, or a coast-down's f2) [-].
    aux_load_w : an auxiliary load added to the powertrain's own [W].
    grade_noise_std : the standard deviation of a seeded road grade the controller does not see, added to the
        cycle's (a stationary first-order process with correlation time ``grade_noise_time_s``) [-, rise/run].
    grade_noise_time_s : its correlation time [s].
    grade_file : a CSV file (columns ``time_s``, ``grade``) whose grade the plant drives instead of the cycle's
        (the controller sees the cycle's), interpolated at the steps; "" for none.
    motor_loss_factor : the motor's losses: its inefficiency 1 - eta scaled at every point of its map [-].
    genset_fuel_factor : the genset's fuel rate at every power [-].
    battery_resistance_factor : the pack's internal resistance at every SOC [-].
    battery_capacity_factor : the pack's charge capacity (an aged pack: < 1) [-].
    ocv_offset_v : added to the pack's open-circuit voltage at every SOC [V].
    seed : the seed of the grade noise.
    """

    mass_factor: float = 1.0
    rolling_factor: float = 1.0
    drag_factor: float = 1.0
    aux_load_w: float = 0.0
    grade_noise_std: float = 0.0
    grade_noise_time_s: float = 60.0
    grade_file: str = ""
    motor_loss_factor: float = 1.0
    genset_fuel_factor: float = 1.0
    battery_resistance_factor: float = 1.0
    battery_capacity_factor: float = 1.0
    ocv_offset_v: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mass_factor", "battery_capacity_factor", "genset_fuel_factor"):
            check_number(f"plant.{name}", getattr(self, name), low=0.0, high=FACTOR_MAX, open_low=True)
        for name in ("rolling_factor", "drag_factor", "motor_loss_factor", "battery_resistance_factor"):
            check_number(f"plant.{name}", getattr(self, name), low=0.0, high=FACTOR_MAX)
        check_non_negative("plant.aux_load_w", self.aux_load_w)
        check_number("plant.grade_noise_std", self.grade_noise_std, low=0.0, high=0.5)
        check_positive("plant.grade_noise_time_s", self.grade_noise_time_s)
        check_number("plant.ocv_offset_v", self.ocv_offset_v)
        check_seed("plant.seed", self.seed)
        if not isinstance(self.grade_file, str):
            raise ConfigError(f"plant.grade_file: must be a CSV path or empty, got {self.grade_file!r}")
        if self.grade_file and self.grade_noise_std > 0:
            raise ConfigError("plant.grade_file: give a grade file or grade_noise_std, not both")

    @property
    def nominal(self) -> bool:
        """Whether the plant is the controller's model exactly (every field at its default)."""
        if self.grade_noise_std > 0:
            return False
        return dataclasses.replace(self, seed=0, grade_noise_time_s=PlantDeviations.grade_noise_time_s) == _NO_DEVIATION


@dataclass(frozen=True, kw_only=True)
class MeasurementError:
    """The error of what the controller measures (``[measurement]``), none by default.

    Attributes
    ----------
    soc_bias : a constant error of the SOC estimate [-] (0.02: the estimate reads 2 points high).
    soc_noise_std : the standard deviation of its white noise, drawn per step [-].
    soc_drift_per_h : an error growing with time [1/h].
    speed_noise_std_mps : the standard deviation of the measured speed's white noise [m/s].
    seed : the seed of the noise.

    The estimate is clipped to [0, 1] (a battery management system never reports outside it), the measured speed at
    0 from below.
    """

    soc_bias: float = 0.0
    soc_noise_std: float = 0.0
    soc_drift_per_h: float = 0.0
    speed_noise_std_mps: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_number("measurement.soc_bias", self.soc_bias, low=-0.5, high=0.5)
        check_number("measurement.soc_noise_std", self.soc_noise_std, low=0.0, high=0.5)
        check_number("measurement.soc_drift_per_h", self.soc_drift_per_h, low=-1.0, high=1.0)
        check_number("measurement.speed_noise_std_mps", self.speed_noise_std_mps, low=0.0, high=10.0)
        check_seed("measurement.seed", self.seed)

    @property
    def exact(self) -> bool:
        """Whether the controller measures exactly (every field at its default but the seed)."""
        return dataclasses.replace(self, seed=0) == MeasurementError()


_NO_DEVIATION = PlantDeviations()
