"""Does scheduling help? The logistic schedule against the best fixed weights, same criterion, same budget.

For both objective sets (paper, energy) and the four shipped cycles: a start design of five fixed
triples (its own results directory per set and cycle), then

* fixed weights: ``tune`` (Optuna TPE with constraints) seeded by the five, ``BUDGET`` new runs;
* schedule: ``tune --policy schedule`` with ``BUDGET + 5`` runs (it cannot use the fixed seeds,
  so it gets their runs as budget instead), plus its fixed-mean control run;

criterion: minimise ``fuel_equivalent_g`` subject to ``rms_speed_error_mps <= bound``, bound =
max(0.10, 1.1 x the best RMS speed error of the start design) (US06 cannot be tracked to 0.10 m/s by
this powertrain). Prints, per set and cycle and seed, the three objectives and the schedule's
difference in %, and writes ``summary.csv``. Runs are cached in DIR::

    python benchmarks/bench_schedule_vs_fixed.py [--out DIR] [--budget 20] [--seeds 1] [--jobs -1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict
from pareto_shev.studies.tune import Tuner

START = [[1.0, 0.0, 0.0], [0.2, 0.8, 0.0], [0.05, 0.95, 0.0], [0.2, 0.4, 0.4], [0.05, 0.475, 0.475]]
CYCLES = ("udds", "hwfet", "us06", "wltc3b")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/schedule_study"))
    ap.add_argument("--budget", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=-1)
    args = ap.parse_args()
    rows = []
    for objectives in ("paper", "energy"):
        for cycle in CYCLES:
            out = args.out / f"{objectives}_{cycle}"
            t0 = time.perf_counter()
            definition = {
                "name": f"{objectives}_{cycle}",
                "cycles": [cycle],
                "weights": {"source": "list", "triples": START},
                "scenario": {"controller": {"objectives": objectives}},
            }
            start = SweepRunner(sweep_from_dict(definition), out, jobs=args.jobs).run().table
            ok = start[start.status == "ok"]
            bound = round(max(0.10, 1.1 * float(ok.rms_speed_error_mps.min())), 3)
            criterion = {"minimise": "fuel_equivalent_g", "subject_to": [f"rms_speed_error_mps<={bound}"]}
            for seed in range(args.seeds):
                fixed = Tuner(out, **criterion, budget=args.budget, seed=seed, jobs=args.jobs).run()
                sched = Tuner(
                    out, **criterion, policy="schedule", budget=args.budget + len(START), seed=seed, jobs=args.jobs
                ).run()
                control = sched["control_fixed_mean"]["objective"]
                p = sched["schedule"]
                rows.append(
                    {
                        "objectives": objectives,
                        "cycle": cycle,
                        "seed": seed,
                        "rms_bound_mps": bound,
                        "fixed_g": fixed["objective"],
                        "fixed_weights": tuple(round(w, 4) for w in fixed["weights"]),
                        "schedule_g": sched["objective"],
                        "schedule_mean_weights": tuple(round(w, 4) for w in sched["weights"]),
                        "control_fixed_mean_g": control,
                        "schedule_vs_fixed_pct": 100 * (sched["objective"] - fixed["objective"]) / fixed["objective"],
                        "schedule_vs_control_pct": 100 * (sched["objective"] - control) / control,
                        "alpha1_range": (round(p["alpha1_low"], 3), round(p["alpha1_high"], 3)),
                        "runs_fixed": len(START) + args.budget,
                        "runs_schedule": len(START) + args.budget,
                        "wall_s": time.perf_counter() - t0,
                    }
                )
                r = rows[-1]
                print(
                    f"{objectives:6s} {cycle:6s} seed {seed}: RMS <= {bound} m/s | fixed {r['fixed_g']:.2f} g "
                    f"{r['fixed_weights']} | schedule {r['schedule_g']:.2f} g (a1 {r['alpha1_range']}) | "
                    f"its fixed-mean control {control:.2f} g | schedule vs fixed {r['schedule_vs_fixed_pct']:+.2f} %, "
                    f"vs control {r['schedule_vs_control_pct']:+.2f} % ({r['wall_s']:.0f} s)",
                    flush=True,
                )
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "summary.csv", index=False)
    print(df.groupby("objectives")[["schedule_vs_fixed_pct", "schedule_vs_control_pct"]].describe().to_string())


if __name__ == "__main__":
    main()
