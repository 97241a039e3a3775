"""Fronts of a results table: non-dominated runs per (group, cycle), ranks, the knee and summary stats.

Pure functions on pandas tables (no files): the sweep engine, the baselines study, the schedule
fit and the report all find the knee here, once.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule, admissible_mask
from pareto_shev.analysis.pareto import hypervolume, is_nondominated, knee_index, nondominated_ranks, normalise
from pareto_shev.control.objective_sets import OBJECTIVE_SETS
from pareto_shev.errors import ConfigError

HV_REFERENCE = 1.1
"""Hypervolumes are of the (J1, J2) front normalised by the group's min and max, reference (1.1, 1.1)."""
PAPER_OBJECTIVES = ("J1", "J2")
ENERGY_OBJECTIVES = ("J1", "fuel_equivalent_g")
"""P1 of the energy objective set: tracking J_m against the consistent energy KPI."""
PHYSICAL_OBJECTIVES = ("rms_speed_error_mps", "fuel_equivalent_g")
"""The physical plane every front is judged in."""


def front_objectives(rows: pd.DataFrame) -> tuple[str, str]:
    """P1 of a group: its objective set's own pair (``p1``: (J1, J2) for the paper's, (J1, fuel_equivalent_g) for
    the energy set); the paper's where the rows name no single set."""
    sets = set(rows["objective_set"].dropna()) if "objective_set" in rows else set()
    if len(sets) == 1 and (name := next(iter(sets))) in OBJECTIVE_SETS:
        return tuple(OBJECTIVE_SETS[name].p1)  # type: ignore[return-value]
    return PAPER_OBJECTIVES


def counted(table: pd.DataFrame) -> np.ndarray:
    """True for the runs that count: successful and, where the table says so, admissible."""
    ok = (table.status == "ok").to_numpy().copy()
    if "is_admissible" in table:
        ok &= table["is_admissible"].fillna(False).astype(bool).to_numpy()
    return ok


def ok_runs(table: pd.DataFrame) -> pd.DataFrame:
    """The runs that count (:func:`counted`)."""
    return table[counted(table)]


def knee_row(ok: pd.DataFrame, objectives: tuple[str, str] = PAPER_OBJECTIVES) -> pd.Series | None:
    """The knee run (``analysis.pareto.knee_index``) among successful runs ``ok``; None when no run has both
    objectives (none ran, or a KPI was not computed: ``fuel_equivalent_g`` without the energy KPI)."""
    points = np.array(ok[list(objectives)], dtype=float)
    if not np.isfinite(points).all(axis=1).any():
        return None
    return ok.iloc[knee_index(points)]


def front_rows(ok: pd.DataFrame, objectives: tuple[str, ...] = PAPER_OBJECTIVES) -> pd.DataFrame:
    """The non-dominated rows of ``ok``, sorted by the objectives."""
    if ok.empty:
        return ok
    return ok[is_nondominated(np.array(ok[list(objectives)], dtype=float))].sort_values(list(objectives))


def add_front_columns(
    table: pd.DataFrame, objectives: tuple[str, str] | None = None, rule: AdmissibleRule | None = None
) -> pd.DataFrame:
    """Add ``is_admissible``, ``is_nondominated`` and ``front_rank`` per (group, cycle).

    Fronts are over the admissible runs (``analysis.admissible``; default thresholds unless ``rule``)
    on P1 of each group's objective set unless ``objectives`` is given: an inadmissible or failed run
    is never non-dominated and has rank -1 (constraint domination: every admissible run dominates it).
    """
    rule = rule or AdmissibleRule()
    out = table.copy()
    out["is_admissible"] = False
    out["is_nondominated"] = False
    out["front_rank"] = -1
    for _, idx in out.groupby(["group", "cycle"]).groups.items():
        sub = out.loc[idx]
        admissible = admissible_mask(sub, rule)
        out.loc[idx, "is_admissible"] = admissible
        pts = np.array(sub[list(objectives or front_objectives(sub))], dtype=float)
        pts[~admissible] = np.nan
        out.loc[idx, "is_nondominated"] = is_nondominated(pts)
        out.loc[idx, "front_rank"] = nondominated_ranks(pts)
    out["is_admissible"] = out["is_admissible"].astype(bool)
    out["is_nondominated"] = out["is_nondominated"].astype(bool)
    out["front_rank"] = out["front_rank"].astype(int)
    return out


def front_stats(sub: pd.DataFrame, objectives: tuple[str, str] = PAPER_OBJECTIVES) -> dict[str, Any]:
    """Front size, knee, and normalised hypervolume of one group's runs."""
    ok = ok_runs(sub)
    if ok.empty:
        return {"front_size": 0, "runs_failed": int((sub.status != "ok").sum()), "runs_admissible": 0}
    pts = ok[list(objectives)].to_numpy(dtype=float)
    knee = knee_row(ok, objectives)
    if knee is None:
        return {
            "objectives": list(objectives),
            "front_size": 0,
            "runs_failed": int((sub.status != "ok").sum()),
            "runs_admissible": int(len(ok)),
            "note": f"no run has both {objectives[0]} and {objectives[1]} (a KPI that was not computed)",
        }
    return {
        "objectives": list(objectives),
        "front_size": int(is_nondominated(pts).sum()),
        "hypervolume_normalised": normalised_hypervolume(pts),
        "knee_run_id": str(knee.run_id),
        "knee_weights": [float(knee.alpha1_nominal), float(knee.alpha2_nominal), float(knee.alpha3_nominal)],
        "knee_J1": float(knee[objectives[0]]),
        "knee_J2": float(knee[objectives[1]]),
        "knee_fuel_equivalent_g": _number(knee.get("fuel_equivalent_g")),
        "knee_rms_speed_error_mps": _number(knee.get("rms_speed_error_mps")),
        "knee_audit_flags": "" if pd.isna(knee.get("audit_flags", "")) else str(knee.get("audit_flags", "")),
        "runs_failed": int((sub.status != "ok").sum()),
        "runs_admissible": int(len(ok)),
        "objective_min": [float(v) for v in pts.min(axis=0)],
        "objective_max": [float(v) for v in pts.max(axis=0)],
    }


def _number(value: Any) -> float:
    """A float, NaN for a missing value (a KPI that was not computed is stored as null)."""
    try:
        return float(value) if value is not None else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def normalised_hypervolume(points: np.ndarray) -> float:
    """Hypervolume of ``points`` scaled to [0, 1] by their own min and max, reference (1.1, 1.1)."""
    return hypervolume(normalise(points), np.full(points.shape[1], HV_REFERENCE))


def pareto_front(table: pd.DataFrame, objectives: tuple[str, ...] = PAPER_OBJECTIVES) -> pd.DataFrame:
    """The non-dominated ok (and, where the table says so, admissible) runs of each (group, cycle)."""
    for col in objectives:
        if col not in table.columns:
            raise ConfigError(f"objectives: unknown column {col!r} (columns: {', '.join(map(str, table.columns))})")
        if not pd.api.types.is_numeric_dtype(table[col]):
            raise ConfigError(f"objectives: column {col!r} is not numeric")
    parts = []
    for _, sub in table.groupby(["group", "cycle"]):
        pts = np.array(sub[list(objectives)], dtype=float)
        pts[~counted(sub)] = np.nan
        parts.append(sub[is_nondominated(pts)].sort_values(list(objectives)))
    if not parts:
        return table.iloc[0:0]
    return pd.concat(parts, ignore_index=True)
