"""BLAST-Lite on daily duties, run by BLAST-Lite's own Python: JSON request on stdin, JSON figures on stdout.

BLAST-Lite 1.1.1 needs numpy < 2 (and its ``np.trapz``), so it lives in an environment of its own
(``make setup-life``); this script imports nothing of pareto_shev. Request::

    {"cell": "<class in blast.models>", "years": 10.0, "mode": "repeat" | "daily",
     "duties": [{"time_s": [...], "soc": [...], "temperature_c": [...]}, ...]}

``repeat``: BLAST-Lite's own repeated-duty path (``simulate_battery_life(..., is_constant_input=True)``: the
day's stressors and rates once, the states advanced day by day). ``daily``: the duty written out for every day of
the horizon and simulated as one long series (BLAST-Lite's general path, breakpoints by its rainflow count).
Figures at ``years`` x 365 days: remaining capacity ``q`` and the loss states summed by mechanism (``_t``:
calendar; ``EFC``: cycling), as fractions; the first day's depth of discharge and where the duty lies outside the
cell model's ``experimental_range`` (its depth of discharge and cycling temperature).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

DAY_S = 86400.0


def _parts(cell) -> dict[str, np.ndarray]:
    states = cell.states
    calendar = sum(np.asarray(v, float) for k, v in states.items() if k.startswith("qLoss") and k.endswith("_t"))
    calendar = calendar - sum(np.asarray(v, float) for k, v in states.items() if k.startswith("qGain"))
    cycling = sum(np.asarray(v, float) for k, v in states.items() if k.startswith("qLoss") and "EFC" in k)
    return {"q": np.asarray(cell.outputs["q"], float), "calendar": calendar, "cycling": cycling}


def _outside(cell, dod: float, temp_c: float) -> list[str]:
    """What of the duty lies outside the data the cell model was fitted on (``experimental_range``)."""
    known = getattr(cell, "experimental_range", {}) or {}
    out = []
    for name, value in (("dod", dod), ("cycling_temperature", temp_c)):
        span = known.get(name)
        if span and not min(span) - 1e-9 <= value <= max(span) + 1e-9:
            out.append(f"{name} {value:.3g} outside {min(span):g}..{max(span):g}")
    return out


def _simulate(models, cell_name: str, years: float, mode: str, duty: dict) -> dict:
    started = time.perf_counter()
    t = np.asarray(duty["time_s"], float)
    soc = np.asarray(duty["soc"], float)
    temp = np.asarray(duty["temperature_c"], float)
    cell = getattr(models, cell_name)()
    days = int(round(years * 365))
    if mode == "repeat":
        series = {"Time_s": t, "SOC": soc, "Temperature_C": temp}
        cell.simulate_battery_life(series, threshold_time=(days - 0.5) / 365, is_constant_input=True)
    else:
        n = int(round(t[-1] / DAY_S))
        reps = -(-days // n)
        series = {
            "Time_s": np.concatenate([t] + [t[1:] + d * n * DAY_S for d in range(1, reps)]),
            "SOC": np.concatenate([soc] + [soc[1:]] * (reps - 1)),
            "Temperature_C": np.concatenate([temp] + [temp[1:]] * (reps - 1)),
        }
        cell.simulate_battery_life(series)
    t_days = np.asarray(cell.stressors["t_days"], float)
    at = float(days)
    out = {k: float(np.interp(at, t_days, v)) for k, v in _parts(cell).items()}
    dod = float(np.max(soc) - np.min(soc))
    return {
        **out,
        "dod": dod,
        "outside": _outside(cell, dod, float(np.mean(temp))),
        "days": at,
        "simulated_days": float(t_days[-1]),
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    request = json.load(sys.stdin)
    from blast import models  # after reading: an import error is reported as such

    figures = [
        _simulate(models, request["cell"], float(request["years"]), request["mode"], duty) for duty in request["duties"]
    ]
    json.dump({"figures": figures}, sys.stdout)


if __name__ == "__main__":
    main()
