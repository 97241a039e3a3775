"""``pareto-shev life --blast``: BLAST-Lite's capacity after years of each run's daily duty
(``simulation.blast_ageing``), for the runs of a results directory, written to ``ageing.csv``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd

from pareto_shev.model.components.battery_ageing import BlastAgeing
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.blast_ageing import blast_ageing, daily_duty
from pareto_shev.studies.life_study import successful_runs
from pareto_shev.studies.results_dir import ResultsDir, group_key

AGEING_COLUMNS = (
    "run_id",
    "group",
    "cycle",
    "ageing_model",
    "trips_per_day",
    "ambient_temperature_c",
    "ageing_years",
    "blast_capacity_remaining_pct",
    "blast_calendar_loss_pct",
    "blast_cycling_loss_pct",
    "blast_duty_dod",
    "blast_outside_data",
    "blast_seconds",
)
"""``ageing.csv``'s columns: the run, the ageing model and its duty, BLAST-Lite's remaining capacity after the
years and the loss by calendar and by cycling (percent of new), the duty's depth of discharge and what of it lies
outside the cell model's data (empty: nothing), and BLAST-Lite's time on the duty."""


def life_ageing(
    results_dir: str | Path,
    *,
    run_ids: tuple[str, ...] = (),
    mode: str = "repeat",
    progress: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """BLAST-Lite's figures for every successful run (or those of ``run_ids``), each on its powertrain's ageing
    model (``[battery.life]``); writes ``ageing.csv`` and returns it. ``mode`` as ``simulation.blast_ageing``'s.

    Raises
    ------
    BlastError
        When BLAST-Lite is not found or fails (nothing is written).
    """
    results = ResultsDir(results_dir)
    ok = successful_runs(results, run_ids)
    scenarios = results.group_scenarios()
    by_model: dict[BlastAgeing, list[tuple[dict, pd.DataFrame]]] = {}
    for row in ok.itertuples(index=False):
        r = row._asdict()
        ageing = resolve_case(scenarios[group_key(r["group"], r["cycle"])]).powertrain.battery_ageing
        traj = results.read_trajectory(r["run_id"])
        duty = daily_duty(traj["time_s"].to_numpy(float), traj["soc"].to_numpy(float), ageing)
        by_model.setdefault(ageing, []).append((r, duty))
    rows = []
    for ageing, work in by_model.items():
        if progress:
            progress(f"life: BLAST-Lite {ageing.model_name} on {len(work)} run(s), {ageing.years:g} years")
        figures = blast_ageing(ageing, [duty for _, duty in work], mode=mode)
        for (r, _), f in zip(work, figures, strict=True):
            rows.append(
                {
                    "run_id": r["run_id"],
                    "group": r["group"],
                    "cycle": r["cycle"],
                    "ageing_model": ageing.model_name,
                    "trips_per_day": ageing.trips_per_day,
                    "ambient_temperature_c": ageing.ambient_temperature_c,
                    "ageing_years": ageing.years,
                    "blast_capacity_remaining_pct": f.capacity_remaining_pct,
                    "blast_calendar_loss_pct": f.calendar_loss_pct,
                    "blast_cycling_loss_pct": f.cycling_loss_pct,
                    "blast_duty_dod": f.duty_dod,
                    "blast_outside_data": f.outside_data,
                    "blast_seconds": f.seconds,
                }
            )
    df = pd.DataFrame(rows, columns=list(AGEING_COLUMNS))
    results.write_csv("ageing.csv", df)
    return df
