"""The plant's truth where it differs from the controller's model: its powertrain and the grade it drives.

:func:`plant_powertrain` applies a scenario's ``[plant]`` deviations (``config.deviations``) to a powertrain, each
through the component's own method (``RoadLoad.scaled``, ``Motor.with_loss_factor``, ``Genset.with_fuel_factor``,
``BatteryModel.deviated``), so that every consumer of a powertrain (the plant, the DP, the audit) reads the truth
the same way. :func:`plant_grade` is the grade the plant drives: the cycle's, a seeded grade added to it, or a
file's; the controller keeps seeing the cycle's.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.config.deviations import PlantDeviations
from pareto_shev.errors import ConfigError
from pareto_shev.model.powertrain import Powertrain

GRADE_MAX = 0.5
"""The steepest grade a grade file may give [-, rise/run] (50 %: beyond any road)."""


def plant_powertrain(pt: Powertrain, dev: PlantDeviations) -> Powertrain:
    """The powertrain the plant drives: ``pt`` with the deviations applied (``pt`` itself when there are none).

    Raises
    ------
    ConfigError
        Naming the deviation when it makes a component impossible (a loss factor that leaves no efficiency, a
        resistance at which the current limit is beyond the pack's maximum-power current).
    """
    if dev.nominal:
        return pt
    road_load = _apply(
        "plant.mass_factor", lambda: pt.road_load.scaled(dev.mass_factor, dev.rolling_factor, dev.drag_factor)
    )
    motor = _apply("plant.motor_loss_factor", lambda: pt.motor.with_loss_factor(dev.motor_loss_factor))
    genset = _apply("plant.genset_fuel_factor", lambda: pt.genset.with_fuel_factor(dev.genset_fuel_factor))
    battery = _apply(
        "plant.battery_resistance_factor",
        lambda: pt.battery.deviated(dev.battery_resistance_factor, dev.battery_capacity_factor, dev.ocv_offset_v),
    )
    return dataclasses.replace(
        pt,
        road_load=road_load,
        motor=motor,
        genset=genset,
        battery=battery,
        aux_load_w=pt.aux_load_w + dev.aux_load_w,
    )


def _apply(field: str, build):  # noqa: ANN001, ANN202 - a thunk and what it builds
    try:
        return build()
    except ConfigError as exc:
        raise ConfigError(f"{field}: the deviated plant is not a powertrain ({exc})") from None


def plant_grade(cycle_grade: np.ndarray, dt_s: float, dev: PlantDeviations) -> np.ndarray:
    """The grade the plant drives at each sample [-]: the cycle's (the same array when the deviations leave it), plus a
    seeded first-order process of standard deviation ``grade_noise_std`` and correlation time ``grade_noise_time_s``
    (stationary from the first sample), or a grade file's, interpolated at the samples."""
    if dev.grade_file:
        return grade_from_file(dev.grade_file, len(cycle_grade), dt_s)
    if dev.grade_noise_std <= 0:
        return cycle_grade
    rng = np.random.default_rng(dev.seed)
    shocks = rng.standard_normal(len(cycle_grade))
    phi = math.exp(-dt_s / dev.grade_noise_time_s)
    scale = math.sqrt(1.0 - phi * phi)
    noise = np.empty(len(cycle_grade))
    noise[0] = shocks[0]
    for k in range(1, len(noise)):
        noise[k] = phi * noise[k - 1] + scale * shocks[k]
    return cycle_grade + dev.grade_noise_std * noise


def grade_from_file(path: str, samples: int, dt_s: float) -> np.ndarray:
    """A grade file's grade (columns ``time_s`` and ``grade``) at t = 0, dt, ...: linear between its rows, its last
    row held beyond its end."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"plant.grade_file: file not found: {path!r}")
    try:
        df = pd.read_csv(p)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ConfigError(f"plant.grade_file: {path}: cannot be read as CSV ({str(exc).splitlines()[0]})") from None
    missing = [c for c in ("time_s", "grade") if c not in df.columns]
    if missing:
        raise ConfigError(f"plant.grade_file: {path}: needs columns time_s and grade (missing {', '.join(missing)})")
    time = pd.to_numeric(df["time_s"], errors="coerce").to_numpy(float)
    grade = pd.to_numeric(df["grade"], errors="coerce").to_numpy(float)
    bad = np.flatnonzero(~np.isfinite(time) | ~np.isfinite(grade) | (np.abs(grade) > GRADE_MAX))
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            f"plant.grade_file: {path}: row {i + 2}: needs a finite time and a grade within +-{GRADE_MAX:g}, "
            f"got {df['time_s'].iloc[i]!r}, {df['grade'].iloc[i]!r}"
        )
    if time.size == 0 or np.any(np.diff(time) <= 0):
        raise ConfigError(f"plant.grade_file: {path}: time_s must rise from row to row")
    return np.interp(np.arange(samples) * dt_s, time, grade)
