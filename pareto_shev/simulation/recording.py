"""The trajectory table every controller's run is recorded in (closed loop and baselines alike).

One row per sample t = 0..T: the state at t and the input applied over [t, t + dt) (the last row
has no input: NaN).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pareto_shev.model.plant import PlantState, StepRecord

TRAJECTORY_COLUMNS = (
    "time_s",
    "ref_position_m",
    "ref_speed_mps",
    "position_m",
    "speed_mps",
    "accel_mps2",
    "power_request_kw",
    "engine_power_kw",
    "battery_power_kw",
    "brake_power_kw",
    "battery_current_a",
    "soc",
    "fuel_rate_gps",
    "engine_speed_radps",
    "engine_torque_nm",
    "alpha1",
    "alpha2",
    "alpha3",
    "solve_time_s",
    "solver_status",
    "wheel_power_kw",
    "motor_power_kw",
    "accel_cmd_mps2",
    "grade",
    "sqp_iterations",
    "fallback",
    "accel_cut",
    "engine_on",
    "engine_start",
    "engine_forced_start",
    "start_fuel_g",
)

PLANT_RECORD_COLUMNS = (
    "accel_mps2",
    "power_request_kw",
    "engine_power_kw",
    "battery_power_kw",
    "brake_power_kw",
    "battery_current_a",
    "fuel_rate_gps",
    "engine_speed_radps",
    "engine_torque_nm",
    "wheel_power_kw",
    "motor_power_kw",
    "accel_cut",
    "engine_on",
    "engine_start",
    "engine_forced_start",
    "start_fuel_g",
)
"""Trajectory columns copied from the plant's StepRecord of the same name."""

_COL = {name: i for i, name in enumerate(TRAJECTORY_COLUMNS)}
_PLANT_IDX = tuple((_COL[name], name) for name in PLANT_RECORD_COLUMNS)
_STATE_IDX = tuple(
    _COL[k] for k in ("time_s", "ref_position_m", "ref_speed_mps", "position_m", "speed_mps", "soc", "grade")
)
_STEP_IDX = tuple(_COL[k] for k in ("accel_cmd_mps2", "solve_time_s", "sqp_iterations", "fallback"))
_WEIGHT_IDX = (_COL["alpha1"], _COL["alpha2"], _COL["alpha3"])


def trajectory_frame(rows: np.ndarray, statuses: list[str], extra_columns: tuple[str, ...] = ()) -> pd.DataFrame:
    """The trajectory table from its numeric rows (``TRAJECTORY_COLUMNS`` order, then ``extra_columns``) and solver
    statuses."""
    traj = pd.DataFrame(rows, columns=[*TRAJECTORY_COLUMNS, *extra_columns])
    traj["solver_status"] = statuses[: len(traj)]
    for name in ("fallback", "accel_cut", "engine_on", "engine_start", "engine_forced_start"):
        traj[name] = traj[name].map(lambda x: bool(x) if not math.isnan(x) else pd.NA).astype("boolean")
    traj["sqp_iterations"] = traj["sqp_iterations"].astype("Int64")
    return traj


class TrajectoryRecorder:
    """Fills the rows of one run, preallocated for ``steps`` steps (``steps + 1`` samples); ``extra_columns``: the
    StepRecord fields a component records beyond ``TRAJECTORY_COLUMNS`` (a genset response's P_avail), after
    them; ``measured_columns``: what the controller measured at each sample where it differs from the truth
    (``simulation.measurement``), last."""

    def __init__(self, steps: int, extra_columns: tuple[str, ...] = (), measured_columns: tuple[str, ...] = ()) -> None:
        width = len(TRAJECTORY_COLUMNS) + len(extra_columns) + len(measured_columns)
        self.rows = np.full((steps + 1, width), np.nan)
        self.statuses: list[str] = []
        self.extra_columns = tuple(extra_columns) + tuple(measured_columns)
        self._extra = tuple((len(TRAJECTORY_COLUMNS) + i, name) for i, name in enumerate(extra_columns))
        self._measured = len(TRAJECTORY_COLUMNS) + len(extra_columns)
        self._n_measured = len(measured_columns)

    def measured(self, t: int, values: tuple[float, ...]) -> None:
        """What the controller measured at sample t (``measured_columns``' order; nothing when there are none)."""
        if self._n_measured:
            self.rows[t, self._measured : self._measured + self._n_measured] = values

    def state(
        self, t: int, time_s: float, ref_position_m: float, ref_speed_mps: float, state: PlantState, grade: float
    ) -> None:
        """The state at sample t and its reference."""
        r = self.rows[t]
        values = (time_s, ref_position_m, ref_speed_mps, state.position_m, state.speed_mps, state.soc, grade)
        for i, v in zip(_STATE_IDX, values):
            r[i] = v

    def step(
        self,
        t: int,
        record: StepRecord,
        *,
        accel_cmd_mps2: float,
        status: str,
        solve_time_s: float = 0.0,
        iterations: int = 0,
        fallback: bool = False,
        weights: tuple[float, float, float] | None = None,
    ) -> None:
        """The input applied over [t, t + dt): what the plant did and how the controller decided it."""
        r = self.rows[t]
        for i, name in _PLANT_IDX:
            r[i] = getattr(record, name)
        for i, name in self._extra:
            r[i] = getattr(record, name)
        for i, v in zip(_STEP_IDX, (accel_cmd_mps2, solve_time_s, iterations, fallback)):
            r[i] = v
        if weights is not None:
            for i, v in zip(_WEIGHT_IDX, weights):
                r[i] = v
        self.statuses.append(status)

    def end(self, t: int, status: str = "") -> None:
        """Close the run at sample t (the last row: no input); rows after it are dropped."""
        self.statuses.append(status)
        self.rows = self.rows[: t + 1]

    def frame(self) -> pd.DataFrame:
        return trajectory_frame(self.rows, self.statuses, self.extra_columns)
