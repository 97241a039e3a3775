"""Tuning for a target on the energy objective set (issue acceptance): minimise fuel_equivalent_g subject to
rms_speed_error_mps <= 0.10 on whole UDDS.

* the results directory of ``sweeps/energy_udds.toml`` (21 runs) seeds ``tune`` (25 new runs at most);
* a dense scan (the 0.05 lattice: 231 runs, in a directory of its own, never a seed) gives the best
  value under the same constraint;
* at equal runs: Optuna's TPE with its default settings (no seeds, 25 trials) and a plain grid.

    python benchmarks/bench_tune.py [--out DIR] [--jobs N]
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import pandas as pd

from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import load_sweep, sweep_from_dict
from pareto_shev.studies.tune import Tuner

BOUND = 0.10
ENERGY = {"cycles": ["udds"], "scenario": {"controller": {"objectives": "energy"}}}


def best_under_bound(table: pd.DataFrame) -> pd.Series:
    ok = table[(table.status == "ok") & (table.rms_speed_error_mps <= BOUND)]
    return ok.sort_values("fuel_equivalent_g").iloc[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/tune"))
    ap.add_argument("--jobs", type=int, default=-1)
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    seed_dir = args.out / "energy_udds"
    SweepRunner(load_sweep(root / "sweeps" / "energy_udds.toml"), seed_dir, jobs=args.jobs).run()
    work = args.out / "tuned"
    if not (work / "results.csv").exists():
        shutil.copytree(seed_dir, work)
    t0 = time.perf_counter()
    doc = Tuner(
        work,
        minimise="fuel_equivalent_g",
        subject_to=[f"rms_speed_error_mps<={BOUND}"],
        budget=25,
        jobs=args.jobs,
        seed=0,
    ).run()
    t_tune = time.perf_counter() - t0
    dense = (
        SweepRunner(
            sweep_from_dict({**ENERGY, "name": "dense", "weights": {"source": "lattice", "step": 0.05}}),
            args.out / "dense",
            jobs=args.jobs,
        )
        .run()
        .table
    )
    ref = best_under_bound(dense)
    grid = (
        SweepRunner(
            sweep_from_dict({**ENERGY, "name": "grid", "weights": {"source": "lattice", "step": 1 / 6}}),
            args.out / "grid",
            jobs=args.jobs,
        )
        .run()
        .table
    )
    g = best_under_bound(grid)
    # Optuna's defaults, no seeds: an empty results directory with one run (the tuner needs a group)
    blank = args.out / "blank"
    SweepRunner(
        sweep_from_dict({**ENERGY, "name": "blank", "weights": {"source": "list", "triples": [[1, 0, 0]]}}),
        blank,
        jobs=args.jobs,
    ).run()
    plain = Tuner(
        blank,
        minimise="fuel_equivalent_g",
        subject_to=[f"rms_speed_error_mps<={BOUND}"],
        budget=25,
        jobs=args.jobs,
        seed=0,
    ).run()
    k = doc["kpis"]["udds"]

    def gap(value: float) -> str:
        return f"{100 * (value / ref.fuel_equivalent_g - 1):+.3f} %"

    print(
        f"dense scan ({len(dense)} runs): best {ref.fuel_equivalent_g:.3f} g at ({ref.alpha1:.3g}, {ref.alpha2:.3g}, "
        f"{ref.alpha3:.3g}), RMS {ref.rms_speed_error_mps:.4f} m/s"
    )
    print(
        f"tune (seeded by 21 runs, {doc['new_runs']} new runs, {t_tune:.0f} s): {k['fuel_equivalent_g']:.3f} g, "
        f"RMS {k['rms_speed_error_mps']:.4f} m/s, gap to dense {gap(k['fuel_equivalent_g'])}"
    )
    pk = plain["kpis"]["udds"]
    print(
        f"Optuna TPE without seeds ({plain['new_runs']} runs): {pk['fuel_equivalent_g']:.3f} g, gap "
        f"{gap(pk['fuel_equivalent_g'])}"
    )
    print(f"grid ({len(grid)} runs): {g.fuel_equivalent_g:.3f} g, gap {gap(g.fuel_equivalent_g)}")


if __name__ == "__main__":
    main()
