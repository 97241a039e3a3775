"""``pareto-shev life``: the DP's least fuel at each run's battery wear (``simulation.wear_bound``), for the runs of
a results directory, written to ``life.csv``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
from joblib import Parallel, delayed

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.wear_bound import BOUND_PRICES_G_PER_PPM, wear_bound
from pareto_shev.studies.results_dir import ResultsDir, group_key

LIFE_COLUMNS = (
    "run_id",
    "group",
    "cycle",
    "fuel_g",
    "battery_life_used_ppm",
    "dp_fuel_g",
    "dp_fuel_bound_at_wear_g",
    "bound_price_g_per_ppm",
    "fuel_above_bound_pct",
    "message",
)
"""``life.csv``'s columns: the run, its fuel and wear, the fuel-only DP (``dp_fuel_g``), the DP's least fuel at its
wear (the Lagrangian bound) and the price that gives it, how far the run is above it, and why not computed."""


def _bound_row(scenario: Scenario, results_dir: str, row: dict, prices: tuple[float, ...]) -> dict:
    out = {k: row[k] for k in ("run_id", "group", "cycle")}
    try:
        traj = ResultsDir(results_dir).read_trajectory(row["run_id"])
        b = wear_bound(scenario, traj, prices)
    except ConfigError as exc:
        return {**out, "message": str(exc)}
    return {
        **out,
        "fuel_g": b.fuel_g,
        "battery_life_used_ppm": b.wear_ppm,
        "dp_fuel_g": b.per_price[0.0],
        "dp_fuel_bound_at_wear_g": b.bound_g,
        "bound_price_g_per_ppm": b.price_g_per_ppm,
        "fuel_above_bound_pct": b.above_bound_pct,
        "message": "",
    }


def successful_runs(results: ResultsDir, run_ids: tuple[str, ...] = ()) -> pd.DataFrame:
    """The rows of ``results.csv`` of the successful runs (only those of ``run_ids`` if given).

    Raises
    ------
    ConfigError
        Naming a run id that is not a successful run of the directory.
    """
    table = results.load_results()
    ok = table[table.status == "ok"]
    if run_ids:
        unknown = sorted(set(run_ids) - set(ok.run_id))
        if unknown:
            raise ConfigError(f"runs: {unknown[0]!r} is not a successful run of {results.path}")
        ok = ok[ok.run_id.isin(run_ids)]
    return ok


def life_bounds(
    results_dir: str | Path,
    *,
    prices: tuple[float, ...] = BOUND_PRICES_G_PER_PPM,
    jobs: int = 1,
    run_ids: tuple[str, ...] = (),
    progress: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """The bound for every successful run (or those of ``run_ids``); writes ``life.csv`` and returns it. A run
    whose bound cannot be computed (an always-on genset with a ``[genset.response]``: its ramped DP has no wear
    term) has its ``message``."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not (jobs >= 1 or jobs == -1):
        raise ConfigError(f"jobs: must be an integer >= 1 (or -1: all cores), got {jobs!r}")
    for p in prices:
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not p > 0:
            raise ConfigError(f"prices: each must be a number > 0, got {p!r}")
    results = ResultsDir(results_dir)
    ok = successful_runs(results, run_ids)
    scenarios = results.group_scenarios()
    work = [(scenarios[group_key(r.group, r.cycle)], r._asdict()) for r in ok.itertuples(index=False)]
    if progress:
        progress(f"life: the DP at {len(prices) + 1} wear prices on {len(work)} runs, {jobs} job(s)")
    rows = Parallel(n_jobs=jobs)(delayed(_bound_row)(sc, str(results_dir), row, tuple(prices)) for sc, row in work)
    df = pd.DataFrame(rows, columns=list(LIFE_COLUMNS))
    results.write_csv("life.csv", df)
    return df
