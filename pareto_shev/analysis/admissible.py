"""Admissible runs: a run counts only when it drives the cycle.

A run is admissible when, within its group (one front),

* its RMS speed error is at most ``rms_above_best_mps`` above the group's best-tracking successful
  run (default 0.5 m/s: on UDDS about 0.56 m/s; on US06, which this powertrain cannot follow
  exactly, about 1.7 m/s), and at most ``rms_max_mps`` when that absolute bound is set;
* its |final position error| is at most ``final_position_error_fraction`` of the cycle's distance
  (default 1 %);
* its fallback steps are at most ``fallback_fraction`` of its steps (default 1 %).

Inadmissible runs stay in the results and the plots (marked), but are never non-dominated
(constraint domination, as in NSGA-II: every admissible run dominates every inadmissible one) and
never define a normalisation, a knee or a refinement.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class AdmissibleRule:
    """Thresholds of admissibility (see module docstring); None switches a bound off."""

    rms_above_best_mps: float | None = 0.5
    rms_max_mps: float | None = None
    final_position_error_fraction: float | None = 0.01
    fallback_fraction: float | None = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"admissible.{f.name}: must be a number >= 0, got {v!r}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AdmissibleRule:
        if not isinstance(data, Mapping):
            raise ConfigError(f"admissible: must be a table of thresholds, got {data!r}")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError(f"admissible.{key}: unknown field (known: {', '.join(sorted(known))})")
        return cls(**{k: (None if v == "none" else v) for k, v in data.items()})

    def to_dict(self) -> dict[str, float | None]:
        return asdict(self)


def admissible_mask(group: pd.DataFrame, rule: AdmissibleRule) -> np.ndarray:
    """True for the successful runs of one group that drive its cycle (see module docstring)."""
    ok = (group["status"] == "ok").to_numpy()
    if not ok.any():
        return ok
    rms = pd.to_numeric(group["rms_speed_error_mps"], errors="coerce").to_numpy(float)
    keep = ok & np.isfinite(rms)
    if rule.rms_above_best_mps is not None:
        keep &= rms <= np.nanmin(np.where(ok, rms, np.nan)) + rule.rms_above_best_mps + 1e-12
    if rule.rms_max_mps is not None:
        keep &= rms <= rule.rms_max_mps
    if rule.final_position_error_fraction is not None and {"distance_m", "final_position_error_m"} <= set(group):
        err = pd.to_numeric(group["final_position_error_m"], errors="coerce").to_numpy(float)
        cycle_m = pd.to_numeric(group["distance_m"], errors="coerce").to_numpy(float) - err  # s_d(T) - s(0)
        keep &= np.abs(err) <= rule.final_position_error_fraction * np.abs(cycle_m) + 1e-9
    if rule.fallback_fraction is not None and {"fallbacks", "steps"} <= set(group):
        fb = pd.to_numeric(group["fallbacks"], errors="coerce").to_numpy(float)
        steps = pd.to_numeric(group["steps"], errors="coerce").to_numpy(float)
        keep &= fb <= rule.fallback_fraction * steps + 1e-9
    return keep
