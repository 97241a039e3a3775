"""Closed-loop objectives and KPIs computed from a trajectory table (unweighted by the alphas).

J_m = sum_{t=0..T} |x(t) - x_d(t)|_Q^2 + sum_{t=0..T-1} S u(t)^2
J_f = sum_{t=0..T-1} R (dt mdot_f(t))^2
J_b = sum_{t=0..T} P (SOC(t) - SOC_r)^2
J1 = J_m, J2 = J_f + J_b
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.model.powertrain import Powertrain
from pareto_shev.model.scenario_powertrain import Case, resolve_case

CURRENT_LIMIT_FRACTION = 0.999
"""A step counts as 'at the current limit' when |I_b| >= this fraction of the limit."""


def engine_use(traj: pd.DataFrame, dt_s: float, distance_m: float) -> dict[str, float]:
    """How the run used its engine: starts (and those the plant forced), time on, starts per km, start fuel."""
    inputs = traj.iloc[:-1]
    starts = int(inputs["engine_start"].fillna(False).sum())
    return {
        "engine_starts": starts,
        "engine_forced_starts": int(inputs["engine_forced_start"].fillna(False).sum()),
        "engine_on_s": float(inputs["engine_on"].fillna(False).sum()) * dt_s,
        "engine_starts_per_km": starts / max(distance_m / 1000.0, 1e-9),
        "start_fuel_g": float(np.sum(inputs["start_fuel_g"].to_numpy(float))),
    }


def objectives(traj: pd.DataFrame, scenario: Scenario) -> dict[str, float]:
    """J_m (with its tracking and effort parts), J_f, J_b, J1 and J2 of a trajectory."""
    c = scenario.controller
    es = traj["position_m"].to_numpy() - traj["ref_position_m"].to_numpy()
    ev = traj["speed_mps"].to_numpy() - traj["ref_speed_mps"].to_numpy()
    u = traj["accel_mps2"].to_numpy()[:-1]
    fuel_step = traj["fuel_rate_gps"].to_numpy()[:-1] * c.dt_s
    soc = traj["soc"].to_numpy()
    j_track = float(c.q_position_per_m2 * np.sum(es**2) + c.q_speed_per_mps2 * np.sum(ev**2))
    j_effort = float(c.s_accel * np.sum(u**2))
    j_m = j_track + j_effort
    j_f = float(c.r_fuel_per_g2 * np.sum(fuel_step**2))
    j_b = float(c.p_soc * np.sum((soc - c.soc_ref) ** 2))
    return {
        "J_m": j_m,
        "J_m_tracking": j_track,
        "J_m_effort": j_effort,
        "J_f": j_f,
        "J_b": j_b,
        "J1": j_m,
        "J2": j_f + j_b,
    }


def soc_correction_factor_g_per_kj(subject: Scenario | Case) -> float:
    """Fuel that replaces one kJ of battery energy: the genset's marginal fuel at its most efficient power
    (alpha for the paper's linear map) [g/kJ].

    SAE J1711-style net-energy-change correction: a run that ends with less charge is charged
    the fuel the engine would burn (at that marginal rate, charging losses ignored) to put
    that energy back, so runs ending at different SOC compare fairly.
    """
    return resolve_case(subject).powertrain.marginal_fuel_g_per_kj()


def battery_life(traj: pd.DataFrame, powertrain: Powertrain, distance_m: float) -> dict[str, float]:
    """``battery_life_used_ppm`` and ``battery_life_km`` of a trajectory: row k's current held from row k's time to
    row k+1's, worn by the powertrain's life model."""
    current = traj["battery_current_a"].to_numpy(float)[:-1]
    dt = np.diff(traj["time_s"].to_numpy(float))
    used = powertrain.battery_life.life_used(current, dt, powertrain.battery.capacity_c / 3600.0)
    return {
        "battery_life_used_ppm": 1e6 * used,
        "battery_life_km": distance_m / 1000.0 / used if used > 0 else math.nan,
    }


def closed_loop_summary(traj: pd.DataFrame, subject: Scenario | Case, *, cycle_name: str) -> dict[str, Any]:
    """Objectives, the KPIs read off the trajectory, and the scenario as run (the behaviour audit and the energy
    KPI are the evaluation step's: ``simulation.evaluation``)."""
    case = resolve_case(subject)
    scenario = case.scenario
    c, batt = scenario.controller, case.powertrain.battery
    inputs = traj.iloc[:-1]
    current = inputs["battery_current_a"].to_numpy()
    limit = np.where(current >= 0, batt.current_max_a, -batt.current_min_a)
    solve = inputs["solve_time_s"].to_numpy()
    ev = traj["speed_mps"] - traj["ref_speed_mps"]
    es = traj["position_m"] - traj["ref_position_m"]
    out: dict[str, Any] = {"cycle": cycle_name, "steps": int(len(inputs))}
    out.update(objectives(traj, scenario))
    distance_m = float(traj["position_m"].iloc[-1] - traj["position_m"].iloc[0])
    use = engine_use(traj, c.dt_s, distance_m)
    fuel_g = float(np.sum(inputs["fuel_rate_gps"]) * c.dt_s) + use["start_fuel_g"]
    battery_kj = batt.chemical_energy_kj(traj["soc"].to_numpy(float), current, c.dt_s)
    life = battery_life(traj, case.powertrain, distance_m)
    out.update(
        {
            "fuel_g": fuel_g,
            **use,
            "battery_energy_used_kj": battery_kj,
            "fuel_corrected_g": fuel_g + soc_correction_factor_g_per_kj(case) * battery_kj,
            "distance_m": distance_m,
            "soc_initial": float(traj["soc"].iloc[0]),
            "soc_final": float(traj["soc"].iloc[-1]),
            "max_abs_current_a": float(np.max(np.abs(current))) if current.size else 0.0,
            "rms_speed_error_mps": float(np.sqrt(np.mean(ev**2))),
            "max_abs_position_error_m": float(np.max(np.abs(es))),
            "final_position_error_m": float(es.iloc[-1]),
            "steps_at_current_limit": int(np.sum(np.abs(current) >= CURRENT_LIMIT_FRACTION * limit)),
            "fallbacks": int(inputs["fallback"].fillna(False).sum()),
            "accel_cut_steps": int(inputs["accel_cut"].fillna(False).sum()),
            "friction_steps": int(np.sum(inputs["brake_power_kw"].to_numpy() < -1e-9)),
            "friction_energy_kj": float(-np.sum(inputs["brake_power_kw"]) * c.dt_s),
            "solve_time_median_s": float(np.median(solve)) if solve.size else 0.0,
            "solve_time_p95_s": float(np.percentile(solve, 95)) if solve.size else 0.0,
            "sqp_iterations_mean": float(inputs["sqp_iterations"].astype(float).mean()) if len(inputs) else 0.0,
            **life,
        }
    )
    out["weights"] = scenario.weights.to_dict()
    out["scenario"] = scenario_record(scenario)
    out["powertrain"] = case.powertrain.describe()
    return out


def scenario_record(scenario: Scenario) -> dict[str, Any]:
    """The scenario as ``summary.json`` records it: its ``vehicle``, ``engine`` and ``battery`` tables only where
    they are the powertrain (``powertrain = "paper"``); another powertrain's numbers are under ``powertrain``."""
    doc = scenario.to_dict()
    if scenario.powertrain != "paper":
        for table in ("vehicle", "engine", "battery"):
            doc.pop(table, None)
    return doc
