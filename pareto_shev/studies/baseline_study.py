"""Reference points for every front of a sweep: DP (charge-sustaining and at the knee's final SOC),
thermostat and ECMS, each driving the speed the front's knee run drove, on the same exact plant.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.analysis.fronts import knee_row, ok_runs
from pareto_shev.baselines.dp import solve_dp
from pareto_shev.baselines.drive import trace_from_trajectory
from pareto_shev.baselines.rules import Ecms, Thermostat
from pareto_shev.control.dp.soc_dp import DpSettings
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.studies.results_dir import ResultsDir, group_key

BASELINE_COLUMNS = (
    "controller",
    "group",
    "cycle",
    "speed_source",
    "fuel_g",
    "fuel_corrected_g",
    "soc_final",
    "J_m",
    "J_f",
    "J_b",
    "J1",
    "J2",
    "rms_speed_error_mps",
    "max_abs_current_a",
    "friction_energy_kj",
    "equivalence_factor",
    "dp_soc_final_target",
    "time_s",
)


def run_baselines(
    results_dir: str | Path, *, dp_settings: DpSettings | None = None, thermostat: Thermostat | None = None
) -> pd.DataFrame:
    """DP (charge-sustaining and at the knee's final SOC), thermostat and ECMS for every front of a sweep.

    Each drives the speed the front's knee run drove, so every point moves exactly as the knee
    did and differs only in the power split. Writes ``baselines.csv`` and ``baselines/*.csv``
    into ``results_dir`` and returns the table.
    """
    results = ResultsDir(results_dir)
    table = results.load_results()
    scenarios = results.group_scenarios()
    rows = []
    for (group, cycle), sub in table.groupby(["group", "cycle"]):
        key = group_key(group, cycle)
        knee = knee_row(ok_runs(sub))
        if knee is None or key not in scenarios:
            continue
        case = resolve_case(scenarios[key])  # the group's case: its powertrain resolved once
        trace = trace_from_trajectory(case, results.read_trajectory(knee.run_id))
        soc_ref = case.scenario.controller.soc_ref
        thermo = thermostat or Thermostat(
            soc_low=max(case.powertrain.battery.soc_min, soc_ref - 0.05), soc_high=soc_ref + 0.05
        )
        at_knee = dataclasses.replace(dp_settings or DpSettings(), soc_final=float(knee.soc_final))
        jobs = [
            ("dp_charge_sustaining", functools.partial(solve_dp, case, trace, dp_settings)),
            ("dp_at_knee_final_soc", functools.partial(solve_dp, case, trace, at_knee)),
            ("thermostat", functools.partial(thermo.run, case, trace)),
            ("ecms_charge_sustaining", functools.partial(Ecms().run, case, trace)),
        ]
        for name, job in jobs:
            t0 = time.perf_counter()
            try:
                res = job()
            except ConfigError as exc:
                rows.append({"controller": name, "group": group, "cycle": cycle, "message": str(exc)})
                continue
            elapsed = time.perf_counter() - t0
            results.write_csv(f"baselines/{name}_{group}_{cycle}.csv", res.trajectory, float_format="%.9g")
            row = {k: res.summary.get(k) for k in BASELINE_COLUMNS if k in res.summary}
            row.update(
                {
                    "controller": name,
                    "group": group,
                    "cycle": cycle,
                    "time_s": elapsed,
                    "speed_source": f"knee run {knee.run_id}",
                }
            )
            rows.append(row)
    df = pd.DataFrame(rows)
    for col in BASELINE_COLUMNS:
        if col not in df.columns:
            df[col] = np.nan
    df = df[list(BASELINE_COLUMNS) + [c for c in df.columns if c not in BASELINE_COLUMNS]]
    results.write_csv("baselines.csv", df)
    return df
