"""The robustness study of docs/robustness.md: what a plausible spread of the plant and the SOC estimate does to
each group's pick, what a held reference (no preview) costs, and a robust pick against the nominal pick on fresh
samples.

Usage (after ``pareto-shev sweep sweeps/robust_default.toml`` and ``sweeps/robust_ddp.toml``)::

    python benchmarks/robust_study.py sweeps/out/robust_default sweeps/out/robust_ddp [--seed 2] [--samples 16]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

import pareto_shev as ps
from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.report.answer import pick_row
from pareto_shev.report.robust_view import nominal_table, robust_table
from pareto_shev.report.sweep_figures import front_views
from pareto_shev.studies.results_dir import ResultsDir

KPIS = ("fuel_equivalent_g", "rms_speed_error_mps", "battery_life_km", "dp_gap_pct")
BY = "benchmarks/robust_study.py --record"


def picks(results_dir: Path) -> pd.DataFrame:
    """Each group's nominal pick and pick on the samples' mean: weights and how far each KPI moves over the samples."""
    results = ResultsDir(results_dir)
    rule = AdmissibleRule.from_dict(results.meta().get("admissible", {}))
    table = results.load_results()
    labels = results.group_labels()
    rows = []
    nominal = {g.key: g for g in front_views(nominal_table(table, rule), labels)}
    for g in front_views(robust_table(table, "mean", rule), labels):
        for role, r in (("nominal pick", pick_row(nominal[g.key])), ("mean pick", pick_row(g))):
            if r is None:
                continue
            same = table[
                (table.group == r.group)
                & (table.alpha1_nominal == r.alpha1_nominal)
                & (table.alpha2_nominal == r.alpha2_nominal)
            ]
            nom, drawn = same[same["sample"] < 0].iloc[0], same[same["sample"] >= 0]
            row = {
                "group": g.label,
                "role": role,
                "weights": f"({r.alpha1_nominal:.3g}, {r.alpha2_nominal:.3g}, {r.alpha3_nominal:.3g})",
            }
            for k in KPIS:
                row[f"{k} nominal"] = nom[k]
                row[f"{k} min..max"] = f"{drawn[k].min():.4g}..{drawn[k].max():.4g}"
                row[f"{k} mean"] = drawn[k].mean()
            rows.append(row)
    return pd.DataFrame(rows)


def preview_cost(results_dir: Path) -> pd.DataFrame:
    """Per objective set, over the triples' nominal runs: constant preview against exact, equivalent fuel [%] and
    RMS speed error [m/s] (min, median, max), and the share of runs the audit passes with each."""
    t = ResultsDir(results_dir).load_results()
    nom = t[t["sample"] < 0]
    piv = nom.pivot_table(
        index=["objective_set", "alpha1_nominal", "alpha2_nominal"],
        columns="controller.preview",
        values=["fuel_equivalent_g", "rms_speed_error_mps"],
    )
    fuel = 100.0 * (piv["fuel_equivalent_g"]["constant"] / piv["fuel_equivalent_g"]["exact"] - 1.0)
    rms = piv["rms_speed_error_mps"]["constant"] - piv["rms_speed_error_mps"]["exact"]
    clean = (nom.audit_flags.fillna("") == "").groupby([nom.objective_set, nom["controller.preview"]]).mean()
    rows = []
    for name in sorted(set(nom.objective_set)):
        f, r = fuel.loc[name], rms.loc[name]
        rows.append(
            {
                "objective_set": name,
                "fuel_pct_min": f.min(),
                "fuel_pct_median": f.median(),
                "fuel_pct_max": f.max(),
                "rms_mps_min": r.min(),
                "rms_mps_median": r.median(),
                "rms_mps_max": r.max(),
                "clean_exact": clean.get((name, "exact"), float("nan")),
                "clean_constant": clean.get((name, "constant"), float("nan")),
            }
        )
    return pd.DataFrame(rows)


def record(results_dir: Path) -> None:
    """The figures docs/robustness.md and the README quote, from the sweep's tables and its out_of_sample.csv."""
    from figures import record as put  # benchmarks/figures.py

    name = results_dir.name
    cost = preview_cost(results_dir)
    for _, r in cost.iterrows():
        what = f"{name}: constant preview against exact, {r.objective_set} set, median over the triples' nominal runs"
        put(
            f"{name}_{r.objective_set}_constant_preview_fuel_median_pct",
            round(float(r.fuel_pct_median), 1),
            "%",
            what,
            BY,
        )
    oos = pd.read_csv(results_dir / "out_of_sample.csv")
    for _, r in oos[oos.label.str.contains("exact")].iterrows():
        tag = "energy" if "energy" in r.label else "paper"
        for kpi, unit, digits in (("fuel_equivalent_g", "g", 1), ("rms_speed_error_mps", "m/s", 3)):
            what = f"{name}, exact preview, {tag} set: the {r.role.replace('_', ' ')} on fresh samples, mean {kpi}"
            value = round(float(r[f"fresh_{kpi}_mean"]), digits)
            put(f"{name}_{tag}_{r.role}_fresh_{kpi}_mean", value, unit, what, BY)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--jobs", type=int, default=-1)
    parser.add_argument("--record", action="store_true", help="record the quoted figures from the tables only")
    args = parser.parse_args()
    if args.record:
        for d in args.dirs:
            record(d)
        return
    pd.set_option("display.width", 250)
    for d in args.dirs:
        print(f"## {d}\n")
        print(picks(d).to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        print(preview_cost(d).to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        fresh = ps.out_of_sample(d, seed=args.seed, samples=args.samples, jobs=args.jobs)
        judged = [f"{k}_{h}" for k in ("fuel_equivalent_g", "rms_speed_error_mps") for h in ("mean", "worst")]
        cols = ["label", "role", "alpha1", "alpha2", "alpha3", "same_weights"]
        cols += [f"{s}_{j}" for s in ("tuned", "fresh") for j in judged]
        print()
        print(fresh[cols].to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        print()


if __name__ == "__main__":
    main()
