"""Driving cycles: the shipped standard cycles, user CSV files, and the reference x_d they define."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.errors import CycleError

SHIPPED_CYCLES = ("udds", "hwfet", "us06", "wltc3b")
MAX_CYCLE_FILE_BYTES = 20 * 1024 * 1024
"""A cycle file larger than this is refused before it is read (a 1 Hz trace of a day is 2 MB)."""
MAX_CYCLE_COLUMNS = 64
"""A cycle file whose header has more columns than this is refused before its rows are read."""


@dataclass(frozen=True, eq=False)
class Cycle:
    """A speed trace sampled every ``dt_s`` seconds.

    Attributes
    ----------
    name : cycle name (file stem for user files).
    dt_s : sample period [s].
    speed_mps : speed at t = 0, dt, ..., T dt [m/s].
    grade : road slope as rise over run at each sample [-].
    """

    name: str
    dt_s: float
    speed_mps: np.ndarray
    grade: np.ndarray

    @property
    def steps(self) -> int:
        """Number of control steps T (the trace has T + 1 samples)."""
        return len(self.speed_mps) - 1

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(len(self.speed_mps)) * self.dt_s

    @functools.cached_property
    def ref_position_m(self) -> np.ndarray:
        """s_d(0) = 0, s_d(t+1) = s_d(t) + dt v_d(t): Euler-consistent, zero error for a perfect tracker.

        Cached: the controller reads one sample of it every step.
        """
        return np.concatenate(([0.0], np.cumsum(self.speed_mps[:-1]) * self.dt_s))

    def truncated(self, duration_s: float) -> Cycle:
        """The first ``duration_s`` seconds (all of it when 0 or longer than the cycle)."""
        if duration_s <= 0:
            return self
        n = int(math.floor(duration_s / self.dt_s + 1e-9)) + 1
        n = max(2, min(n, len(self.speed_mps)))
        return Cycle(self.name, self.dt_s, self.speed_mps[:n].copy(), self.grade[:n].copy())

    def resampled(self, dt_s: float) -> Cycle:
        """Linear interpolation onto a ``dt_s`` grid (no-op when the period already matches)."""
        if math.isclose(dt_s, self.dt_s, rel_tol=1e-9):
            return self
        t_end = self.time_s[-1]
        t_new = np.arange(0.0, t_end + 1e-9, dt_s)
        return Cycle(
            self.name,
            dt_s,
            np.interp(t_new, self.time_s, self.speed_mps),
            np.interp(t_new, self.time_s, self.grade),
        )

    def reference_window(self, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference speed and grade at t, ..., t + horizon, the last sample held past the end."""
        idx = np.minimum(np.arange(t, t + horizon + 1), self.steps)
        return self.speed_mps[idx], self.grade[idx]


def _validate_frame(df: pd.DataFrame, source: str) -> tuple[float, np.ndarray, np.ndarray]:
    for col in ("time_s", "speed_mps"):
        if col not in df.columns:
            raise CycleError(f"cycle {source}: missing column {col!r} (columns: {', '.join(map(str, df.columns))})")
    if len(df) < 2:
        raise CycleError(f"cycle {source}: needs at least 2 rows, got {len(df)}")
    cols = ["time_s", "speed_mps"] + (["grade"] if "grade" in df.columns else [])
    values = {}
    for col in cols:
        numeric = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(numeric))
        if bad.size:
            row = int(bad[0])
            raise CycleError(
                f"cycle {source}: row {row + 1}: column {col!r} is not a finite number ({df[col].iloc[row]!r})"
            )
        values[col] = numeric
    t, v = values["time_s"], values["speed_mps"]
    grade = values.get("grade", np.zeros_like(v))
    neg = np.flatnonzero(v < 0)
    if neg.size:
        raise CycleError(f"cycle {source}: row {int(neg[0]) + 1}: negative speed_mps {v[neg[0]]!r}")
    if t[0] != 0:
        raise CycleError(f"cycle {source}: row 1: time_s must start at 0, got {t[0]!r}")
    dts = np.diff(t)
    nonpos = np.flatnonzero(dts <= 0)
    if nonpos.size:
        raise CycleError(f"cycle {source}: row {int(nonpos[0]) + 2}: time_s does not increase ({t[nonpos[0] + 1]!r})")
    dt = float(dts[0])
    uneven = np.flatnonzero(np.abs(dts - dt) > 1e-6 * max(dt, 1.0))
    if uneven.size:
        row = int(uneven[0]) + 2
        raise CycleError(f"cycle {source}: row {row}: time_s is not uniform (step {dts[uneven[0]]!r}, expected {dt!r})")
    if np.any(np.abs(grade) > 1):
        row = int(np.flatnonzero(np.abs(grade) > 1)[0])
        raise CycleError(f"cycle {source}: row {row + 1}: grade {grade[row]!r} is not a slope in [-1, 1]")
    return dt, v, grade


def _check_size(path: Path) -> None:
    """Refuse a file too large, or with too wide a header, before pandas reads it."""
    size = path.stat().st_size
    if size > MAX_CYCLE_FILE_BYTES:
        raise CycleError(f"cycle {path}: {size} bytes, more than the {MAX_CYCLE_FILE_BYTES} a cycle file may have")
    with path.open("rb") as fh:
        header = fh.readline(64 * 1024)
    complete = header.endswith(b"\n") or len(header) < 64 * 1024
    columns = header.count(b",") + 1
    if columns > MAX_CYCLE_COLUMNS:
        least = "" if complete else "at least "
        raise CycleError(f"cycle {path}: row 1: {least}{columns} columns, more than the {MAX_CYCLE_COLUMNS} allowed")
    if not complete:
        raise CycleError(f"cycle {path}: row 1: the header is longer than 64 KiB")


def check_speed_limit(cycle: Cycle, speed_max_mps: float) -> None:
    """Refuse a cycle that asks more speed than the vehicle may drive, naming the first such row.

    Raises
    ------
    CycleError
        ``row`` counts as in the file (row 1 is the first sample, after the header).
    """
    over = np.flatnonzero(cycle.speed_mps > speed_max_mps)
    if over.size:
        i = int(over[0])
        raise CycleError(
            f"cycle {cycle.name}: row {i + 1}: speed_mps {cycle.speed_mps[i]:g} exceeds the powertrain's top speed "
            f"(vehicle.speed_max_mps) {speed_max_mps:g} ({over.size} samples do); set drive_overspeed_cycle = true "
            "to drive it anyway "
            "(the vehicle then lags, and the audit flags it)"
        )


def cycle_from_frame(df: pd.DataFrame, name: str) -> Cycle:
    """Validate a frame with ``time_s``, ``speed_mps`` and optional ``grade`` and make a Cycle."""
    dt, v, grade = _validate_frame(df, name)
    return Cycle(name, dt, v, grade)


def load_cycle(name_or_path: str | Path) -> Cycle:
    """A shipped cycle by name (case-insensitive) or a user CSV by path.

    Raises
    ------
    CycleError
        Unknown name, missing file, or a file that fails validation (the row is named).
    """
    key = str(name_or_path)
    if key.lower() in SHIPPED_CYCLES:
        ref = resources.files("pareto_shev.model") / "cycle_data" / f"{key.lower()}.csv"
        with resources.as_file(ref) as p:
            return cycle_from_frame(pd.read_csv(p), key.lower())
    path = Path(key)
    if not path.is_file():
        raise CycleError(
            f"cycle: {key!r} is neither a shipped cycle ({', '.join(SHIPPED_CYCLES)}) nor an existing CSV file"
        )
    _check_size(path)
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise CycleError(f"cycle {path}: cannot be read as CSV ({str(exc).splitlines()[0]})") from None
    return cycle_from_frame(df, path.stem)
