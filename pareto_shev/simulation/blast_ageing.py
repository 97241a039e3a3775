"""A run's battery ageing over years by BLAST-Lite: the run's SOC as a daily duty, BLAST-Lite in its own Python.

The duty (:func:`daily_duty`): ``trips_per_day`` trips evenly spaced over 24 h, each the run's SOC trace from its
initial SOC; between trips the pack rests at the trip's final SOC and is back at the initial SOC when the next
trip starts (a charge-sustaining run ends where it began, so that step is small; what brings the pack back is
not modelled). The temperature is the ageing model's ambient all day. BLAST-Lite 1.1.1 needs numpy < 2, so it
runs in an environment of its own (``make setup-life``) through ``simulation/blast_worker.py``;
:func:`blast_python` finds it.
"""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.errors import ConfigError, ParetoShevError
from pareto_shev.model.components.battery_ageing import SECONDS_PER_DAY, BlastAgeing

BLAST_PYTHON_ENV = "PARETO_SHEV_BLAST_PYTHON"
"""The environment variable that names BLAST-Lite's Python (else ``.venv-blast/bin/python``)."""

WORKER = Path(__file__).with_name("blast_worker.py")
MODES = ("repeat", "daily")
"""``repeat``: BLAST-Lite's repeated-duty path (fast, the default); ``daily``: every day written out (slow, the
check)."""


class BlastError(ParetoShevError):
    """BLAST-Lite could not be found or failed on a duty."""


@dataclass(frozen=True)
class AgeingFigures:
    """What BLAST-Lite says of a duty after the ageing model's years.

    Attributes
    ----------
    capacity_remaining_pct : the cell's capacity left, of new [%].
    calendar_loss_pct : capacity lost by time (BLAST-Lite's calendar loss states) [% of new].
    cycling_loss_pct : capacity lost by charge throughput (its cycling and break-in states) [% of new].
    seconds : BLAST-Lite's time on the duty [s].
    duty_dod : the daily duty's depth of discharge, max - min of its SOC [-].
    outside_data : what of the duty lies outside the data the cell model was fitted on (its
        ``experimental_range``: depth of discharge, cycling temperature), "; "-separated; empty when nothing.
    """

    capacity_remaining_pct: float
    calendar_loss_pct: float
    cycling_loss_pct: float
    seconds: float
    duty_dod: float = float("nan")
    outside_data: str = ""


def daily_duty(time_s: np.ndarray, soc: np.ndarray, ageing: BlastAgeing) -> pd.DataFrame:
    """One day of use from a run's trajectory times ``time_s`` [s] and SOC ``soc`` [-] (see module docstring):
    columns ``time_s`` (0 .. 86400), ``soc`` and ``temperature_c``; the last row is the next day's first.

    Raises
    ------
    ConfigError
        When ``trips_per_day`` trips of the run's length do not fit in a day with a rest between them.
    """
    t = np.asarray(time_s, float) - float(time_s[0])
    s = np.asarray(soc, float)
    spacing = SECONDS_PER_DAY / ageing.trips_per_day
    if not t[-1] + 1.0 < spacing:
        raise ConfigError(
            f"battery.life.trips_per_day: {ageing.trips_per_day} trips of {t[-1]:g} s do not fit in a day with a "
            "rest between them"
        )
    times, socs = [], []
    for j in range(ageing.trips_per_day):
        times += [j * spacing + t, [(j + 1) * spacing - 1.0]]
        socs += [s, [s[-1]]]
    times.append([SECONDS_PER_DAY])
    socs.append([s[0]])
    day_t, day_soc = np.concatenate(times), np.concatenate(socs)
    return pd.DataFrame(
        {"time_s": day_t, "soc": day_soc, "temperature_c": np.full(day_t.size, ageing.ambient_temperature_c)}
    )


def blast_python() -> Path:
    """BLAST-Lite's Python: ``$PARETO_SHEV_BLAST_PYTHON``, else ``.venv-blast/bin/python`` here or in the project.

    Raises
    ------
    BlastError
        When none exists.
    """
    named = os.environ.get(BLAST_PYTHON_ENV)
    if named:
        if not Path(named).is_file():
            raise BlastError(f"{BLAST_PYTHON_ENV}: no such file {named!r}")
        return Path(named)
    for root in (Path.cwd(), Path(__file__).resolve().parents[2]):
        candidate = root / ".venv-blast" / "bin" / "python"
        if candidate.is_file():
            return candidate
    raise BlastError(
        "BLAST-Lite: no environment with blast-lite found: run `make setup-life` (its numpy < 2 needs an "
        f"environment of its own) or set {BLAST_PYTHON_ENV}"
    )


def blast_ageing(ageing: BlastAgeing, duties: list[pd.DataFrame], *, mode: str = "repeat") -> list[AgeingFigures]:
    """BLAST-Lite's figures for each daily duty (:func:`daily_duty`) after ``ageing.years``, in one call of its
    Python.

    Raises
    ------
    BlastError
        When BLAST-Lite is not found, fails, or answers with something else than one figure a duty.
    """
    if mode not in MODES:
        raise ConfigError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
    request = {
        "cell": ageing.cell,
        "years": ageing.years,
        "mode": mode,
        "duties": [{c: d[c].tolist() for c in ("time_s", "soc", "temperature_c")} for d in duties],
    }
    proc = subprocess.run(
        [str(blast_python()), str(WORKER)], input=json.dumps(request), capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        raise BlastError(f"BLAST-Lite ({ageing.model_name}) failed: {last}")
    figures = json.loads(proc.stdout)["figures"]
    if len(figures) != len(duties):
        raise BlastError(f"BLAST-Lite answered {len(figures)} figures for {len(duties)} duties")
    return [
        AgeingFigures(
            capacity_remaining_pct=100.0 * f["q"],
            calendar_loss_pct=100.0 * f["calendar"],
            cycling_loss_pct=100.0 * f["cycling"],
            seconds=f["seconds"],
            duty_dod=f["dod"],
            outside_data="; ".join(f["outside"]),
        )
        for f in figures
    ]
