"""Per-step closed-loop speed of two copies of the package, interleaved, in fresh processes pinned to one core.

Compares an old and a new tree (each a folder holding ``pareto_shev/``, e.g. ``git archive COMMIT pareto_shev``
unpacked) on whole UDDS for the paper powertrain (paper set), ``ddp_shev`` and ``ddp_shev_start_stop`` (energy set,
SOC 0.6; ``--cases`` chooses): ``--rounds``
rounds, each running old then new (then new then old, alternately), and prints per configuration the median
per-step time of each round, the median over rounds, the ratio new / old of those medians, and the median of
the rounds' own ratios (robust when the machine's speed changes between rounds). Usage::

    python benchmarks/bench_interleaved.py OLD_TREE NEW_TREE [--rounds 3] [--cycle udds]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, os, sys, time, dataclasses
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.mompc import MompcController
from pareto_shev.simulation.closed_loop import simulate
from pareto_shev.simulation.energy_value import with_energy_price
case, cycle = sys.argv[1], sys.argv[2]
d = default_scenario().replace(cycle=cycle)
if case in ("ddp_shev", "ddp_shev_start_stop"):
    d = d.replace(powertrain=case, soc_initial=0.6,
                  controller=dataclasses.replace(d.controller, objectives="energy", soc_ref=0.6))
sc = with_energy_price(d)
ctrl = MompcController(sc)
simulate(sc.replace(duration_s=60), controller=ctrl)  # warm: compiled kernels, caches
stamps = []
simulate(sc, controller=ctrl, on_step=lambda *a: stamps.append(time.perf_counter()))
steps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
print(json.dumps({"median_s": steps[len(steps) // 2], "p95_s": steps[int(0.95 * len(steps))]}))
"""


def one(tree: str, case: str, cycle: str) -> dict:
    env = {
        **os.environ,
        "PYTHONPATH": os.path.abspath(tree),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
    }
    out = subprocess.run(
        [sys.executable, "-c", CHILD, case, cycle],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=os.path.abspath(tree),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--cases", default="paper,ddp_shev,ddp_shev_start_stop", help="comma-separated powertrains")
    args = ap.parse_args()
    for case in args.cases.split(","):
        times: dict[str, list[float]] = {"old": [], "new": []}
        for r in range(args.rounds):
            order = ("old", "new") if r % 2 == 0 else ("new", "old")
            for which in order:
                times[which].append(one(getattr(args, which), case, args.cycle)["median_s"])
        med = {k: sorted(v)[len(v) // 2] for k, v in times.items()}
        rounds = ", ".join(f"{o * 1e3:.3f}/{n * 1e3:.3f}" for o, n in zip(times["old"], times["new"]))
        ratio = med["new"] / med["old"]
        # this machine's speed flips about 2x within minutes; the two runs of one round are seconds apart
        paired = sorted(n / o for o, n in zip(times["old"], times["new"]))
        print(
            f"{case} on {args.cycle}: per-step median old/new by round [ms]: {rounds}; "
            f"medians {med['old'] * 1e3:.3f} / {med['new'] * 1e3:.3f} ms; ratio new/old {ratio:.3f}; "
            f"median of the rounds' ratios {paired[len(paired) // 2]:.3f} (range {paired[0]:.3f} to {paired[-1]:.3f})"
        )


if __name__ == "__main__":
    main()
