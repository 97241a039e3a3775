"""Closed-loop speed of the horizon-solver backends (paper set, default scenario), pinned to one core.

For whole UDDS and US06 prints, per backend: the closed loop's wall time, the per-step median
and p95 end to end, the solver call (for "dense": condensing + DAQP; for "fast": data update
+ Clarabel) and the QP solve alone, and the rest of the step split into the controller's
linearisation, the plant and bookkeeping; then ratios against the Clarabel path and cvxpy's
``problem.solve()`` (on a segment: it is slow), all measured in the same run; then the
per-run start-up (controller build, compile cold and warm); the same for ``ddp_shev``; and a whole
run as a sweep worker does it (closed loop, energy KPI, audit, record and trajectory bytes, written)
against the closed loop alone, for both powertrains. Usage::

    python benchmarks/bench_closed_loop.py [--steps 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers import condensed_qp, solvers
from pareto_shev.model.cycles import load_cycle
from pareto_shev.model.plant import Plant
from pareto_shev.simulation.energy_value import with_energy_price
from pareto_shev.simulation.evaluation import run as run_loop


def pin_one_core() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


class Timer:
    """Wraps a method (of an instance, or of a class for every instance) and times every call."""

    def __init__(self, owner, name: str) -> None:
        self.owner, self.name, self.original = owner, name, owner.__dict__.get(name)
        self.inner = getattr(owner, name)
        self.times: list[float] = []
        timer = self

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            out = timer.inner(*args, **kwargs)
            timer.times.append(time.perf_counter() - t0)
            return out

        setattr(owner, name, timed)

    def restore(self) -> None:
        if self.original is None:
            delattr(self.owner, self.name)
        else:
            setattr(self.owner, self.name, self.original)


def per_step(times: list[float], marks: list[int]) -> np.ndarray:
    arr = np.concatenate([[0.0], np.cumsum(times)])
    return np.diff(arr[np.array([0] + marks)])


def timed_run(sc, cycle, ctrl: MompcController) -> dict[str, float]:
    solve = Timer(ctrl.solver, "solve")
    qp_times: list[float] = []
    inner = solve.inner

    def solve_and_qp(values):
        out = inner(values)
        qp_times.append(getattr(ctrl.solver, "last_qp_s", getattr(ctrl.solver, "last_clarabel_s", np.nan)))
        return out

    solve.inner = solve_and_qp
    lin = Timer(ctrl, "_set_linearisation")
    plant = Timer(Plant, "step")  # class attribute: the plant is built inside simulate
    marks_t: list[float] = []
    marks_solve: list[int] = []
    marks_lin: list[int] = []
    marks_plant: list[int] = []

    def on_step(t, obs, decision, rec):
        marks_t.append(time.perf_counter())
        marks_solve.append(len(solve.times))
        marks_lin.append(len(lin.times))
        marks_plant.append(len(plant.times))

    t0 = time.perf_counter()
    result = run_loop(sc, cycle=cycle, controller=ctrl, on_step=on_step, energy_kpi=False)
    total = time.perf_counter() - t0
    for timer in (solve, lin, plant):
        timer.restore()
    step = np.diff(np.concatenate([[t0], marks_t]))
    call = per_step(solve.times, marks_solve)
    qp = per_step(qp_times, marks_solve)
    lin_s = per_step(lin.times, marks_lin)
    plant_s = per_step([t for t in plant.times], marks_plant)
    ms = 1e3
    return {
        "total_s": total,
        "steps": len(step),
        "step_median_ms": ms * np.median(step),
        "step_p95_ms": ms * np.percentile(step, 95),
        "call_median_ms": ms * np.median(call),
        "qp_median_ms": ms * np.median(qp),
        "lin_median_ms": ms * np.median(lin_s),
        "plant_median_ms": ms * np.median(plant_s),
        "other_median_ms": ms * np.median(step - call - lin_s - plant_s),
        "solves_per_step": len(solve.times) / len(step),
        "J1": result.summary["J1"],
        "J2": result.summary["J2"],
    }


def run_parts(sc) -> dict[str, float]:
    """One whole run the way ``studies.runner.execute_run`` does it, and each of its parts alone."""
    from pareto_shev.simulation.audit import audit
    from pareto_shev.simulation.energy_value import energy_kpi
    from pareto_shev.simulation.evaluation import simulate
    from pareto_shev.studies.runner import RunSpec, cached_controller, execute_run

    sc = with_energy_price(sc)
    ctrl = cached_controller(sc)
    t0 = time.perf_counter()
    result = simulate(sc, controller=ctrl)
    loop = time.perf_counter() - t0
    t0 = time.perf_counter()
    energy_kpi(sc, result.trajectory)
    kpi = time.perf_counter() - t0
    t0 = time.perf_counter()
    audit(result.trajectory, sc)
    aud = time.perf_counter() - t0
    spec = RunSpec(
        run_id="bench", case_id="bench", group=0, cycle=sc.cycle, nominal=sc.weights, source="bench", scenario=sc
    )
    t0 = time.perf_counter()
    record, blob = execute_run(spec)
    whole = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:  # what the parent then writes
        t0 = time.perf_counter()
        (Path(d) / "r.trajectory.npz").write_bytes(blob)
        (Path(d) / "r.json").write_text(json.dumps(record))
        files = time.perf_counter() - t0
    return {"loop_s": loop, "kpi_s": kpi, "audit_s": aud, "files_s": files, "run_s": whole + files}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="steps of the cvxpy reference segment (it is slow)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pin_one_core()
    base = default_scenario()

    def variant(sc, **changes):
        return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, **changes))

    print("per-run start-up (controller build; the compiled map is cached per process):")
    for backend in ("dense", "fast"):
        solvers.COMPILED_MAPS.clear()
        condensed_qp.STRUCTURES.clear()
        os.environ["PARETO_SHEV_CACHE_DIR"] = ""  # cold: no disk cache either
        t0 = time.perf_counter()
        MompcController(base, backend=backend)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        MompcController(base, backend=backend)
        warm = time.perf_counter() - t0
        line = f"  {backend}: cold (build + compile) {cold:.3f} s, warm (this process's cache) {warm:.4f} s"
        del os.environ["PARETO_SHEV_CACHE_DIR"]
        if backend == "dense":  # a new process that finds the structure on disk
            condensed_qp.STRUCTURES.clear()
            MompcController(base, backend=backend)  # writes it, if it was not there
            condensed_qp.STRUCTURES.clear()
            t0 = time.perf_counter()
            MompcController(base, backend=backend)
            line += f", from the disk cache {time.perf_counter() - t0:.4f} s"
        print(line)

    results: dict[tuple[str, str], dict] = {}
    for cycle_name in ("udds", "us06"):
        cycle = load_cycle(cycle_name)
        for label, backend, extra in (
            ("dense", "dense", {}),
            ("dense, 1 solve/step", "dense", {"sqp_iterations": 1}),
            ("fast (Clarabel)", "fast", {}),
        ):
            sc = variant(base, **extra)
            ctrl = MompcController(sc, backend=backend)
            runs = [timed_run(sc, cycle, ctrl) for _ in range(args.repeats)]
            results[(cycle_name, label)] = min(runs, key=lambda r: r["total_s"])
    for cycle_name in ("udds", "us06"):
        print(f"\nwhole {cycle_name.upper()}, one core, best of {args.repeats} (times in ms per step, median):")
        for (cyc, label), r in results.items():
            if cyc != cycle_name:
                continue
            print(
                f"  {label:20s} total {r['total_s']:.3f} s ({r['steps']} steps, {r['solves_per_step']:.2f} solves/step)"
                f" | step {r['step_median_ms']:.3f} (p95 {r['step_p95_ms']:.3f})"
                f" | solver call {r['call_median_ms']:.3f}"
                f" of which QP {r['qp_median_ms']:.3f} | linearisation {r['lin_median_ms']:.3f}"
                f" | plant {r['plant_median_ms']:.3f} | other {r['other_median_ms']:.3f}"
            )
        d, f = results[(cycle_name, "dense")], results[(cycle_name, "fast (Clarabel)")]
        print(
            f"  ratio fast/dense: per step {f['step_median_ms'] / d['step_median_ms']:.2f}x, whole cycle "
            f"{f['total_s'] / d['total_s']:.2f}x, solver call {f['call_median_ms'] / d['call_median_ms']:.2f}x; "
            f"|dJ1|/J1 = {abs(f['J1'] - d['J1']) / f['J1']:.1e}, |dJ2|/J2 = {abs(f['J2'] - d['J2']) / f['J2']:.1e} "
            "(Clarabel at its default tolerances)"
        )

    print(
        f"\nddp_shev (mapped motor, quadratic genset, OCV(SOC) battery), whole UDDS and WLTC 3b, dense, best of "
        f"{args.repeats} (ms per step, median):"
    )
    ddp = base.replace(powertrain="ddp_shev", soc_initial=0.6)
    for objectives in ("paper", "energy"):
        sc = with_energy_price(variant(ddp, objectives=objectives, soc_ref=0.6))
        for cycle_name in ("udds", "wltc3b"):
            ctrl = MompcController(sc)
            r = min(
                (timed_run(sc, load_cycle(cycle_name), ctrl) for _ in range(args.repeats)), key=lambda x: x["total_s"]
            )
            paper = results.get((cycle_name, "dense"))
            against = f" ({r['step_median_ms'] / paper['step_median_ms']:.2f}x the paper powertrain)" if paper else ""
            print(
                f"  {objectives:6s} {cycle_name:6s} total {r['total_s']:.3f} s | step {r['step_median_ms']:.3f} "
                f"(p95 {r['step_p95_ms']:.3f}){against} | solver call {r['call_median_ms']:.3f} | linearisation "
                f"{r['lin_median_ms']:.3f} | plant {r['plant_median_ms']:.3f} | "
                f"{r['solves_per_step']:.2f} solves/step"
            )

    print(
        f"\nwhole UDDS run as a sweep worker does it (closed loop, energy KPI, audit, record and npz), one core, "
        f"best of {args.repeats}:"
    )
    for label, sc in (("paper", base), ("ddp_shev", variant(ddp, soc_ref=0.6))):
        parts = min((run_parts(sc) for _ in range(args.repeats)), key=lambda x: x["run_s"])
        print(
            f"  {label:8s} closed loop {parts['loop_s']:.3f} s | energy KPI {parts['kpi_s']:.3f} s | audit "
            f"{parts['audit_s']:.3f} s | files {parts['files_s']:.3f} s | whole run {parts['run_s']:.3f} s = "
            f"{parts['run_s'] / parts['loop_s']:.2f}x the closed loop (target 1.4x; KPI target "
            f"{'0.1' if label == 'paper' else '0.2'} s)"
        )

    seg = base.replace(duration_s=args.steps)
    udds = load_cycle("udds")
    seg_rows = {}
    for backend in ("dense", "fast", "cvxpy"):
        sc = variant(seg, backend=backend)
        seg_rows[backend] = timed_run(sc, udds, MompcController(sc))
    print(
        f"\nfirst {args.steps} s of UDDS, per step median: "
        + ", ".join(f"{b} {r['step_median_ms']:.3f} ms" for b, r in seg_rows.items())
    )
    print(
        f"  ratio cvxpy/dense {seg_rows['cvxpy']['step_median_ms'] / seg_rows['dense']['step_median_ms']:.1f}x, "
        f"fast/dense {seg_rows['fast']['step_median_ms'] / seg_rows['dense']['step_median_ms']:.2f}x"
    )


if __name__ == "__main__":
    main()
