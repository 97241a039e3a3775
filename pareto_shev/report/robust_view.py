"""The report of a robust sweep (``studies.robustness``): fronts and the answer on an aggregate over the samples,
each front point's spread, and whether the pick on the nominal plant stays the pick.

The fronts, the pick and the knee of a robust sweep are those of :func:`robust_table`: one row per weight triple
whose KPIs are one aggregate over its samples (``analysis.sample_aggregates``: ``mean``, ``cvar90`` or
``worst``), its links the triple's nominal run. The nominal pick is the pick among the triples' nominal runs
(``sample`` -1), judged on the same samples.
"""

from __future__ import annotations

import math

import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.analysis.fronts import add_front_columns
from pareto_shev.analysis.sample_aggregates import TRIPLE, aggregated_table
from pareto_shev.report.answer import pick_row, weights_text
from pareto_shev.report.sweep_figures import FrontView

SPREAD_KPIS = ("fuel_equivalent_g", "rms_speed_error_mps")


def is_robust(table: pd.DataFrame) -> bool:
    """Whether ``table`` is a robust sweep's (its runs carry a ``sample``)."""
    return "sample" in table.columns and table["sample"].notna().any()


def robust_table(table: pd.DataFrame, how: str, rule: AdmissibleRule) -> pd.DataFrame:
    """One row per triple with its KPIs aggregated by ``how``, its fronts found anew (``analysis.fronts``)."""
    return add_front_columns(aggregated_table(table, how), rule=rule)


def nominal_table(table: pd.DataFrame, rule: AdmissibleRule) -> pd.DataFrame:
    """The triples' runs on the nominal plant, their fronts found among themselves."""
    return add_front_columns(table[table["sample"] < 0].reset_index(drop=True), rule=rule)


def _triple(r: pd.Series) -> tuple:
    return tuple(r[k] for k in TRIPLE)


def _samples_of(table: pd.DataFrame, r: pd.Series) -> pd.DataFrame:
    rows = table[table["sample"] >= 0]
    mask = pd.Series(True, index=rows.index)
    for k in TRIPLE:
        mask &= rows[k] == r[k]
    return rows[mask]


def _kpi_words(table: pd.DataFrame, r: pd.Series) -> str:
    s = _samples_of(table, r)
    fuel = pd.to_numeric(s.get("fuel_equivalent_g"), errors="coerce")
    rms = pd.to_numeric(s.get("rms_speed_error_mps"), errors="coerce")
    cvar = r.get("fuel_equivalent_g_cvar90", math.nan)
    return (
        f"equivalent fuel {fuel.mean():.1f} g mean, {cvar:.1f} g CVaR90, {fuel.max():.1f} g worst; RMS speed error "
        f"{rms.mean():.3f} m/s mean, {rms.max():.3f} m/s worst"
    )


def robust_sentence(robust: FrontView, nominal: FrontView, table: pd.DataFrame, how: str) -> str:
    """What the samples say of the pick: the pick on the aggregate, the nominal pick on the same samples, and
    whether they are the same weights."""
    n = int(table[table["sample"] >= 0]["sample"].nunique())
    p, q = pick_row(robust), pick_row(nominal)
    if p is None:
        return f" Over the {n} samples ({how}), no triple passes the pick's rules on every sample."
    text = f" Over the {n} samples, the pick on their {how} is {weights_text(p)}: {_kpi_words(table, p)}."
    if q is None:
        return text + " The nominal plant has no pick."
    if _triple(p) == _triple(q):
        return text + " It is the nominal pick too: the nominal pick stays the pick."
    return text + (
        f" The nominal pick {weights_text(q)} on the same samples: {_kpi_words(table, q)}; it does not stay the pick."
    )


def spread_table(robust: FrontView, table: pd.DataFrame) -> pd.DataFrame:
    """Each front point's spread over the samples: min, mean and max of the equivalent fuel and the RMS speed
    error."""
    rows = []
    for _, r in robust.front.iterrows():
        s = _samples_of(table, r)
        row: dict = {"weights": weights_text(r)}
        for k in SPREAD_KPIS:
            v = pd.to_numeric(s.get(k), errors="coerce")
            row.update({f"{k}_min": v.min(), f"{k}_mean": v.mean(), f"{k}_max": v.max()})
        rows.append(row)
    return pd.DataFrame(rows)
