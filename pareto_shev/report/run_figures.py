"""The paper's Figures 3 to 5 for one run, as matplotlib figures or PNG files.

Figures are made through matplotlib's object API (``Figure``), so the global backend is never touched.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from pareto_shev.config.scenario import Scenario
from pareto_shev.files import write_with
from pareto_shev.model.scenario_powertrain import resolve_case


def _save_png(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=80, format="png")


def figure_states(traj: pd.DataFrame, title: str = "") -> Figure:
    """Figure 3: distance and speed against the reference."""
    fig = Figure(figsize=(8, 5.5))
    (ax1, ax2) = fig.subplots(2, 1, sharex=True)
    t = traj.time_s
    ax1.plot(t, traj.ref_position_m / 1000, "k--", lw=1, label="reference")
    ax1.plot(t, traj.position_m / 1000, "C0", lw=1.2, label="vehicle")
    ax1.set_ylabel("distance [km]")
    ax1.legend(loc="upper left")
    ax2.plot(t, traj.ref_speed_mps, "k--", lw=1, label="reference")
    ax2.plot(t, traj.speed_mps, "C0", lw=1.2, label="vehicle")
    ax2.set_ylabel("speed [m/s]")
    ax2.set_xlabel("time [s]")
    ax2.legend(loc="upper left")
    fig.suptitle(title or "Distance and speed")
    fig.tight_layout()
    return fig


def figure_powers(traj: pd.DataFrame, title: str = "") -> Figure:
    """Figure 4: requested power P_r, battery power P_b, engine power P_e (and friction)."""
    fig = Figure(figsize=(8, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    t = traj.time_s
    axes[0].plot(t, traj.power_request_kw, "C3", lw=1, label="$P_r$")
    if (traj.brake_power_kw < 0).any():
        axes[0].plot(t, traj.brake_power_kw, "C7", lw=1, label="friction brake")
        axes[0].legend(loc="upper right")
    axes[0].set_ylabel("$P_r$ [kW]")
    axes[1].plot(t, traj.battery_power_kw, "C0", lw=1)
    axes[1].set_ylabel("$P_b$ [kW]")
    axes[2].plot(t, traj.engine_power_kw, "C2", lw=1)
    axes[2].set_ylabel("$P_e$ [kW]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.axhline(0, color="k", lw=0.5)
    fig.suptitle(title or "Power split")
    fig.tight_layout()
    return fig


def figure_battery_fuel(traj: pd.DataFrame, scenario: Scenario, title: str = "") -> Figure:
    """Figure 5: SOC, battery current with its limits, fuel rate."""
    b = resolve_case(scenario).powertrain.battery
    fig = Figure(figsize=(8, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    t = traj.time_s
    axes[0].plot(t, traj.soc, "C0", lw=1.2)
    axes[0].axhline(scenario.controller.soc_ref, color="k", ls="--", lw=0.8, label="$SOC_r$")
    axes[0].set_ylabel("SOC [-]")
    axes[0].legend(loc="upper right")
    axes[1].plot(t, traj.battery_current_a, "C1", lw=1)
    for lim in (b.current_min_a, b.current_max_a):
        axes[1].axhline(lim, color="r", ls=":", lw=1)
    axes[1].set_ylabel("$I_b$ [A]")
    axes[2].plot(t, traj.fuel_rate_gps, "C2", lw=1)
    axes[2].set_ylabel("fuel rate [g/s]")
    axes[2].set_xlabel("time [s]")
    fig.suptitle(title or "Battery and fuel")
    fig.tight_layout()
    return fig


def write_run_figures(
    traj: pd.DataFrame, scenario: Scenario, out_dir: Path, prefix: str = "", title: str = ""
) -> list[Path]:
    """Write Figures 3-5 as ``{prefix}fig3_states.png`` etc.; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = {
        "fig3_states": figure_states(traj, title),
        "fig4_powers": figure_powers(traj, title),
        "fig5_battery_fuel": figure_battery_fuel(traj, scenario, title),
    }
    paths = []
    for name, fig in figs.items():
        path = out_dir / f"{prefix}{name}.png"
        write_with(path, functools.partial(_save_png, fig))
        paths.append(path)
    return paths
