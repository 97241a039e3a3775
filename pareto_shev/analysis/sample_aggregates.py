"""A robust sweep's aggregates: each weight triple's KPIs over its samples (``studies.robustness``).

For every numeric KPI of a triple's runs on the samples (``sample`` >= 0; the nominal run, ``sample`` -1, is not
counted): ``KPI_mean``, ``KPI_cvar90`` (the mean of the worst ceil(0.1 n) samples) and ``KPI_worst``. Worst is
the largest value of a cost (fuel, tracking error, wear: every KPI but those in :data:`HIGHER_IS_BETTER`) and the
smallest of the others. A triple whose samples did not all end ok has NaN aggregates and says so in
``samples_failed``. :func:`aggregated_table` makes one row per triple with its KPIs replaced by one aggregate, for
the fronts, the report's answer and ``tune`` to read as they read a plain sweep.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pareto_shev.errors import ConfigError

SAMPLE_AGGREGATES = ("mean", "cvar90", "worst")
HIGHER_IS_BETTER = frozenset({"battery_life_km", "distance_m", "soc_final"})
"""The KPIs whose worst sample is the smallest."""
TRIPLE = ("group", "cycle", "alpha1_nominal", "alpha2_nominal", "alpha3_nominal")
NOT_AGGREGATED = frozenset(
    {"group", "alpha1_nominal", "alpha2_nominal", "alpha3_nominal", "alpha1", "alpha2", "alpha3", "sample"}
    | {"wall_time_s", "soc_initial"}
)
FLAG_SHARE = 0.5
"""A triple carries an audit flag that more than this share of its samples raise."""


def _kpi_columns(table: pd.DataFrame) -> list[str]:
    numeric = [c for c in table.columns if pd.api.types.is_numeric_dtype(table[c]) and c not in NOT_AGGREGATED]
    return [c for c in numeric if not c.endswith(tuple(f"_{a}" for a in SAMPLE_AGGREGATES))]


def aggregate(values: np.ndarray, how: str, higher_is_better: bool) -> float:
    """One aggregate of a triple's sample values (module docstring)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0 or np.isnan(v).any():
        return math.nan
    if how == "mean":
        return float(np.mean(v))
    worst_first = np.sort(v) if higher_is_better else np.sort(v)[::-1]
    if how == "worst":
        return float(worst_first[0])
    return float(np.mean(worst_first[: math.ceil(0.1 * v.size)]))


def add_sample_aggregates(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` (one row per run, ``sample`` per row) with every row's triple aggregates beside it, and
    ``samples_ok`` / ``samples_failed``."""
    kpis = _kpi_columns(table)
    samples = table[table["sample"] >= 0]
    rows = []
    for key, sub in samples.groupby(list(TRIPLE), sort=False):
        ok = sub["status"] == "ok"
        row = dict(zip(TRIPLE, key))
        row["samples_ok"], row["samples_failed"] = int(ok.sum()), int((~ok).sum())
        for k in kpis:
            values = sub[k].to_numpy(float) if ok.all() else np.array([np.nan])
            for how in SAMPLE_AGGREGATES:
                row[f"{k}_{how}"] = aggregate(values, how, k in HIGHER_IS_BETTER)
        rows.append(row)
    agg = pd.DataFrame(
        rows,
        columns=[*TRIPLE, "samples_ok", "samples_failed"] + [f"{k}_{how}" for k in kpis for how in SAMPLE_AGGREGATES],
    )
    return table.merge(agg, on=list(TRIPLE), how="left")


def aggregated_table(table: pd.DataFrame, how: str) -> pd.DataFrame:
    """One row per triple: its nominal run's row (its sample 0's where there is none) with every KPI replaced by
    the ``how`` aggregate over the samples, ``status`` ok only where every sample ended ok, and the audit flags
    most samples raise (:data:`FLAG_SHARE`)."""
    if how not in SAMPLE_AGGREGATES:
        raise ConfigError(f"sample_aggregate: must be one of {', '.join(SAMPLE_AGGREGATES)}, got {how!r}")
    if "samples_ok" not in table.columns:
        table = add_sample_aggregates(table)
    out = []
    for _, sub in table.groupby(list(TRIPLE), sort=False):
        base = sub.sort_values("sample").iloc[0].copy()  # the nominal run (-1) first
        drawn = sub[sub["sample"] >= 0]
        for k in _kpi_columns(table):
            if f"{k}_{how}" in base.index:
                base[k] = base[f"{k}_{how}"]
        failed = int(base["samples_failed"]) if not pd.isna(base["samples_failed"]) else len(drawn)
        base["status"] = "ok" if failed == 0 and len(drawn) else "failed"
        base["message"] = "" if failed == 0 else f"{failed} of {len(drawn)} samples failed"
        base["audit_flags"] = _majority_flags(drawn)
        out.append(base)
    return pd.DataFrame(out).reset_index(drop=True)


def _majority_flags(drawn: pd.DataFrame) -> str:
    if "audit_flags" not in drawn.columns or drawn.empty:
        return ""
    counts: dict[str, int] = {}
    for flags in drawn["audit_flags"].fillna("").astype(str):
        for flag in filter(None, flags.split(",")):
            counts[flag] = counts.get(flag, 0) + 1
    return ",".join(sorted(f for f, n in counts.items() if n > FLAG_SHARE * len(drawn)))
