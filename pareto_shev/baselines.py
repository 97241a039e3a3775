"""Energy-management baselines on the same exact plant: a thermostat rule and ECMS.

Both drive a given speed trace (by default the cycle itself, tracked exactly: accel(t) =
(v(t+1) - v(t)) / dt) and decide only the power split, through the plant's power manager
(the engine takes demand - P_b,cmd within its limits, the battery the rest, friction any braking
surplus). Their trajectories have the same columns as a closed-loop run.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pareto_shev import battery as bat
from pareto_shev.closed_loop import PLANT_RECORD_COLUMNS, TRAJECTORY_COLUMNS, prepare_cycle, trajectory_frame
from pareto_shev.cycles import Cycle
from pareto_shev.errors import ConfigError
from pareto_shev.objectives import closed_loop_summary
from pareto_shev.params import Scenario
from pareto_shev.plant import Plant, PlantState

BatteryDecision = Callable[[int, float, float], float]
"""(t, soc, electric demand [kW]) -> battery power command [kW]."""


@dataclass(frozen=True)
class SpeedTrace:
    """Speeds to drive at t = 0..T (from a cycle or a run) with the grade at each sample."""

    name: str
    dt_s: float
    speed_mps: np.ndarray
    grade: np.ndarray
    ref: Cycle  # the cycle, for the reference columns

    @property
    def accel(self) -> np.ndarray:
        return np.diff(self.speed_mps) / self.dt_s


def trace_from_cycle(scenario: Scenario, cycle: Cycle | None = None) -> SpeedTrace:
    cyc = prepare_cycle(scenario, cycle)
    return SpeedTrace(cyc.name, cyc.dt_s, cyc.speed_mps.copy(), cyc.grade.copy(), cyc)


def trace_from_trajectory(scenario: Scenario, trajectory: pd.DataFrame) -> SpeedTrace:
    """The speed a run actually drove (so a baseline moves exactly as that run did)."""
    cyc = prepare_cycle(scenario)
    n = len(trajectory)
    if n != len(cyc.speed_mps):
        raise ConfigError(f"trajectory: {n} rows do not match the scenario's cycle ({len(cyc.speed_mps)} samples)")
    return SpeedTrace(cyc.name, cyc.dt_s, trajectory.speed_mps.to_numpy(float), cyc.grade.copy(), cyc)


def electric_demands_kw(scenario: Scenario, trace: SpeedTrace) -> np.ndarray:
    """Electric power the trace asks at each step, without friction (the plant's exact map)."""
    plant = Plant(scenario)
    return np.array(
        [plant.electric_demand_kw(a, v, g) for a, v, g in zip(trace.accel, trace.speed_mps[:-1], trace.grade[:-1])]
    )


def check_drivable(scenario: Scenario, trace: SpeedTrace) -> np.ndarray:
    """The demands, after checking that the powertrain can deliver every one of them at full charge.

    A demand above the maximum by less than 0.1 % (the rounding of a stored trajectory that ran at
    the limit) is clipped to the maximum; more is an error.
    """
    demand = electric_demands_kw(scenario, trace)
    most = scenario.engine.power_max_kw + scenario.battery.power_max_kw
    over = np.flatnonzero(demand > most * 1.001)
    if over.size:
        t = int(over[0])
        raise ConfigError(
            f"trace {trace.name}: at t = {t * trace.dt_s:g} s the speed trace asks {demand[t]:.1f} kW, more than the "
            f"powertrain's {most:.1f} kW; drive the speed of a closed-loop run instead"
        )
    return np.minimum(demand, most)


def drive(scenario: Scenario, trace: SpeedTrace, decide: BatteryDecision, label: str) -> tuple[pd.DataFrame, dict]:
    """Drive ``trace`` on the plant with battery commands from ``decide``; returns trajectory and summary."""
    plant = Plant(scenario)
    n = len(trace.speed_mps) - 1
    col = {name: i for i, name in enumerate(TRAJECTORY_COLUMNS)}
    rows = np.full((n + 1, len(TRAJECTORY_COLUMNS)), np.nan)
    ref_pos = trace.ref.ref_position_m
    state = PlantState(scenario.position_initial_m, float(trace.speed_mps[0]), scenario.soc_initial)
    accel = trace.accel
    for t in range(n + 1):
        r = rows[t]
        r[col["time_s"]] = t * trace.dt_s
        r[col["ref_position_m"]] = ref_pos[t]
        r[col["ref_speed_mps"]] = trace.ref.speed_mps[t]
        r[col["position_m"]], r[col["speed_mps"]], r[col["soc"]] = state.position_m, state.speed_mps, state.soc
        r[col["grade"]] = trace.grade[t]
        if t == n:
            break
        demand = plant.electric_demand_kw(accel[t], state.speed_mps, trace.grade[t])
        cmd = decide(t, state.soc, demand)
        state, rec = plant.step(state, accel[t], cmd, float(trace.grade[t]))
        for name in PLANT_RECORD_COLUMNS:
            r[col[name]] = getattr(rec, name)
        r[col["accel_cmd_mps2"]] = accel[t]
        r[col["solve_time_s"]] = 0.0
        r[col["fallback"]] = 0.0
        r[col["sqp_iterations"]] = 0
    traj = trajectory_frame(rows, [label] * n + [""])
    summary = closed_loop_summary(traj, scenario, cycle_name=trace.name)
    summary["controller"] = label
    return traj, summary


# --- thermostat ---------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Thermostat:
    """ADVISOR-style series thermostat: the engine runs at ``engine_power_kw`` from when SOC falls
    below ``soc_low`` until it rises above ``soc_high``, and idles otherwise.

    The default engine power is the maximum, the engine's most efficient point for a linear fuel
    map (efficiency P / (alpha P + beta) rises with P).
    """

    soc_low: float = 0.45
    soc_high: float = 0.55
    engine_power_kw: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.soc_low < self.soc_high <= 1:
            raise ConfigError(f"thermostat.soc_low: must satisfy 0 <= soc_low < soc_high <= 1, got {self.soc_low!r}")

    def run(self, scenario: Scenario, trace: SpeedTrace) -> tuple[pd.DataFrame, dict]:
        p_on = scenario.engine.power_max_kw if self.engine_power_kw is None else self.engine_power_kw
        state = {"on": scenario.soc_initial < self.soc_low}

        def decide(t: int, soc: float, demand: float) -> float:
            if soc < self.soc_low:
                state["on"] = True
            elif soc > self.soc_high:
                state["on"] = False
            return demand - (p_on if state["on"] else 0.0)

        return drive(scenario, trace, decide, "thermostat")


# --- ECMS ---------------------------------------------------------------------------------------
def ecms_battery_power_kw(scenario: Scenario, s: float, demand: float, soc: float) -> float:
    """Instantaneous ECMS split: minimise alpha P_e + s alpha V_oc I_b(P_b) / 1000 with P_e + P_b = demand.

    The battery's chemical power V_oc I_b(P_b) is convex, so the optimum is where its slope
    V_oc / sqrt(V_oc^2 - 4000 R_b P_b) equals 1 / s: P_b* = V_oc^2 (1 - s^2) / (4000 R_b) (kW), clipped
    to the engine and battery limits. s < 1 values battery energy below engine energy (discharge),
    s > 1 above it (charge from the engine).
    """
    b, e = scenario.battery, scenario.engine
    v, r = b.open_circuit_voltage_v, b.resistance_ohm
    lo, hi = bat.power_bounds_kw(b, soc, scenario.controller.dt_s)
    if demand <= 0:  # braking: regenerate as much as the battery takes; the engine idles
        return max(demand, lo)
    pb_star = v * v * (1.0 - s * s) / (4000.0 * r)
    pb = min(max(pb_star, demand - e.power_max_kw, lo), min(hi, demand))
    return pb


@dataclass(frozen=True, kw_only=True)
class Ecms:
    """ECMS with a constant equivalence factor, tuned for charge-sustaining operation.

    ``equivalence_factor`` None: bisection on s in [s_min, s_max] so that the final SOC equals
    the target (default the initial SOC), to ``soc_tolerance``.
    """

    equivalence_factor: float | None = None
    target_soc: float | None = None
    s_min: float = 0.0
    s_max: float = 2.0
    soc_tolerance: float = 1e-4
    max_iterations: int = 40

    def run_with(self, scenario: Scenario, trace: SpeedTrace, s: float) -> tuple[pd.DataFrame, dict]:
        def decide(t: int, soc: float, demand: float) -> float:
            return ecms_battery_power_kw(scenario, s, demand, soc)

        traj, summary = drive(scenario, trace, decide, "ecms")
        summary["equivalence_factor"] = s
        return traj, summary

    def run(self, scenario: Scenario, trace: SpeedTrace) -> tuple[pd.DataFrame, dict]:
        if self.equivalence_factor is not None:
            return self.run_with(scenario, trace, self.equivalence_factor)
        target = scenario.soc_initial if self.target_soc is None else self.target_soc
        lo, hi = self.s_min, self.s_max
        best = None
        for _ in range(self.max_iterations):
            mid = 0.5 * (lo + hi)
            traj, summary = self.run_with(scenario, trace, mid)
            best = (traj, summary)
            err = summary["soc_final"] - target
            if abs(err) <= self.soc_tolerance:
                break
            if err < 0:  # ended too low: battery energy must look dearer
                lo = mid
            else:
                hi = mid
        assert best is not None
        best[1]["target_soc"] = target
        return best


BASELINE_COLUMNS = (
    "controller", "group", "cycle", "speed_source", "fuel_g", "fuel_corrected_g", "soc_final", "J_m", "J_f", "J_b",
    "J1", "J2", "rms_speed_error_mps", "max_abs_current_a", "friction_energy_kj", "equivalence_factor",
    "dp_soc_final_target", "time_s",
)  # fmt: skip


def run_baselines(results_dir, *, dp_settings=None, thermostat: Thermostat | None = None) -> pd.DataFrame:
    """DP (charge-sustaining and at the knee's final SOC), thermostat and ECMS for every front of a sweep.

    Each drives the speed the front's knee run drove, so every point moves exactly as the knee
    did and differs only in the power split. Writes ``baselines.csv`` and ``baselines/*.csv``
    into ``results_dir`` and returns the table.
    """
    import json
    import time
    from pathlib import Path

    from pareto_shev.dp import DpSettings, solve_dp
    from pareto_shev.pareto import knee_index
    from pareto_shev.scenario import scenario_from_dict
    from pareto_shev.sweep import load_results, read_trajectory

    results_dir = Path(results_dir)
    table = load_results(results_dir)
    meta_path = results_dir / "sweep.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    scenarios = meta.get("group_scenarios", {})
    out_dir = results_dir / "baselines"
    out_dir.mkdir(exist_ok=True)
    rows = []
    for (group, cycle), sub in table.groupby(["group", "cycle"]):
        key = f"{group}:{cycle}"
        ok = sub[sub.status == "ok"]
        if ok.empty or key not in scenarios:
            continue
        scenario = scenario_from_dict(scenarios[key])
        knee = ok.iloc[knee_index(np.array(ok[["J1", "J2"]], dtype=float))]
        trace = trace_from_trajectory(scenario, read_trajectory(results_dir, knee.run_id))
        soc_ref = scenario.controller.soc_ref
        thermo = thermostat or Thermostat(
            soc_low=max(scenario.battery.soc_min, soc_ref - 0.05), soc_high=soc_ref + 0.05
        )
        at_knee = dataclasses.replace(dp_settings or DpSettings(), soc_final=float(knee.soc_final))
        jobs = [
            ("dp_charge_sustaining", functools.partial(solve_dp, scenario, trace, dp_settings)),
            ("dp_at_knee_final_soc", functools.partial(solve_dp, scenario, trace, at_knee)),
            ("thermostat", functools.partial(thermo.run, scenario, trace)),
            ("ecms_charge_sustaining", functools.partial(Ecms().run, scenario, trace)),
        ]
        for name, job in jobs:
            t0 = time.perf_counter()
            try:
                res = job()
            except ConfigError as exc:
                rows.append({"controller": name, "group": group, "cycle": cycle, "message": str(exc)})
                continue
            traj, summary = (res.trajectory, res.summary) if hasattr(res, "trajectory") else res
            elapsed = time.perf_counter() - t0
            traj.to_csv(out_dir / f"{name}_{group}_{cycle}.csv", index=False, float_format="%.9g")
            row = {k: summary.get(k) for k in BASELINE_COLUMNS if k in summary}
            row.update({"controller": name, "group": group, "cycle": cycle, "time_s": elapsed,
                        "speed_source": f"knee run {knee.run_id}"})  # fmt: skip
            rows.append(row)
    df = pd.DataFrame(rows)
    for col in BASELINE_COLUMNS:
        if col not in df.columns:
            df[col] = np.nan
    df = df[list(BASELINE_COLUMNS) + [c for c in df.columns if c not in BASELINE_COLUMNS]]
    df.to_csv(results_dir / "baselines.csv", index=False, float_format="%.10g")
    return df
