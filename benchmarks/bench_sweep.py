"""Sweep throughput on 2 cores vs 1, and hypervolume against runs: uniform grid vs refinement.

Usage::

    python benchmarks/bench_sweep.py [--duration 0] [--skip-refine]

Parallel efficiency = t(1 job) / (2 t(2 jobs)) on the same runs (target >= 0.85). The
hypervolume comparison normalises (J1, J2) by the min and max over every run of both methods
(one common scale), reference (1.1, 1.1).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pareto_shev.analysis.pareto import hypervolume, normalise
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict


def definition(step: float, duration: float) -> dict:
    return {"name": "bench", "cycles": ["udds"], "duration_s": duration, "weights": {"source": "lattice", "step": step}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.0, help="seconds of UDDS per run (0: all)")
    ap.add_argument("--skip-refine", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        d = sweep_from_dict(definition(0.2, args.duration))  # 21 runs
        warm = sweep_from_dict({**definition(1.0, 20.0), "name": "warm"})  # 3 corner runs of 20 s
        timings = {}
        for jobs in (1, 2):
            t0 = time.perf_counter()
            SweepRunner(d, tmp / f"cold{jobs}", jobs=jobs).run()
            cold = time.perf_counter() - t0
            # steady state: workers already started, imported and compiled (loky reuses its pool)
            SweepRunner(warm, tmp / f"warm{jobs}", jobs=jobs).run()
            t0 = time.perf_counter()
            SweepRunner(d, tmp / f"steady{jobs}", jobs=jobs).run()
            timings[jobs] = (cold, time.perf_counter() - t0)
        (c1, s1), (c2, s2) = timings[1], timings[2]
        print(f"21 runs of {args.duration:.0f} s of UDDS (0 = whole cycle):")
        print(
            f"  cold (pool start-up, imports, compile included): 1 job {c1:.2f} s, 2 jobs {c2:.2f} s, "
            f"efficiency {c1 / (2 * c2):.2f}"
        )
        print(
            f"  steady state (warm pool):                         1 job {s1:.2f} s, 2 jobs {s2:.2f} s, "
            f"efficiency {s1 / (2 * s2):.2f}"
        )
        if args.skip_refine:
            return
        grid_tables = {}
        for m in (2, 3, 4, 6):
            grid_tables[m] = SweepRunner(sweep_from_dict(definition(1 / m, args.duration)), tmp / "grid", jobs=2).run()
        refine_tables = {}
        for budget in (4, 9, 22):
            out = tmp / f"refine{budget}"
            refine_tables[budget] = SweepRunner(sweep_from_dict(definition(0.5, args.duration)), out, jobs=2).run(
                refine=budget
            )
        everything = np.vstack(
            [r.table[["J1", "J2"]].to_numpy(float) for r in list(grid_tables.values()) + list(refine_tables.values())]
        )
        lo, hi = np.nanmin(everything, axis=0), np.nanmax(everything, axis=0)
        ref = np.array([1.1, 1.1])

        def hv(table):
            return hypervolume(normalise(table[["J1", "J2"]].to_numpy(float), lo, hi), ref)

        print("\nhypervolume of the (J1, J2) front against runs (common normalisation):")
        for m, r in grid_tables.items():
            print(f"  uniform lattice step 1/{m}: {len(r.table):3d} runs  HV {hv(r.table):.5f}")
        for budget, r in refine_tables.items():
            print(f"  lattice 1/2 + refine {budget:2d}:   {len(r.table):3d} runs  HV {hv(r.table):.5f}")


if __name__ == "__main__":
    main()
