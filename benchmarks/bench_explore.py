"""Exploration strategies: hypervolume of the admissible front against the number of closed loops.

On the UDDS scenario (whole cycle) with the objective set ``--objectives`` (paper or energy), every
strategy runs through the project's own runner (same cost per run, the energy KPI on for every
run) and is scored on the pair ``--pair``: ``J`` = (J1, J2) of P1, ``physical`` = (RMS speed
error, fuel_equivalent_g). The dense reference is its own set of >= 200 runs (the 0.05 lattice
plus 40 log-spaced triples along a2 = 0), never a seed of any strategy. As in the issue: runs with
RMS speed error <= 0.5 m/s, the pair scaled by the reference front's range, reference point
(1.1, 1.1); a strategy scores HV(its front) / HV(reference). The lattice, random and adaptive
sweeps are the same runs for both pairs (the adaptive sweep refines the planes its ``refine_on``
names: by default both the objective set's P1 and the physical pair); Optuna and pymoo optimise
the scored pair.

    python benchmarks/bench_explore.py [--objectives paper|energy] [--pair J|physical] [--out DIR]
                                       [--jobs N] [--seeds 5] [--cycle udds]

Results are cached in DIR (default benchmarks/out/explore), so a second call only prints.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.analysis.pareto import hypervolume, is_nondominated
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

COUNTS = (10, 20, 40, 80)
LIBRARY_RUNS = 80
RMS_BOUND = 0.564
"""The libraries get admissibility as a constraint RMS speed error <= 0.564 m/s (UDDS reference's best + 0.5)."""
SCORE_RMS = 0.5
"""Runs scored on UDDS: RMS speed error <= 0.5 m/s (as in the issue). On another cycle (``--cycle``)
both bounds are the reference's best-tracking run + 0.5 m/s (HWFET's paper set cannot track to 0.5)."""


def weights_of(x: np.ndarray):
    from pareto_shev.studies.tune import weights_of as w

    return w(float(x[0]), float(x[1]))


PAIRS = {"J": ("J1", "J2"), "physical": ("rms_speed_error_mps", "fuel_equivalent_g")}
ADAPTIVE_VARIANTS = (
    ("log_midpoint", "both"),  # the default
    ("midpoint", "both"),
    ("chord_normal", "both"),
    ("log_midpoint", "P1"),
    ("log_midpoint", "physical"),
)
"""(rule, refine_on) of the adaptive sweeps benchmarked (all extend the front's economical end)."""


def library_runs(
    method: str, seed: int, out: Path, jobs: int, objectives: str, pair: tuple[str, str], cycle: str, rms_bound: float
) -> pd.DataFrame:
    """LIBRARY_RUNS closed loops proposed by an Optuna sampler or pymoo's NSGA-II, through our runner."""
    import dataclasses

    from pareto_shev.config.scenario import default_scenario
    from pareto_shev.studies.executor import RunExecutor
    from pareto_shev.studies.results_dir import ResultsDir
    from pareto_shev.studies.runner import make_spec

    executor = RunExecutor(ResultsDir(out), jobs=jobs)
    base = default_scenario()
    base = dataclasses.replace(
        base, cycle=cycle, controller=dataclasses.replace(base.controller, objectives=objectives)
    )
    from pareto_shev.simulation.energy_value import with_energy_price

    base = with_energy_price(base, None)
    batch = max(1, executor.workers)
    rows: list[dict] = []

    def evaluate(xs: list[np.ndarray]) -> list[dict]:
        specs = [make_spec(0, base.replace(weights=weights_of(x)), weights_of(x), method) for x in xs]
        recs = executor.execute(specs)
        rows.extend(recs)
        return recs

    def objectives(r: dict) -> tuple[list[float], float]:
        if r.get("status") != "ok":
            return [1e9, 1e9], 1e9
        return [float(r[pair[0]]), float(r[pair[1]])], float(r["rms_speed_error_mps"]) - rms_bound

    if method.startswith("optuna"):
        import warnings

        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kind = optuna.samplers.TPESampler if method == "optuna_tpe" else optuna.samplers.NSGAIISampler
            extra = {"population_size": 10} if method == "optuna_nsga2" else {}
            sampler = kind(seed=seed, constraints_func=lambda t: [t.user_attrs["g"]], **extra)
        study = optuna.create_study(directions=["minimize", "minimize"], sampler=sampler)
        dists = {
            "log10_a1": optuna.distributions.FloatDistribution(-3.0, 0.0),
            "fuel_share": optuna.distributions.FloatDistribution(0.0, 1.0),
        }
        while len(rows) < LIBRARY_RUNS:
            trials = [study.ask(dists) for _ in range(min(batch, LIBRARY_RUNS - len(rows)))]
            xs = [np.array([t.params["log10_a1"], t.params["fuel_share"]]) for t in trials]
            for t, r in zip(trials, evaluate(xs)):
                f, g = objectives(r)
                t.set_user_attr("g", g)
                study.tell(t, f)
    else:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem

        problem = Problem(n_var=2, n_obj=2, n_ieq_constr=1, xl=np.array([-3.0, 0.0]), xu=np.array([0.0, 1.0]))
        algorithm = NSGA2(pop_size=10)
        algorithm.setup(problem, termination=("n_eval", LIBRARY_RUNS), seed=seed, verbose=False)
        while algorithm.has_next() and len(rows) < LIBRARY_RUNS:
            pop = algorithm.ask()
            recs = evaluate(list(pop.get("X")))
            scored = [objectives(r) for r in recs]
            pop.set("F", np.array([f for f, _ in scored]), "G", np.array([[g] for _, g in scored]))
            algorithm.tell(infills=pop)
    return pd.DataFrame(rows[:LIBRARY_RUNS])


def run(definition: dict, out: Path, jobs: int) -> tuple[pd.DataFrame, float]:
    t0 = time.perf_counter()
    res = SweepRunner(sweep_from_dict(definition), out, jobs=jobs).run()
    return res.table, time.perf_counter() - t0


def scaled_points(
    table: pd.DataFrame, lo: np.ndarray, span: np.ndarray, pair: tuple[str, str], rms_max: float = SCORE_RMS
) -> np.ndarray:
    ok = table[(table.status == "ok") & (table.rms_speed_error_mps <= rms_max)]
    return (ok[list(pair)].to_numpy(float) - lo) / span


def score(
    table: pd.DataFrame,
    lo: np.ndarray,
    span: np.ndarray,
    ref_hv: float,
    pair: tuple[str, str],
    rms_max: float = SCORE_RMS,
) -> float:
    z = scaled_points(table, lo, span, pair, rms_max)
    if len(z) == 0:
        return 0.0
    return hypervolume(z, np.array([1.1, 1.1])) / ref_hv


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/explore"))
    ap.add_argument("--jobs", type=int, default=-1)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--objectives", choices=("paper", "energy"), default="paper")
    ap.add_argument("--pair", choices=tuple(PAIRS), default="J")
    ap.add_argument("--cycle", default="udds")
    args = ap.parse_args()
    pair = PAIRS[args.pair]
    out = args.out / args.objectives if args.cycle == "udds" else args.out / args.cycle / args.objectives
    base = {"cycles": [args.cycle], "scenario": {"controller": {"objectives": args.objectives}}}
    edge = [[float(a), 0.0, float(1 - a)] for a in np.logspace(-2.5, 0, 40)]
    reference, t_ref = run(
        {**base, "name": "reference", "weights": {"source": "lattice", "step": 0.05}}, out / "reference", args.jobs
    )
    edge_t, t_edge = run(
        {**base, "name": "reference_edge", "weights": {"source": "list", "triples": edge}}, out / "reference", args.jobs
    )
    dense = pd.concat([reference, edge_t], ignore_index=True).drop_duplicates("run_id")
    best = float(dense.loc[dense.status == "ok", "rms_speed_error_mps"].min())
    rms_max, rms_bound = (SCORE_RMS, RMS_BOUND) if args.cycle == "udds" else (best + 0.5, best + 0.5)
    ok = dense[(dense.status == "ok") & (dense.rms_speed_error_mps <= rms_max)]
    pts = ok[list(pair)].to_numpy(float)
    front = pts[is_nondominated(pts)]
    lo, span = front.min(axis=0), np.ptp(front, axis=0)
    ref_hv = hypervolume((pts - lo) / span, np.array([1.1, 1.1]))
    print(f"{args.cycle}, {args.objectives} objective set, scored on {pair} (runs with RMS <= {rms_max:.3f} m/s)")

    def sc(t: pd.DataFrame) -> float:
        return score(t, lo, span, ref_hv, pair, rms_max)

    print(f"dense reference: {len(dense)} runs ({t_ref + t_edge:.0f} s), {len(front)} on the admissible front")

    rows = []
    for step, n in ((0.25, 15), (0.2, 21), (0.125, 45), (0.1, 66)):
        t, wall = run(
            {**base, "name": f"lattice_{step}", "weights": {"source": "lattice", "step": step}},
            out / "lattice",
            args.jobs,
        )
        rows.append(("lattice", n, sc(t), float(t.wall_time_s.sum())))
    for count in COUNTS:
        for seed in range(args.seeds):
            t, wall = run(
                {
                    **base,
                    "name": f"random_{count}_{seed}",
                    "weights": {"source": "random", "count": count, "seed": seed},
                },
                out / f"random_{seed}",
                args.jobs,
            )
            rows.append(("random", count, sc(t), float(t.wall_time_s.sum())))
    for rule, plane in ADAPTIVE_VARIANTS:
        t, wall = run(
            {
                **base,
                "name": f"adaptive_{rule}_{plane}",
                "weights": {
                    "source": "adaptive",
                    "budget": max(COUNTS),
                    "rule": rule,
                    "refine_on": plane,
                    "max_gap": 0.0,
                    "patience": 1000,
                },
            },
            out / f"adaptive_{rule}_{plane}",
            args.jobs,
        )
        for count in COUNTS:  # an adaptive sweep's first n runs are its sweep with budget n
            first = t.iloc[:count]
            rows.append((f"adaptive {rule} ({plane})", count, sc(first), float(first.wall_time_s.sum())))
    for method in ("optuna_tpe", "optuna_nsga2", "pymoo_nsga2"):
        for seed in range(args.seeds):
            t = library_runs(
                method,
                seed,
                out / f"{method}_{args.pair}_{seed}",
                args.jobs,
                args.objectives,
                pair,
                args.cycle,
                rms_bound,
            )
            for count in COUNTS:
                first = t.iloc[:count]
                rows.append((method, count, sc(first), float(first.wall_time_s.sum())))
    # wall_s: the closed loops' own wall time summed (one core), so cached strategies are not free
    df = pd.DataFrame(rows, columns=["strategy", "runs", "hv_ratio", "wall_s"])
    summary = df.groupby(["strategy", "runs"]).agg(
        hv_median=("hv_ratio", "median"),
        hv_min=("hv_ratio", "min"),
        hv_max=("hv_ratio", "max"),
        wall_median_s=("wall_s", "median"),
    )
    print(summary.to_string(float_format=lambda x: f"{x:.3f}"))
    summary.to_csv(out / f"summary_{args.pair}.csv")


if __name__ == "__main__":
    main()
