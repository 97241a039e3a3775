"""The sweep report: a self-contained HTML page (jinja2) with PNG figures beside it.

The page works offline from ``file://``: images are files in the same directory, the only script
is inline (table sorting), nothing is fetched.
"""

from __future__ import annotations

import datetime as dt
import html
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from jinja2 import Environment, PackageLoader, select_autoescape  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402

from pareto_shev.errors import ConfigError  # noqa: E402
from pareto_shev.figures import write_run_figures  # noqa: E402
from pareto_shev.pareto import hypervolume, is_nondominated, knee_index, normalise  # noqa: E402
from pareto_shev.scenario import scenario_from_dict  # noqa: E402
from pareto_shev.sweep import HV_REFERENCE, load_results, read_trajectory  # noqa: E402

FUEL_DENSITY_KG_PER_L = 0.745
"""Gasoline density used to express fuel in L/100 km."""


@dataclass
class GroupView:
    key: str
    label: str
    rows: pd.DataFrame
    ok: pd.DataFrame
    front: pd.DataFrame
    knee: pd.Series | None


def _log_if_wide(values: np.ndarray) -> bool:
    v = values[np.isfinite(values) & (values > 0)]
    return v.size > 1 and v.max() / v.min() > 50


def liters_per_100km(fuel_g: float, distance_m: float) -> float:
    """Fuel in L/100 km at :data:`FUEL_DENSITY_KG_PER_L`."""
    if not distance_m or distance_m <= 0:
        return float("nan")
    return fuel_g / 1000.0 / FUEL_DENSITY_KG_PER_L / (distance_m / 1000.0) * 100.0


def _groups(table: pd.DataFrame, meta: dict[str, Any]) -> list[GroupView]:
    out = []
    group_values = meta.get("groups", [{}])
    for (group, cycle), sub in table.groupby(["group", "cycle"], sort=True):
        ok = sub[sub.status == "ok"]
        pts = np.array(ok[["J1", "J2"]], dtype=float)
        front = ok[is_nondominated(pts)].sort_values("J1") if len(ok) else ok
        knee = ok.iloc[knee_index(pts)] if len(ok) else None
        values = group_values[int(group)] if int(group) < len(group_values) else {}
        extra = ", ".join(f"{k} = {v}" for k, v in values.items())
        label = f"{cycle}" + (f" ({extra})" if extra else "")
        out.append(GroupView(f"{group}:{cycle}", label, sub, ok, front, knee))
    return out


def _front_figure(g: GroupView, path: Path, schedule: dict[str, Any] | None) -> None:
    fig, ax = plt.subplots(figsize=(7.5, 5))
    ax.scatter(g.ok.J1, g.ok.J2, s=18, c="0.65", label="all runs")
    ax.plot(g.front.J1, g.front.J2, "o-", color="C0", ms=5, label="non-dominated")
    if g.knee is not None:
        ax.plot([g.knee.J1], [g.knee.J2], "*", color="C3", ms=16, label="knee")
    if schedule and schedule.get("J1") is not None:
        ax.plot([schedule["J1"]], [schedule["J2"]], "D", color="C2", ms=10, label="fitted schedule")
    if _log_if_wide(g.ok.J1.to_numpy()):
        ax.set_xscale("log")
    if _log_if_wide(g.ok.J2.to_numpy()):
        ax.set_yscale("log")
    ax.set_xlabel("J1 = J_m: distance and speed tracking + input effort [-]")
    ax.set_ylabel("J2 = J_f + J_b: fuel and SOC tracking [-]")
    ax.set_title(f"Front of P1, {g.label}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _ternary_xy(a: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    a1, a2, a3 = (a[f"alpha{i}_nominal"].to_numpy(dtype=float) for i in (1, 2, 3))
    return a2 + 0.5 * a3, a3 * np.sqrt(3) / 2


def _ternary_figure(g: GroupView, path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6))
    x, y = _ternary_xy(g.ok)
    fx, fy = _ternary_xy(g.front)
    for ax, col, label in zip(axes, ("J1", "J2", "fuel_g"), ("J1 = J_m", "J2 = J_f + J_b", "fuel [g]")):
        vals = g.ok[col].to_numpy(dtype=float)
        norm = LogNorm(vmin=vals.min(), vmax=vals.max()) if _log_if_wide(vals) else Normalize(vals.min(), vals.max())
        sc = ax.scatter(x, y, c=vals, cmap="viridis", norm=norm, s=60)
        ax.scatter(fx, fy, s=150, facecolors="none", edgecolors="C3", linewidths=1.5, label="front")
        ax.plot([0, 1, 0.5, 0], [0, 0, np.sqrt(3) / 2, 0], "k-", lw=0.8)
        ax.text(-0.04, -0.06, "a1 = 1\n(tracking)", ha="center", va="top", fontsize=8)
        ax.text(1.04, -0.06, "a2 = 1\n(fuel)", ha="center", va="top", fontsize=8)
        ax.text(0.5, np.sqrt(3) / 2 + 0.03, "a3 = 1 (SOC)", ha="center", va="bottom", fontsize=8)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(label, pad=22)
        fig.colorbar(sc, ax=ax, shrink=0.7)
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Weights, {g.label}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _pairs_figure(g: GroupView, path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    front_ids = set(g.front.run_id)
    is_front = g.ok.run_id.isin(front_ids).to_numpy()
    for ax, (a, b) in zip(axes, (("J_m", "J_f"), ("J_m", "J_b"), ("J_f", "J_b"))):
        ax.scatter(g.ok[a][~is_front], g.ok[b][~is_front], s=16, c="0.6", label="run")
        ax.scatter(g.ok[a][is_front], g.ok[b][is_front], s=24, c="C0", label="front of P1")
        if _log_if_wide(g.ok[a].to_numpy()):
            ax.set_xscale("log")
        if _log_if_wide(g.ok[b].to_numpy()):
            ax.set_yscale("log")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Objectives, {g.label}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _drivers_text(g: GroupView) -> str:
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


def _answer_text(g: GroupView, distance_m: dict[str, float]) -> str:
    if g.knee is None or g.front.empty:
        return "No successful run, so no front: see the failures below."
    k = g.knee
    dist = distance_m.get(g.key, float("nan"))
    lo_j1 = g.front.iloc[0]
    lo_j2 = g.front.sort_values("J2").iloc[0]
    pts = np.array(g.ok[["J1", "J2"]], dtype=float)
    hv = hypervolume(normalise(pts), np.array([HV_REFERENCE, HV_REFERENCE]))

    def w(r: pd.Series) -> str:
        return f"({r.alpha1_nominal:.2f}, {r.alpha2_nominal:.2f}, {r.alpha3_nominal:.2f})"

    return (
        f"The knee of the front is at weights {w(k)}: fuel {k.fuel_g:.1f} g "
        f"({liters_per_100km(k.fuel_g, dist):.2f} L/100 km; SOC-corrected {k.fuel_corrected_g:.1f} g), "
        f"RMS speed error {k.rms_speed_error_mps:.3f} m/s, final SOC {k.soc_final:.3f}, max |I_b| "
        f"{k.max_abs_current_a:.0f} A. Towards tracking, weights {w(lo_j1)} give the lowest J1 "
        f"({lo_j1.J1:.4g}, RMS speed error {lo_j1.rms_speed_error_mps:.3f} m/s) at J2 {lo_j1.J2:.4g} "
        f"(fuel {lo_j1.fuel_g:.1f} g); towards energy, weights {w(lo_j2)} give the lowest J2 ({lo_j2.J2:.4g}, "
        f"fuel {lo_j2.fuel_g:.1f} g, final SOC {lo_j2.soc_final:.3f}) at J1 {lo_j2.J1:.4g} (RMS speed error "
        f"{lo_j2.rms_speed_error_mps:.3f} m/s). {len(g.front)} of {len(g.ok)} successful runs are non-dominated; "
        f"normalised hypervolume {hv:.4f} (objectives scaled to [0, 1] by this group's runs, reference "
        f"({HV_REFERENCE}, {HV_REFERENCE}))."
    )


def _front_table(groups: list[GroupView], distance_m: dict[str, float], schedule: dict[str, Any] | None) -> str:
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
                "front": f"{label}: fitted schedule",
                "a1": float("nan"), "a2": float("nan"), "a3": float("nan"),
                "J1": schedule["J1"], "J2": schedule["J2"],
                "fuel [g]": k["fuel_g"],
                "fuel [L/100 km]": liters_per_100km(k["fuel_g"], distance_m.get(schedule["group_key"], float("nan"))),
                "SOC-corrected fuel [g]": k["fuel_corrected_g"], "final SOC": k["soc_final"],
                "max |I_b| [A]": k["max_abs_current_a"], "RMS speed error [m/s]": k["rms_speed_error_mps"],
                "fallbacks": int(k["fallbacks"]), "run_id": "schedule",
            }
        )  # fmt: skip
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
        listed = "; ".join(f"{n} x {html.escape(str(m)) or 'no message'}" for m, n in reasons.items())
        text = f"{len(failed)} of {len(table)} runs failed and are left out of the fronts: {listed}."
    return text + f" Solver fallbacks (the shifted previous plan applied) over all runs: {fallbacks} steps."


def _baselines_figure(g: GroupView, base: pd.DataFrame, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7.5, 5))
    ax.scatter(g.ok.rms_speed_error_mps, g.ok.fuel_corrected_g, s=16, c="0.65", label="MOMPC runs")
    ax.scatter(g.front.rms_speed_error_mps, g.front.fuel_corrected_g, s=26, c="C0", label="front of P1")
    markers = {
        "dp_charge_sustaining": "P",
        "dp_at_knee_final_soc": "X",
        "thermostat": "s",
        "ecms_charge_sustaining": "^",
    }
    for i, (_, r) in enumerate(base.iterrows()):
        ax.plot([r.rms_speed_error_mps], [r.fuel_corrected_g], markers.get(r.controller, "o"), color=f"C{i + 1}",
                ms=11, label=str(r.controller))  # fmt: skip
    if _log_if_wide(g.ok.rms_speed_error_mps.to_numpy()):
        ax.set_xscale("log")
    ax.set_xlabel("RMS speed error [m/s]")
    ax.set_ylabel("SOC-corrected fuel [g]")
    ax.set_title(f"Fuel against tracking, with reference points, {g.label}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _baselines_table(base: pd.DataFrame) -> str:
    cols = ["controller", "cycle", "fuel_g", "fuel_corrected_g", "soc_final", "rms_speed_error_mps", "J1", "J2",
            "max_abs_current_a", "speed_source"]  # fmt: skip
    return base[[c for c in cols if c in base.columns]].to_html(
        index=False, classes="sortable", float_format=lambda x: f"{x:.5g}", border=0
    )


def _schedule_text(schedule: dict[str, Any] | None) -> str:
    if not schedule:
        return ""
    p, c = schedule["schedule"], schedule["comparison"]
    text = (
        f"A logistic weight schedule was fitted ({schedule['criterion']} criterion, "
        f"{schedule['evaluations_used']} closed loops) on front {schedule['group_key']}: k = {p['steepness']:.4g}, "
        f"e0 = {p['midpoint']:.4g}, a1 between {p['alpha1_low']:.3f} and {p['alpha1_high']:.3f}, fuel share "
        f"{p['fuel_share']:.3f}. Its run has J1 {schedule['J1']:.5g} and J2 {schedule['J2']:.5g} "
        f"(knee: J1 {schedule['knee']['J1']:.5g}, J2 {schedule['knee']['J2']:.5g}); it dominates "
        f"{len(c['dominates_static_runs'])} static runs and is dominated by {len(c['dominated_by_static_runs'])}."
    )
    if c.get("J2_offset_from_front") is not None:
        text += f" At equal J1 its J2 is {c['J2_offset_from_front']:+.4g} from the static front (interpolated)."
    m = c.get("static_at_mean_weights", {})
    if m.get("status") == "ok":
        w = m["weights"]
        text += (
            f" Control: the schedule's mean weights ({w[0]:.3f}, {w[1]:.3f}, {w[2]:.3f}) held fixed give J1 "
            f"{m['J1']:.5g}, J2 {m['J2']:.5g}; where these match the schedule's, its gain comes from the level of "
            f"the weights, which the lattice did not sample, rather than from varying them."
        )
    return text


def build_report(results_dir: str | Path, out_dir: str | Path) -> Path:
    """Write ``index.html`` and its PNGs for the sweep in ``results_dir``; returns the page's path."""
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    table = load_results(results_dir)
    meta_path = results_dir / "sweep.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    schedule_path = results_dir / "schedule.json"
    schedule = json.loads(schedule_path.read_text()) if schedule_path.is_file() else None
    base_path = results_dir / "baselines.csv"
    baselines = pd.read_csv(base_path) if base_path.is_file() else None
    if baselines is not None and "fuel_g" in baselines.columns:
        baselines = baselines[pd.to_numeric(baselines.fuel_g, errors="coerce").notna()]
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = _groups(table, meta)
    scenarios = meta.get("group_scenarios", {})
    distance_m: dict[str, float] = {}
    views = []
    for i, g in enumerate(groups):
        front_png, ternary_png, pairs_png = f"front_{i}.png", f"weights_{i}.png", f"objectives_{i}.png"
        sched = schedule if schedule and schedule.get("group_key") == g.key else None
        if not g.ok.empty:
            _front_figure(g, out_dir / front_png, sched)
            _ternary_figure(g, out_dir / ternary_png)
            _pairs_figure(g, out_dir / pairs_png)
        base_png = None
        if baselines is not None and not g.ok.empty:
            mine = baselines[
                (baselines.group == int(g.key.split(":")[0])) & (baselines.cycle == g.key.split(":", 1)[1])
            ]
            if not mine.empty:
                base_png = f"baselines_{i}.png"
                _baselines_figure(g, mine, out_dir / base_png)
        runs = []
        if g.knee is not None:
            scenario = scenario_from_dict(scenarios[g.key]) if g.key in scenarios else scenario_from_dict({})
            picks = [("knee", g.knee), ("lowest J1 (tracking end)", g.front.iloc[0])]
            picks.append(("lowest J2 (energy end)", g.front.sort_values("J2").iloc[0]))
            for j, (title, row) in enumerate(picks):
                try:
                    traj = read_trajectory(results_dir, row.run_id)
                except ConfigError:
                    continue
                distance_m.setdefault(g.key, float(traj.ref_position_m.iloc[-1]))
                w = f"({row.alpha1_nominal:.2f}, {row.alpha2_nominal:.2f}, {row.alpha3_nominal:.2f})"
                paths = write_run_figures(traj, scenario, out_dir, prefix=f"g{i}_r{j}_", title=f"{title}, weights {w}")
                runs.append({"title": f"{title}, weights {w}", "images": [p.name for p in paths]})
        views.append(
            {
                "label": g.label,
                "answer": _answer_text(g, distance_m),
                "front_png": front_png,
                "ternary_png": ternary_png,
                "pairs_png": pairs_png,
                "drivers": _drivers_text(g),
                "runs": runs,
                "has_schedule": sched is not None,
                "baselines_png": base_png,
            }
        )
    env = Environment(loader=PackageLoader("pareto_shev", "templates"), autoescape=select_autoescape(["html"]))
    first_scenario = next(iter(scenarios.values()), {})
    page = env.get_template("report.html.j2").render(
        name=meta.get("name", results_dir.name),
        generated=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        results_dir=str(results_dir),
        groups=views,
        failures_text=_failures_text(table),
        schedule_text=_schedule_text(schedule),
        baselines_table=_markup(_baselines_table(baselines)) if baselines is not None and len(baselines) else "",
        front_table=_markup(_front_table(groups, distance_m, schedule)),
        fuel_density=FUEL_DENSITY_KG_PER_L,
        versions=", ".join(f"{k} {v}" for k, v in meta.get("versions", {}).items()),
        elapsed=f"{meta.get('elapsed_s', float('nan')):.1f}",
        normalisation=meta.get("normalisation_note", meta.get("normalisation", "unknown")),
        definition=json.dumps(meta.get("definition", {}), indent=2),
        scenario=json.dumps(first_scenario, indent=2),
    )
    index = out_dir / "index.html"
    index.write_text(page)
    return index


def _markup(text: str):
    from markupsafe import Markup

    return Markup(text)
