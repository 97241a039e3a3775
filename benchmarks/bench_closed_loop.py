"""Closed-loop speed on the default scenario (paper, UDDS), pinned to one core.

Prints per-step medians and p95 split into the Clarabel solve, the rest of the solver call
(parameter vector -> solver data, in-place update) and everything else (linearisation, plant,
bookkeeping), the whole-UDDS closed-loop time, and ratios against cvxpy's ``problem.solve``
path measured in the same run. Usage::

    python benchmarks/bench_closed_loop.py [--steps 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers import FastClarabelSolver
from pareto_shev.simulation.closed_loop import simulate


def pin_one_core() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def timed_run(scenario, ctrl: MompcController) -> dict[str, float]:
    solver = ctrl.solver
    call_times: list[float] = []
    clarabel_times: list[float] = []
    inner = solver.solve

    def wrapped(values):
        t0 = time.perf_counter()
        out = inner(values)
        call_times.append(time.perf_counter() - t0)
        if isinstance(solver, FastClarabelSolver):
            clarabel_times.append(solver.last_clarabel_s)
        return out

    solver.solve = wrapped
    step_marks: list[float] = []
    step_calls: list[int] = []

    def on_step(t, obs, decision, rec):
        step_marks.append(time.perf_counter())
        step_calls.append(len(call_times))

    t0 = time.perf_counter()
    result = simulate(scenario, controller=ctrl, on_step=on_step)
    total = time.perf_counter() - t0
    solver.solve = inner
    marks = np.diff(np.concatenate([[t0], step_marks]))
    calls = np.diff(np.concatenate([[0], step_calls]))
    call_arr = np.array(call_times)
    per_step_call = np.array([call_arr[a:b].sum() for a, b in zip(np.concatenate([[0], step_calls[:-1]]), step_calls)])
    out = {
        "total_s": total,
        "steps": len(marks),
        "step_median_ms": 1e3 * np.median(marks),
        "step_p95_ms": 1e3 * np.percentile(marks, 95),
        "call_median_ms": 1e3 * np.median(per_step_call),
        "call_p95_ms": 1e3 * np.percentile(per_step_call, 95),
        "solves_per_step": float(np.mean(calls)),
        "J_m": result.summary["J_m"],
        "J2": result.summary["J2"],
    }
    if clarabel_times:
        cl = np.array(clarabel_times)
        per_step_cl = np.array([cl[a:b].sum() for a, b in zip(np.concatenate([[0], step_calls[:-1]]), step_calls)])
        out["clarabel_median_ms"] = 1e3 * np.median(per_step_cl)
        out["clarabel_p95_ms"] = 1e3 * np.percentile(per_step_cl, 95)
        out["update_median_ms"] = out["call_median_ms"] - out["clarabel_median_ms"]
    out["rest_median_ms"] = out["step_median_ms"] - out["call_median_ms"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="steps of the cvxpy reference run (it is slow)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pin_one_core()
    base = default_scenario()

    def variant(**changes):
        return dataclasses.replace(base, controller=dataclasses.replace(base.controller, **changes))

    t0 = time.perf_counter()
    MompcController(variant(backend="fast", regularisation=base.controller.regularisation * 1.0000001))
    compile_s = time.perf_counter() - t0
    print(f"controller build + compile of the affine map (cold): {compile_s:.3f} s")

    rows = {}
    for label, sc in (
        ("fast, default SQP (<= 3 solves/step)", variant(backend="fast")),
        ("fast, 1 solve/step", variant(backend="fast", sqp_iterations=1)),
    ):
        ctrl = MompcController(sc)
        runs = [timed_run(sc, ctrl) for _ in range(args.repeats)]
        rows[label] = min(runs, key=lambda r: r["total_s"])
    seg = base.replace(duration_s=args.steps)
    fast_seg_sc = dataclasses.replace(seg, controller=dataclasses.replace(seg.controller, backend="fast"))
    cvx_seg_sc = dataclasses.replace(seg, controller=dataclasses.replace(seg.controller, backend="cvxpy"))
    fast_seg = timed_run(fast_seg_sc, MompcController(fast_seg_sc))
    cvx_seg = timed_run(cvx_seg_sc, MompcController(cvx_seg_sc))

    print(f"\nwhole UDDS ({rows[next(iter(rows))]['steps']} steps), one core, best of {args.repeats}:")
    for label, r in rows.items():
        print(
            f"  {label}: total {r['total_s']:.3f} s | per step median {r['step_median_ms']:.3f} ms, "
            f"p95 {r['step_p95_ms']:.3f} ms | solver call median {r['call_median_ms']:.3f} ms "
            f"(Clarabel {r['clarabel_median_ms']:.3f}, data update {r['update_median_ms']:.3f}), "
            f"p95 {r['call_p95_ms']:.3f} ms | rest {r['rest_median_ms']:.3f} ms | "
            f"solves/step {r['solves_per_step']:.2f}"
        )
    print(f"\nfirst {args.steps} s of UDDS, same settings, fast vs cvxpy problem.solve():")
    print(
        f"  cvxpy: per step median {cvx_seg['step_median_ms']:.3f} ms (solver call {cvx_seg['call_median_ms']:.3f} ms)"
    )
    print(
        f"  fast : per step median {fast_seg['step_median_ms']:.3f} ms "
        f"(solver call {fast_seg['call_median_ms']:.3f} ms)"
    )
    print(f"  ratio cvxpy/fast per step: {cvx_seg['step_median_ms'] / fast_seg['step_median_ms']:.2f}x")
    print(f"  same answer: |dJ_m|/J_m = {abs(cvx_seg['J_m'] - fast_seg['J_m']) / fast_seg['J_m']:.2e}")


if __name__ == "__main__":
    main()
