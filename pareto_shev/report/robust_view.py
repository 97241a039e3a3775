"""The report of a robust sweep (``studies.robustness``): fronts and the answer on an aggregate over the samples,
each front point's spread, and whether the pick on the nominal plant stays the pick.

The fronts, the pick and the knee of a robust sweep are those of :func:`robust_table`: one row per weight triple
whose KPIs are one aggregate over its samples (``analysis.sample_aggregates``: ``mean``, ``cvar90`` or
``worst``), its links the triple's nominal run. The nominal pick is the pick among the triples' nominal runs
(``sample`` -1), judged on the same samples.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.analysis.fronts import add_front_columns
from pareto_shev.analysis.sample_aggregates import TRIPLE, aggregate, aggregated_table
from pareto_shev.config.weights import Weights
from pareto_shev.report.answer import pick_row, weights_text
from pareto_shev.report.sweep_figures import FrontView, front_views
from pareto_shev.studies.fresh_samples import run_fresh_samples
from pareto_shev.studies.results_dir import ResultsDir

SPREAD_KPIS = ("fuel_equivalent_g", "rms_speed_error_mps")
KPI_RESOLUTION_PCT = 0.05
"""The energy KPI's DP resolution on whole cycles [%] (docs/energy-kpi-and-audit.md): closer picks are a tie in fuel."""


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
    text = (
        f" Over the {n} samples, the pick on their {how} is {weights_text(p)}: {_kpi_words(table, p)} (the tables give"
        f" each triple's {how}; its figures and the run viewer show its run on the nominal plant)."
    )
    if q is None:
        return text + " The nominal plant has no pick."
    if _triple(p) == _triple(q):
        return text + " It is the nominal pick too: the nominal pick stays the pick."
    text += (
        f" The nominal pick {weights_text(q)} on the same samples: {_kpi_words(table, q)}; it does not stay the pick"
    )
    mine, theirs = (_samples_of(table, r)["fuel_equivalent_g"].mean() for r in (p, q))
    if abs(mine - theirs) <= KPI_RESOLUTION_PCT / 100.0 * abs(theirs):
        text += f" (their mean equivalent fuel differs by less than the KPI's resolution, {KPI_RESOLUTION_PCT:g} %)"
    return text + "."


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


def _group_picks(table: pd.DataFrame, how: str, rule: AdmissibleRule, labels: dict[str, str]) -> list[tuple]:
    robust = {g.key: g for g in front_views(robust_table(table, how, rule), labels)}
    nominal = {g.key: g for g in front_views(nominal_table(table, rule), labels)}
    return [
        (key, g.label, pick_row(g), pick_row(nominal[key]) if key in nominal else None) for key, g in robust.items()
    ]


def out_of_sample(
    results_dir: str | Path, *, seed: int, samples: int, how: str = "mean", jobs: int = -1, progress=None
) -> pd.DataFrame:
    """Each group's pick on ``how`` over the sweep's samples and its nominal pick, both run on ``samples`` fresh
    samples from ``seed`` (``studies.fresh_samples``), side by side; written to ``out_of_sample.csv``.

    Columns: group_key, label, role (robust_pick, nominal_pick), the weights, the pick's ``how`` of the equivalent
    fuel and RMS speed error over the sweep's samples (``tuned_*``) and over the fresh ones (``fresh_*``: mean,
    cvar90, worst), and ``same_weights``.
    """
    results = ResultsDir(results_dir)
    rule = AdmissibleRule.from_dict(results.meta().get("admissible", {}))
    table = results.load_results()
    rows = []
    for key, label, p, q in _group_picks(table, how, rule, results.group_labels()):
        triples = sorted({_weights(r) for r in (p, q) if r is not None}, key=Weights.as_tuple)
        if not triples:
            continue
        fresh = run_fresh_samples(results_dir, key, triples, seed=seed, samples=samples, jobs=jobs, progress=progress)
        for role, r in (("robust_pick", p), ("nominal_pick", q)):
            if r is not None:
                same = p is not None and q is not None and _triple(p) == _triple(q)
                rows.append(
                    {"group_key": key, "label": label, "role": role, **_judged(r, table, fresh), "same_weights": same}
                )
    out = pd.DataFrame(rows)
    results.write_csv("out_of_sample.csv", out)
    return out


def _weights(r: pd.Series) -> Weights:
    return Weights(r.alpha1_nominal, r.alpha2_nominal, r.alpha3_nominal)


def _judged(r: pd.Series, tuned: pd.DataFrame, fresh: pd.DataFrame) -> dict:
    out: dict = {"alpha1": r.alpha1_nominal, "alpha2": r.alpha2_nominal, "alpha3": r.alpha3_nominal}
    mine = fresh  # the pick's own group, run alone
    for k in ("alpha1_nominal", "alpha2_nominal", "alpha3_nominal"):
        mine = mine[(mine[k] - r[k]).abs() < 1e-12]
    for name, rows in (("tuned", _samples_of(tuned, r)), ("fresh", mine[mine["sample"] >= 0])):
        for kpi in SPREAD_KPIS:
            v = pd.to_numeric(rows.get(kpi), errors="coerce").to_numpy(float)
            for how in ("mean", "cvar90", "worst"):
                out[f"{name}_{kpi}_{how}"] = aggregate(v, how, False) if v.size else math.nan
        out[f"{name}_samples"] = len(rows)
        out[f"{name}_samples_ok"] = int((rows.status == "ok").sum())
    return out
