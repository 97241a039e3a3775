"""Sweep throughput on 2 cores vs 1, the parent's memory on a 1,000-run sweep, and hypervolume against runs.

Usage::

    python benchmarks/bench_sweep.py [--duration 0] [--skip-refine] [--skip-memory]
    python benchmarks/bench_sweep.py --default   # make demo's sweep, fresh processes, 1 and 2 jobs

The throughput runs are the 66-run lattice of ``sweeps/paper_udds.toml`` (step 0.1), without
the energy KPI (the closed loops alone) and with it (the default of a sweep).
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


def parent_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def definition(step: float, duration: float) -> dict:
    return {"name": "bench", "cycles": ["udds"], "duration_s": duration, "weights": {"source": "lattice", "step": step}}


def default_sweep_in_fresh_processes() -> None:
    """``make demo``'s sweep (sweeps/default.toml) as a user runs it: a fresh ``pareto-shev sweep`` process each
    time, into an empty directory, with the user's disk cache (the dense structure) as it is after a first run."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    cmd = [str(Path(sys.executable).parent / "pareto-shev")]
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, jobs in (("warm-up (fills the disk cache)", 2), ("1 job", 1), ("2 jobs", 2)):
            out = Path(tmp) / label.replace(" ", "_")
            t0 = time.perf_counter()
            subprocess.run(
                [*cmd, "sweep", str(root / "sweeps" / "default.toml"), "--out", str(out), "--jobs", str(jobs)],
                check=True,
                capture_output=True,
            )
            times[label] = time.perf_counter() - t0
            print(f"  {label}: {times[label]:.1f} s")
    t1, t2 = times["1 job"], times["2 jobs"]
    print(f"default sweep (80 runs): 2 jobs {t2:.1f} s (target 25 s), efficiency {t1 / (2 * t2):.2f} (target 0.85)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--default", action="store_true", help="only make demo's sweep, 1 vs 2 jobs, fresh processes")
    ap.add_argument("--duration", type=float, default=0.0, help="seconds of UDDS per run (0: all)")
    ap.add_argument("--skip-refine", action="store_true")
    ap.add_argument("--skip-memory", action="store_true")
    args = ap.parse_args()
    if args.default:
        default_sweep_in_fresh_processes()
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        d = sweep_from_dict(definition(0.1, args.duration))  # 66 runs, as sweeps/paper_udds.toml
        warm = sweep_from_dict({**definition(1.0, 20.0), "name": "warm"})  # 3 corner runs of 20 s
        for kpi in (False, True):
            timings = {}
            for jobs in (1, 2):
                t0 = time.perf_counter()
                SweepRunner(d, tmp / f"cold{jobs}{kpi}", jobs=jobs, energy_kpi=kpi).run()
                cold = time.perf_counter() - t0
                # steady state: workers already started, imported and compiled (loky reuses its pool)
                SweepRunner(warm, tmp / f"warm{jobs}{kpi}", jobs=jobs, energy_kpi=kpi).run()
                t0 = time.perf_counter()
                SweepRunner(d, tmp / f"steady{jobs}{kpi}", jobs=jobs, energy_kpi=kpi).run()
                timings[jobs] = (cold, time.perf_counter() - t0)
            (c1, s1), (c2, s2) = timings[1], timings[2]
            label = "with the energy KPI" if kpi else "closed loops only (energy_kpi=False)"
            print(f"66 runs of {args.duration:.0f} s of UDDS (0 = whole cycle), {label}:")
            print(
                f"  cold (pool start-up, imports, compile included): 1 job {c1:.2f} s, 2 jobs {c2:.2f} s, "
                f"efficiency {c1 / (2 * c2):.2f}"
            )
            print(
                f"  steady state (warm pool):                         1 job {s1:.2f} s, 2 jobs {s2:.2f} s, "
                f"efficiency {s1 / (2 * s2):.2f}"
            )
        if not args.skip_memory:
            big = sweep_from_dict({**definition(1 / 44, 20.0), "name": "memory"})  # 1,035 runs of 20 s
            before = parent_rss_mib()
            t0 = time.perf_counter()
            res = SweepRunner(big, tmp / "memory", jobs=2, energy_kpi=False).run()
            print(
                f"{len(res.table)} runs of 20 s in {time.perf_counter() - t0:.0f} s: the parent's peak RSS "
                f"{parent_rss_mib():.0f} MiB (before the sweep {before:.0f} MiB)"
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
