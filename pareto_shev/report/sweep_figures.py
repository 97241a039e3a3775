"""Figures of a sweep's fronts (PNG): the front of P1, the weight simplex, the objective projections,
and the reference points. Made through matplotlib's object API, so the global backend is never touched.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from pareto_shev.analysis.fronts import front_objectives, front_rows, knee_row, ok_runs
from pareto_shev.files import write_with
from pareto_shev.studies.results_dir import group_key


@dataclass
class FrontView:
    """One front of a sweep as the report shows it: its runs, successful runs, non-dominated runs, knee."""

    key: str
    label: str
    rows: pd.DataFrame
    ok: pd.DataFrame
    front: pd.DataFrame
    knee: pd.Series | None
    objectives: tuple[str, str] = ("J1", "J2")


def front_views(table: pd.DataFrame, labels: dict[str, str]) -> list[FrontView]:
    """Each (group, cycle) of ``table`` as the report shows it: its runs, ok runs, front and knee."""
    out = []
    for (group, cycle), sub in table.groupby(["group", "cycle"], sort=True):
        ok = ok_runs(sub)
        key = group_key(group, cycle)
        obj = front_objectives(sub)
        label = labels.get(key, str(cycle))
        if "objective_set" in sub and sub.objective_set.notna().any() and "objectives" not in label:
            label += f", {sub.objective_set.dropna().iloc[0]} objective set"
        out.append(FrontView(key, label, sub, ok, front_rows(ok, obj), knee_row(ok, obj), obj))
    return out


def _log_if_wide(values: np.ndarray) -> bool:
    v = values[np.isfinite(values) & (values > 0)]
    return v.size > 1 and v.max() / v.min() > 50


AXIS_LABELS = {
    "J1": "J1 = J_m: distance and speed tracking + input effort [-]",
    "J2": "J2 = J_f + J_b: fuel and SOC tracking [-]",
    "fuel_equivalent_g": "equivalent fuel (DP-valued charge) [g]",
    "rms_speed_error_mps": "RMS speed error [m/s]",
    "battery_life_km": "battery cycle life at the run's wear [km]",
}


def front_figure(g: FrontView, path: Path, schedule: dict[str, Any] | None) -> None:
    x, y = g.objectives
    fig = Figure(figsize=(7.5, 5))
    ax = fig.subplots()
    if "is_admissible" in g.rows:
        out = g.rows[(g.rows.status == "ok") & ~g.rows.is_admissible.fillna(False).astype(bool)]
        if len(out):
            ax.scatter(out[x], out[y], s=18, facecolors="none", edgecolors="0.5", label="inadmissible (does not drive)")
    ax.scatter(g.ok[x], g.ok[y], s=18, c="0.65", label="admissible runs")
    ax.plot(g.front[x], g.front[y], "o-", color="C0", ms=5, label="non-dominated")
    flagged = g.ok[g.ok.get("audit_flags", pd.Series("", index=g.ok.index)).fillna("").astype(str) != ""]
    if len(flagged):
        ax.scatter(flagged[x], flagged[y], s=40, marker="x", c="C1", label="audit flags (games its objective)")
    if g.knee is not None:
        ax.plot([g.knee[x]], [g.knee[y]], "*", color="C3", ms=16, label="knee")
    if schedule and schedule.get("J1") is not None and (x, y) == ("J1", "J2"):
        ax.plot([schedule["J1"]], [schedule["J2"]], "D", color="C2", ms=10, label="tuned schedule")
    if _log_if_wide(g.ok[x].to_numpy()):
        ax.set_xscale("log")
    if _log_if_wide(g.ok[y].to_numpy()):
        ax.set_yscale("log")
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    ax.set_title(f"Front of P1, {g.label}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=80))


PHYSICAL_COLUMNS_MAX = 3
"""Panels per row of the physical-plane figure: one row per cycle, at most this many groups side by side."""


def physical_rows(groups: list[FrontView]) -> list[list[FrontView]]:
    """The physical figure's panels: one row per cycle (in the order the cycles first appear), its groups side by
    side, wrapped after ``PHYSICAL_COLUMNS_MAX`` (four groups of two sets on two cycles: two rows of two, readable,
    instead of one row of four)."""
    by_cycle: dict[str, list[FrontView]] = {}
    for g in groups:
        by_cycle.setdefault(g.key.partition(":")[2], []).append(g)
    rows = []
    for members in by_cycle.values():
        rows += [members[i : i + PHYSICAL_COLUMNS_MAX] for i in range(0, len(members), PHYSICAL_COLUMNS_MAX)]
    return rows


def _panels(groups: list[FrontView]) -> tuple[Figure, list[tuple[Any, FrontView]]]:
    """A figure of one panel per group, laid out by :func:`physical_rows`, and each group's axes."""
    rows = physical_rows(groups)
    ncols = max(len(r) for r in rows)
    fig = Figure(figsize=(5.5 * ncols, 4.2 * len(rows)))
    grid = np.atleast_2d(fig.subplots(len(rows), ncols, squeeze=False))
    placed = []
    for r, row in enumerate(rows):
        for c in range(ncols):
            if c < len(row):
                placed.append((grid[r, c], row[c]))
            else:
                grid[r, c].set_visible(False)
    return fig, placed


def _audit_scatter(ax: Any, ok: pd.DataFrame, x: str, y: str) -> None:
    """Clean runs as dots, runs the audit flags as crosses."""
    flags = ok.get("audit_flags", pd.Series("", index=ok.index)).fillna("").astype(str) != ""
    ax.scatter(ok[x][~flags], ok[y][~flags], s=22, c="C0", label="clean runs")
    ax.scatter(ok[x][flags], ok[y][flags], s=36, marker="x", c="C1", label="audit flags")


def _finish_axes(ax: Any, title: str, legend_size: int) -> None:
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size)


def _save(fig: Figure, title: str, path: Path) -> bool:
    """The figure titled, laid out and written (atomically); True."""
    fig.suptitle(title)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))
    return True


def physical_figure(groups: list[FrontView], path: Path, picks: dict[str, tuple[pd.Series | None, float]]) -> bool:
    """Every group's admissible runs in the physical plane (RMS speed error, equivalent fuel), side by side, with
    the pick and its tracking bound (``picks``: group key -> (pick, bound)). False when no run has the KPI."""
    shown = [g for g in groups if "fuel_equivalent_g" in g.ok and g.ok.fuel_equivalent_g.notna().any()]
    if not shown:
        return False
    fig, placed = _panels(shown)
    for ax, g in placed:
        ok = g.ok[g.ok.fuel_equivalent_g.notna()]
        _audit_scatter(ax, ok, "rms_speed_error_mps", "fuel_equivalent_g")
        if g.knee is not None:
            ax.plot(
                [g.knee.rms_speed_error_mps],
                [g.knee.fuel_equivalent_g],
                "*",
                color="C3",
                ms=16,
                label=f"knee of P1 ({g.objectives[0]}, {g.objectives[1]})",
            )
        pick, bound = picks.get(g.key, (None, float("nan")))
        if np.isfinite(bound):
            ax.axvline(bound, color="C2", ls="--", lw=1, label=f"pick's tracking bound {bound:.3f} m/s")
        if pick is not None:
            ax.plot([pick.rms_speed_error_mps], [pick.fuel_equivalent_g], "D", color="C2", ms=9, label="pick")
        if _log_if_wide(ok.rms_speed_error_mps.to_numpy()):
            ax.set_xscale("log")
        ax.set_xlabel(AXIS_LABELS["rms_speed_error_mps"])
        ax.set_ylabel(AXIS_LABELS["fuel_equivalent_g"])
        _finish_axes(ax, g.label, 7)
    return _save(fig, "Tracking against equivalent fuel: every admissible run", path)


def life_figure(
    groups: list[FrontView],
    path: Path,
    picks: dict[str, tuple[pd.Series | None, float]],
    bounds: pd.DataFrame | None = None,
) -> bool:
    """The fuel-life plane: per cycle, every group's admissible runs (the distance the pack lasts at the run's wear
    against equivalent fuel), one colour per group, the picks as diamonds; with ``bounds`` (``life.csv``), each
    run's DP bound at its wear beside it (the run's fuel above its bound, carried to the equivalent-fuel axis).
    False when no run has both."""
    above = {}
    if bounds is not None and "fuel_above_bound_pct" in bounds:
        known = bounds.dropna(subset=["fuel_g", "dp_fuel_bound_at_wear_g"])
        above = dict(zip(known.run_id, known.fuel_g - known.dp_fuel_bound_at_wear_g))

    def has_both(g: FrontView) -> bool:
        cols = ("fuel_equivalent_g", "battery_life_km")
        return all(c in g.ok for c in cols) and g.ok[list(cols)].notna().all(axis=1).any()

    by_cycle: dict[str, list[FrontView]] = {}
    for g in groups:
        if has_both(g):
            by_cycle.setdefault(g.key.partition(":")[2], []).append(g)
    if not by_cycle:
        return False
    most = max(len(m) for m in by_cycle.values())
    below = most > 4  # many groups: the legend under the plane, not over the runs
    fig = Figure(figsize=(6.5 * len(by_cycle), 4.8 + (0.2 * most if below else 0.0)))
    axes = np.atleast_1d(fig.subplots(1, len(by_cycle), squeeze=False)[0])
    for ax, (cycle, members) in zip(axes, by_cycle.items()):
        for j, g in enumerate(members):
            ok = g.ok[g.ok.fuel_equivalent_g.notna() & g.ok.battery_life_km.notna()]
            colour = f"C{j % 10}" if len(members) <= 10 else colormaps["tab20"](j % 20)
            name = g.label.removeprefix(cycle).replace("(", "").replace(")", "").strip(" ,") or cycle
            name = re.sub(r"[\w]+(?:\.[\w]+)*\.(\w+) =", r"\1 =", name)  # a dotted field by its last part
            ax.scatter(ok.battery_life_km / 1000.0, ok.fuel_equivalent_g, s=20, color=colour, label=name)
            bounded = ok[ok.run_id.isin(above)]
            if not bounded.empty:
                gap = bounded.run_id.map(above).to_numpy(float)
                ax.scatter(
                    bounded.battery_life_km / 1000.0, bounded.fuel_equivalent_g - gap, s=30, marker="_", color=colour
                )
            pick = picks.get(g.key, (None, float("nan")))[0]
            if pick is not None:
                ax.plot([pick.battery_life_km / 1000.0], [pick.fuel_equivalent_g], "D", color=colour, ms=9, mec="k")
        ax.set_xlabel("battery cycle life at the run's wear [1000 km]")
        ax.set_ylabel(AXIS_LABELS["fuel_equivalent_g"])
        title = f"{cycle}: diamonds are the picks" + (
            "; dashes the DP's least fuel at each run's wear" if above else ""
        )
        _finish_axes(ax, title, 6)
        if below:
            ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    return _save(fig, "Battery life against equivalent fuel: every admissible run (cycle ageing only)", path)


def exploration_figure(adaptive: dict[str, Any], labels: dict[str, str], path: Path) -> bool:
    """The adaptive sweep's trail: each group's front hypervolume (normalised by its own extremes) after each
    round against the runs so far. False when the sweep was not adaptive."""
    rounds = adaptive.get("rounds") or []
    if not rounds:
        return False
    fig = Figure(figsize=(6, 3))
    ax = fig.subplots()
    for key in adaptive.get("stop_reason", {}) or rounds[-1]["runs"]:
        pts = [(r["runs"].get(key), r["hypervolume"].get(key)) for r in rounds]
        pts = [(n, hv) for n, hv in pts if n is not None and hv is not None]
        if pts:
            ax.plot(*zip(*pts), "o-", ms=3, label=labels.get(key, key))
    ax.set_xlabel("closed loops run in the group")
    ax.set_ylabel("front hypervolume (self-normalised)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))
    return True


def _ternary_xy(a: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    a1, a2, a3 = (a[f"alpha{i}_nominal"].to_numpy(dtype=float) for i in (1, 2, 3))
    return a2 + 0.5 * a3, a3 * np.sqrt(3) / 2


def ternary_figure(g: FrontView, path: Path) -> None:
    fig = Figure(figsize=(14, 4.6))
    axes = fig.subplots(1, 3)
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
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=80))


def pairs_figure(g: FrontView, path: Path) -> None:
    fig = Figure(figsize=(14, 4.2))
    axes = fig.subplots(1, 3)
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
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=80))


def baselines_figure(g: FrontView, base: pd.DataFrame, path: Path) -> None:
    fig = Figure(figsize=(7.5, 5))
    ax = fig.subplots()
    ax.scatter(g.ok.rms_speed_error_mps, g.ok.fuel_corrected_g, s=16, c="0.65", label="MOMPC runs")
    ax.scatter(g.front.rms_speed_error_mps, g.front.fuel_corrected_g, s=26, c="C0", label="front of P1")
    markers = {
        "dp_charge_sustaining": "P",
        "dp_at_knee_final_soc": "X",
        "thermostat": "s",
        "ecms_charge_sustaining": "^",
    }
    for i, (_, r) in enumerate(base.iterrows()):
        ax.plot(
            [r.rms_speed_error_mps],
            [r.fuel_corrected_g],
            markers.get(r.controller, "o"),
            color=f"C{i + 1}",
            ms=11,
            label=str(r.controller),
        )
    if _log_if_wide(g.ok.rms_speed_error_mps.to_numpy()):
        ax.set_xscale("log")
    ax.set_xlabel("RMS speed error [m/s]")
    ax.set_ylabel("SOC-corrected fuel [g]")
    ax.set_title(f"Fuel against tracking, with reference points, {g.label}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=80))
