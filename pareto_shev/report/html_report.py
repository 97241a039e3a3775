"""The sweep report: a self-contained HTML page (jinja2) with PNG figures beside it.

The page works offline from ``file://``: images are files in the same directory, the only script
is inline (table sorting), nothing is fetched.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from jinja2 import Environment, PackageLoader
from markupsafe import Markup

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.config.scenario import default_scenario
from pareto_shev.errors import ConfigError
from pareto_shev.files import write_text
from pareto_shev.report.answer import (
    PICK_RMS_ABOVE_BEST_MPS,
    answer_sentences,
    answer_table,
    display_table,
    drivable_sentence,
    flagged_table,
    flags_of,
    pick_row,
    roles,
    start_stop_sentence,
    tracking_bound_mps,
    weights_text,
)
from pareto_shev.report.interactive import front_div, write_plotlyjs
from pareto_shev.report.robust_view import is_robust, nominal_table, robust_sentence, robust_table, spread_table
from pareto_shev.report.run_figures import write_run_figures
from pareto_shev.report.run_viewer import write_reference, write_run_data, write_viewer
from pareto_shev.report.sweep_figures import (
    FrontView,
    baselines_figure,
    exploration_figure,
    front_figure,
    front_views,
    life_figure,
    pairs_figure,
    physical_figure,
    ternary_figure,
)
from pareto_shev.simulation.run_files import check_writable
from pareto_shev.studies.results_dir import ResultsDir, parse_group_key

FUEL_DENSITY_KG_PER_L = 0.745
"""Gasoline density used to express fuel in L/100 km."""


def liters_per_100km(fuel_g: float, distance_m: float) -> float:
    """Fuel in L/100 km at :data:`FUEL_DENSITY_KG_PER_L`."""
    if not distance_m or distance_m <= 0:
        return float("nan")
    return fuel_g / 1000.0 / FUEL_DENSITY_KG_PER_L / (distance_m / 1000.0) * 100.0


def _drivers_text(g: FrontView) -> str:
    ok = g.ok
    if ok.empty:
        return "No successful run."
    effort_share = (ok.J_m_effort / ok.J_m).median()
    jb_floor = ok.J_b.min()
    jb_share = (jb_floor / ok.J_b).median()
    return (
        f"Across the runs, the input-effort term S u^2 is a median {100 * effort_share:.0f} % of J_m (the rest is "
        f"distance and speed error). J_b never falls below {jb_floor:.4g}: that floor is set by the initial SOC "
        f"offset and how fast the battery can be drained towards SOC_r, and it is a median {100 * jb_share:.0f} % "
        f"of a run's J_b, so the weights can move J_b only in the remaining part. J2 rewards draining a battery "
        f"that starts above SOC_r; compare fuel_corrected_g, which charges the net battery energy used as fuel."
    )


def _fuel_split_table(groups: list[FrontView], cycle_energy: dict[str, Any]) -> str:
    """Every front run (and the pick) split into fuel for the cycle, for its driving style, and lost by EM."""
    rows = []
    for g in groups:
        ref = cycle_energy.get(g.key, {}).get("fuel_charge_sustaining_g")
        if ref is None or "fuel_equivalent_g" not in g.ok:
            continue
        picked = pick_row(g)
        chosen = g.front if picked is None else pd.concat([g.front, picked.to_frame().T])
        for _, r in chosen.drop_duplicates("run_id").iterrows():
            if pd.isna(r.fuel_equivalent_g):
                continue
            rows.append(
                {
                    "front": g.label,
                    "run": "pick" if picked is not None and r.run_id == picked.run_id else "front",
                    "a1": r.alpha1_nominal,
                    "a2": r.alpha2_nominal,
                    "a3": r.alpha3_nominal,
                    "RMS speed error [m/s]": r.rms_speed_error_mps,
                    "equivalent fuel [g]": r.fuel_equivalent_g,
                    "= cycle [g]": ref,
                    "+ driving style [g]": r.dp_fuel_charge_sustaining_g - ref,
                    "+ energy management [g]": r.fuel_equivalent_g - r.dp_fuel_charge_sustaining_g,
                    "DP gap [%]": r.dp_gap_pct,
                    "audit flags": flags_of(r),
                    "run_id": r.run_id,
                }
            )
    if not rows:
        return ""
    return pd.DataFrame(rows).to_html(index=False, classes="sortable", float_format=lambda x: f"{x:.4g}", border=0)


def _front_table(groups: list[FrontView], distance_m: dict[str, float], schedule: dict[str, Any] | None) -> str:
    rows = []
    for g in groups:
        for _, r in g.front.iterrows():
            rows.append(
                {
                    "front": g.label,
                    "a1": r.alpha1_nominal,
                    "a2": r.alpha2_nominal,
                    "a3": r.alpha3_nominal,
                    "J1": r.J1,
                    "J2": r.J2,
                    "fuel [g]": r.fuel_g,
                    "fuel [L/100 km]": liters_per_100km(r.fuel_g, distance_m.get(g.key, float("nan"))),
                    "SOC-corrected fuel [g]": r.fuel_corrected_g,
                    "equivalent fuel [g]": r.get("fuel_equivalent_g", np.nan),
                    "DP gap [%]": r.get("dp_gap_pct", np.nan),
                    "audit flags": flags_of(r),
                    "final SOC": r.soc_final,
                    "max |I_b| [A]": r.max_abs_current_a,
                    "RMS speed error [m/s]": r.rms_speed_error_mps,
                    "fallbacks": int(r.fallbacks),
                    "run_id": r.run_id,
                }
            )
    if schedule:
        k = schedule["kpis"]
        label = next((g.label for g in groups if g.key == schedule.get("group_key")), schedule.get("group_key"))
        rows.append(
            {
                "front": f"{label}: tuned schedule",
                "a1": float("nan"),
                "a2": float("nan"),
                "a3": float("nan"),
                "J1": schedule["J1"],
                "J2": schedule["J2"],
                "fuel [g]": k["fuel_g"],
                "fuel [L/100 km]": liters_per_100km(k["fuel_g"], distance_m.get(schedule["group_key"], float("nan"))),
                "SOC-corrected fuel [g]": k["fuel_corrected_g"],
                "final SOC": k["soc_final"],
                "equivalent fuel [g]": k.get("fuel_equivalent_g"),
                "DP gap [%]": k.get("dp_gap_pct"),
                "max |I_b| [A]": k["max_abs_current_a"],
                "RMS speed error [m/s]": k["rms_speed_error_mps"],
                "fallbacks": int(k["fallbacks"]),
                "run_id": "schedule",
            }
        )
    df = pd.DataFrame(rows)
    if df.empty:
        return "<p>No non-dominated run.</p>"
    return df.to_html(index=False, classes="sortable", float_format=lambda x: f"{x:.5g}", border=0, table_id="front")


def _failures_text(table: pd.DataFrame) -> str:
    failed = table[table.status != "ok"]
    fallbacks = int(pd.to_numeric(table.fallbacks, errors="coerce").fillna(0).sum())
    if failed.empty:
        text = f"All {len(table)} runs succeeded."
    else:
        reasons = failed.message.fillna("").value_counts().head(5)
        listed = "; ".join(f"{n} x {str(m) or 'no message'}" for m, n in reasons.items())
        text = f"{len(failed)} of {len(table)} runs failed and are left out of the fronts: {listed}."
    return text + f" Solver fallbacks (the shifted previous plan applied) over all runs: {fallbacks} steps."


def _baselines_table(base: pd.DataFrame) -> str:
    cols = [
        "controller",
        "cycle",
        "fuel_g",
        "fuel_corrected_g",
        "soc_final",
        "rms_speed_error_mps",
        "J1",
        "J2",
        "max_abs_current_a",
        "speed_source",
    ]
    return base[[c for c in cols if c in base.columns]].to_html(
        index=False, classes="sortable", float_format=lambda x: f"{x:.5g}", border=0
    )


def _exploration_text(meta: dict[str, Any], labels: dict[str, str]) -> str:
    """How an adaptive sweep explored: its rule and budget, and why each group stopped (the trail is a figure)."""
    adaptive = meta.get("adaptive")
    if not adaptive:
        return ""
    last = (adaptive.get("rounds") or [{}])[-1].get("runs", {})
    stops = "; ".join(
        f"{labels.get(k, k)}: {last.get(k, '?')} runs, {reason}"
        for k, reason in adaptive.get("stop_reason", {}).items()
    )
    return (
        f"Explored adaptively ({adaptive.get('rule')} rule, up to {adaptive.get('budget')} runs per group, new "
        f"weights in the largest gaps of the front ({adaptive.get('refine_on')})). Stopped: {stops}."
    )


def _tune_text(doc: dict[str, Any] | None) -> str:
    if not doc:
        return ""
    w = doc["weights"]
    per_cycle = "; ".join(
        f"{c}: {doc['minimise']} {k.get(doc['minimise'], float('nan')):.5g}, RMS speed error "
        f"{k.get('rms_speed_error_mps', float('nan')):.3f} m/s"
        for c, k in doc["kpis"].items()
    )
    return (
        f"Tuned (pareto-shev tune, group {doc['group_key']}): minimise {doc['minimise']} ({doc['aggregate']} over "
        f"{', '.join(doc['cycles'])}) subject to {', '.join(doc['subject_to']) or 'admissibility only'}: weights "
        f"({w[0]:.4g}, {w[1]:.4g}, {w[2]:.4g}), {per_cycle}. Binding constraint: {doc['binding_constraint']}. "
        f"{doc['runs_evaluated']} weightings evaluated, {doc['new_runs']} new closed loops; {doc['stopping_reason']}."
    ) + _robustness_text(doc)


def _robustness_text(doc: dict[str, Any]) -> str:
    rob = doc.get("robustness")
    if not rob:
        return ""

    def fmt(regret: dict[str, float | None]) -> str:
        return ", ".join(f"{c} {'n/a' if v is None else f'{v:+.2f} %'}" for c, v in regret.items())

    text = f" Regret of the tuned weights against each cycle's own best evaluated run: {fmt(rob['tuned_regret_pct'])}."
    home = doc["cycles"][0]
    only = rob.get(f"{home}_only")
    if only:
        w = only["weights"]
        infeasible = [c for c, ok in only["feasible_on"].items() if not ok]
        text += (
            f" Tuned on {home} alone, the pick would be ({w[0]:.4g}, {w[1]:.4g}, {w[2]:.4g}): "
            f"regret {fmt(only['regret_pct'])}"
            + (f"; it breaks the constraints on {', '.join(infeasible)}" if infeasible else "")
            + "."
        )
    return text


def _schedule_point(doc: dict[str, Any] | None) -> dict[str, Any] | None:
    """The tuned schedule's run on its group's own cycle, as the front table and figure mark it."""
    if not doc:
        return None
    _, home = parse_group_key(doc["group_key"])
    k = doc["kpis"].get(home) or next(iter(doc["kpis"].values()))
    return {"group_key": doc["group_key"], "J1": k.get("J1"), "J2": k.get("J2"), "kpis": k}


def _schedule_text(doc: dict[str, Any] | None, fixed: dict[str, Any] | None) -> str:
    """The tuned schedule against its fixed-mean control and, when tuned alike, the best fixed weights."""
    if not doc:
        return ""
    p, m, kpi = doc["schedule"], doc["control_fixed_mean"], doc["minimise"]
    w = doc["weights"]
    text = (
        f"Logistic weight schedule (Shen et al. 2018; pareto-shev tune --policy schedule, group {doc['group_key']}): "
        f"minimise {kpi} ({doc['aggregate']} over {', '.join(doc['cycles'])}) subject to "
        f"{', '.join(doc['subject_to']) or 'admissibility only'}: k = {p['steepness']:.4g}, e0 = {p['midpoint']:.4g}, "
        f"a1 between {p['alpha1_low']:.3f} and {p['alpha1_high']:.3f}, fuel share {p['fuel_share']:.3f}; "
        f"{kpi} {doc['objective']:.5g} with mean weights ({w[0]:.3f}, {w[1]:.3f}, {w[2]:.3f}), "
        f"{doc['new_runs']} new closed loops. Control: those mean weights held fixed give {kpi} {m['objective']:.5g}"
    )
    diff = 100.0 * (doc["objective"] - m["objective"]) / abs(m["objective"]) if m["objective"] else float("nan")
    text += f" ({diff:+.2f} % for varying the weights)."
    same = (
        fixed
        and fixed.get("minimise") == kpi
        and fixed.get("subject_to") == doc["subject_to"]
        and fixed.get("cycles") == doc["cycles"]
        and fixed.get("group_key") == doc["group_key"]
    )
    if same:
        fw = fixed["weights"]
        gain = 100.0 * (doc["objective"] - fixed["objective"]) / abs(fixed["objective"])
        verdict = "the schedule helps" if gain < -0.1 else "the schedule does not help" if gain > 0.1 else "a tie"
        text += (
            f" The best fixed weights under the same criterion (pareto-shev tune, {fixed['new_runs']} new closed "
            f"loops) are ({fw[0]:.4g}, {fw[1]:.4g}, {fw[2]:.4g}) with {kpi} {fixed['objective']:.5g}: "
            f"the schedule is {gain:+.2f} % against them ({verdict})."
        )
    return text


def with_ageing(results: ResultsDir) -> pd.DataFrame:
    """``results.csv`` with BLAST-Lite's columns of ``ageing.csv`` joined by run (``pareto-shev life --blast``),
    when the sweep has one."""
    table = results.load_results()
    ageing = results.read_csv("ageing.csv")
    if ageing is None or ageing.empty:
        return table
    extra = ageing.drop(columns=[c for c in ("group", "cycle") if c in ageing.columns])
    return table.merge(extra, on="run_id", how="left")


def answer_tables(results_dir: str | Path) -> list[tuple[str, pd.DataFrame]]:
    """The report's answer for each group of a sweep, as (group label, table): the pick, the knee of P1 and the
    front's two ends, one row each (``report.answer.answer_table``; the numbers in full, not as the page shows them).
    """
    results = ResultsDir(results_dir)
    return [(g.label, answer_table(g)) for g in front_views(with_ageing(results), results.group_labels())]


def build_report(
    results_dir: str | Path, out_dir: str | Path, *, all_runs: bool = False, sample_aggregate: str | None = None
) -> Path:
    """Write ``index.html``, its PNGs and the run viewer for the sweep in ``results_dir``; returns the page's path.

    The page opens with the answer per group as a table (``report.answer``). Run data for the viewer is written
    for the runs that matter (the front, the pick, the knee), or for every run with ``all_runs``. Every template
    is autoescaped: text from the results reaches the page as text; only HTML the package built itself (its
    tables, whose cells pandas escapes) is marked safe. A robust sweep's fronts and answer are on
    ``sample_aggregate`` over its samples (default "mean"; ``report.robust_view``).

    Raises
    ------
    ConfigError
        ``sample_aggregate`` for a sweep without samples, or not one of mean, cvar90, worst.
    """
    results = ResultsDir(results_dir)
    out_dir = Path(out_dir)
    runs = with_ageing(results)
    meta = results.meta()
    table = _shown_table(runs, meta, sample_aggregate, results.path)
    check_writable(out_dir)
    groups = front_views(table, results.group_labels())
    labels = {g.key: g.label for g in groups}
    write_plotlyjs(out_dir)
    write_viewer(out_dir)
    _write_run_data(results, groups, out_dir, all_runs)
    schedule_doc = results.read_json("tune_schedule.json")
    views = [_group_view(results, g, i, out_dir, _schedule_point(schedule_doc)) for i, g in enumerate(groups)]
    if is_robust(runs):
        _add_robustness(views, groups, runs, meta, sample_aggregate or "mean", results.group_labels())
    picks = {g.key: (pick_row(g), tracking_bound_mps(g)) for g in groups}
    page = _render(
        results,
        table,
        meta,
        groups,
        views,
        out_dir,
        {
            "physical_png": "physical.png" if physical_figure(groups, out_dir / "physical.png", picks) else None,
            "life_png": "life.png"
            if life_figure(groups, out_dir / "life.png", picks, results.read_csv("life.csv"))
            else None,
            "exploration_png": "exploration.png"
            if exploration_figure(meta.get("adaptive") or {}, labels, out_dir / "exploration.png")
            else None,
            "schedule_doc": schedule_doc,
        },
    )
    index = out_dir / "index.html"
    write_text(index, page)
    return index


def _shown_table(runs: pd.DataFrame, meta: dict[str, Any], how: str | None, path: Path) -> pd.DataFrame:
    """The table the report's fronts and answer are on: the runs, or a robust sweep's triples on an aggregate."""
    if not is_robust(runs):
        if how is not None:
            raise ConfigError(f"sample_aggregate: {how!r}, but the sweep in {path} has no samples ([robustness])")
        return runs
    return robust_table(runs, how or "mean", AdmissibleRule.from_dict(meta.get("admissible", {})))


def _add_robustness(
    views: list[dict], groups: list[FrontView], runs: pd.DataFrame, meta: dict, how: str, labels: dict[str, str]
) -> None:
    """Each group's robustness sentence (the pick on the aggregate against the nominal pick) and spread table."""
    nominal = {
        g.key: g for g in front_views(nominal_table(runs, AdmissibleRule.from_dict(meta.get("admissible", {}))), labels)
    }
    for i, (view, g) in enumerate(zip(views, groups)):
        mine = nominal.get(g.key)
        if mine is None:
            continue
        view["answer_sentences"] += robust_sentence(g, mine, runs, how)
        spread = spread_table(g, runs)
        if not spread.empty:
            view["spread_table"] = Markup(_html_table(display_table(spread), f"spread_{i}"))


def _write_run_data(results: ResultsDir, groups: list[FrontView], out_dir: Path, all_runs: bool) -> None:
    """``runs/RUN_ID.js`` of every run the report carries (a missing or damaged trajectory is an error naming it)."""
    for i, g in enumerate(groups):
        if g.ok.empty:
            continue
        carried = (
            g.rows[g.rows.status == "ok"] if all_runs else pd.concat([g.front, *[r.to_frame().T for _, r in roles(g)]])
        )
        for j, (_, r) in enumerate(carried.drop_duplicates("run_id").iterrows()):
            traj = results.read_trajectory(r.run_id)
            if j == 0:
                write_reference(traj, f"reference_{i}", out_dir)
            write_run_data(
                traj, r.run_id, f"{g.label}: run {r.run_id}, weights {weights_text(r)}", out_dir, f"reference_{i}"
            )


def _group_view(results: ResultsDir, g: FrontView, i: int, out_dir: Path, schedule: dict[str, Any] | None) -> dict:
    """One group's part of the page: its answer, its figures and the Figures 3-5 of its pick and knee."""
    sched = schedule if schedule and schedule.get("group_key") == g.key else None
    pngs = {"front_png": f"front_{i}.png", "ternary_png": f"weights_{i}.png", "pairs_png": f"objectives_{i}.png"}
    if not g.ok.empty:
        front_figure(g, out_dir / pngs["front_png"], sched)
        ternary_figure(g, out_dir / pngs["ternary_png"])
        pairs_figure(g, out_dir / pngs["pairs_png"])
    baselines = results.read_csv("baselines.csv")
    base_png = None
    if baselines is not None and "fuel_g" in baselines.columns and not g.ok.empty:
        group, cycle = parse_group_key(g.key)
        mine = baselines[(baselines.group == group) & (baselines.cycle == cycle)]
        mine = mine[pd.to_numeric(mine.fuel_g, errors="coerce").notna()]
        if not mine.empty:
            base_png = f"baselines_{i}.png"
            baselines_figure(g, mine, out_dir / base_png)
    scenario = results.group_scenarios().get(g.key, default_scenario())
    runs = []
    for j, (role, row) in enumerate((role, row) for role, row in roles(g) if role == "pick" or role.startswith("knee")):
        title = f"{role}, weights {weights_text(row)}"
        paths = write_run_figures(
            results.read_trajectory(row.run_id), scenario, out_dir, prefix=f"g{i}_r{j}_", title=title
        )
        runs.append({"title": title, "images": [p.name for p in paths]})
    answer = answer_table(g)
    flagged = flagged_table(g)
    energy = results.meta().get("cycle_energy", {}).get(g.key)
    worth = start_stop_sentence(energy) + drivable_sentence(energy)
    return {
        "key": g.key,
        "label": g.label,
        "answer_sentences": answer_sentences(g) + worth,
        **pngs,
        "answer_table": Markup(_html_table(display_table(answer), f"answer_{i}")) if not answer.empty else "",
        "flagged_table": Markup(_html_table(display_table(flagged), f"flagged_{i}")) if not flagged.empty else "",
        "n_flagged": len(flagged),
        "n_ok": len(g.ok),
        "drivers": _drivers_text(g),
        "runs": runs,
        "has_schedule": sched is not None,
        "baselines_png": base_png,
    }


def _html_table(df: pd.DataFrame, table_id: str) -> str:
    return df.to_html(
        index=False, classes="sortable", float_format=lambda x: f"{x:.4g}", border=0, table_id=table_id, na_rep=""
    )


def _render(
    results: ResultsDir,
    table: pd.DataFrame,
    meta: dict[str, Any],
    groups: list[FrontView],
    views: list,
    out_dir: Path,
    extra: dict[str, Any],
) -> str:
    schedule_doc = extra["schedule_doc"]
    baselines = results.read_csv("baselines.csv")
    if baselines is not None and "fuel_g" in baselines.columns:
        baselines = baselines[pd.to_numeric(baselines.fuel_g, errors="coerce").notna()]
    distance_m = {
        g.key: float(g.ok.distance_m.iloc[0]) if "distance_m" in g.ok and len(g.ok) else float("nan") for g in groups
    }
    env = Environment(loader=PackageLoader("pareto_shev.report", "templates"), autoescape=True)
    first_scenario = next(iter(meta.get("group_scenarios", {}).values()), {})
    return env.get_template("report.html.j2").render(
        name=meta.get("name", results.path.name),
        generated=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        results_dir=str(results.path),
        groups=views,
        physical_png=extra["physical_png"],
        life_png=extra["life_png"],
        exploration_png=extra["exploration_png"],
        interactive=Markup("".join(front_div(g, f"interactive_{i}") for i, g in enumerate(groups) if not g.ok.empty)),
        failures_text=_failures_text(table),
        schedule_text=_schedule_text(schedule_doc, results.read_json("tune.json")),
        tune_text=_tune_text(results.read_json("tune.json")),
        exploration_text=_exploration_text(meta, {g.key: g.label for g in groups}),
        baselines_table=Markup(_baselines_table(baselines)) if baselines is not None and len(baselines) else "",
        front_table=Markup(_front_table(groups, distance_m, _schedule_point(schedule_doc))),
        fuel_split_table=Markup(_fuel_split_table(groups, meta.get("cycle_energy", {}))),
        fuel_density=FUEL_DENSITY_KG_PER_L,
        versions=", ".join(f"{k} {v}" for k, v in meta.get("versions", {}).items()),
        elapsed=f"{meta.get('elapsed_s', float('nan')):.1f}",
        normalisation=meta.get("normalisation_note", meta.get("normalisation", "unknown")),
        definition=json.dumps(meta.get("definition", {}), indent=2),
        scenario=json.dumps(first_scenario, indent=2),
        pick_rms_above_best=PICK_RMS_ABOVE_BEST_MPS,
    )
