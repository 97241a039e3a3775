"""Fitting the logistic weight schedule to a sweep's static front.

Each evaluation is a closed loop, so the search is derivative-free and spends a fixed budget of
evaluations, in parallel batches: a coarse grid over (k, e0) with the other parameters at a start
taken from the knee, then a seeded (1 + lambda) evolution strategy in the bounded box of all five
parameters (lambda = the batch size, the step halved after a round without improvement). Every
evaluation is a run of the sweep's own runner, stored like a sweep run (``runs/<id>.json`` and its
compressed trajectory, the run id covering the schedule), so a fit resumes and re-runs nothing stored.

Criteria (all minimised):

* ``budget``: J2 subject to J1 <= a budget (default: the knee's J1), as J2 (1 + 10 max(0, J1/B - 1));
* ``utopia``: distance to the utopia point in (J1, J2) normalised by the static front's range;
* ``dominate``: max((J1 - J1_p)/J1_p, (J2 - J2_p)/J2_p) for a chosen static point p (default the knee):
  negative when the schedule dominates p.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pareto_shev.analysis.fronts import knee_row
from pareto_shev.analysis.pareto import is_nondominated
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.summary import RESULT_KPIS
from pareto_shev.studies.results_dir import ResultsDir, group_key, parse_group_key
from pareto_shev.studies.runner import RunExecutor, check_jobs, make_spec, workers

CRITERIA = ("budget", "utopia", "dominate")
PARAM_NAMES = ("steepness", "midpoint", "alpha1_low", "alpha1_high", "fuel_share")
DEFAULT_BOUNDS = ((0.0, 20.0), (0.0, 10.0), (0.0, 1.0), (0.0, 1.0), (0.0, 1.0))


def minimise_bounded(
    evaluate: Callable[[list[np.ndarray]], list[float]],
    x0: np.ndarray,
    bounds: Sequence[tuple[float, float]],
    *,
    grid: list[np.ndarray],
    budget: int,
    batch: int,
    seed: int,
) -> tuple[np.ndarray, float, list[tuple[np.ndarray, float]]]:
    """Grid then (1 + lambda) evolution strategy within ``bounds``; ``evaluate`` takes a batch.

    Returns the best point, its value and every (point, value) evaluated, in order.
    """
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    history: list[tuple[np.ndarray, float]] = []

    def run(points: list[np.ndarray]) -> None:
        points = [np.clip(p, lo, hi) for p in points]
        for p, v in zip(points, evaluate(points)):
            history.append((p, float(v) if math.isfinite(v) else math.inf))

    first = [np.clip(np.asarray(x0, dtype=float), lo, hi)] + [np.clip(g, lo, hi) for g in grid]
    run(first[: max(1, budget)])
    best_x, best_v = min(history, key=lambda h: h[1])
    step = 0.25 * (hi - lo)
    while len(history) < budget:
        n = min(batch, budget - len(history))
        cand = [best_x + step * rng.standard_normal(len(lo)) for _ in range(n)]
        before = best_v
        run(cand)
        best_x, best_v = min(history, key=lambda h: h[1])
        if best_v >= before:
            step = step / 2
    return best_x, best_v, history


def _vector_to_schedule(x: np.ndarray, q: tuple[float, float]) -> LogisticSchedule:
    k, e0, a, b, r = (float(v) for v in x)
    return LogisticSchedule(
        steepness=k, midpoint=e0, alpha1_low=min(a, b), alpha1_high=max(a, b), fuel_share=r,
        q_position_per_m2=q[0], q_speed_per_mps2=q[1],
    )  # fmt: skip


class ScheduleFitter:
    """Fit a :class:`LogisticSchedule` to a sweep (scikit-learn style: settings here, work in ``fit``).

    Parameters
    ----------
    criterion : "budget", "utopia" or "dominate" (module docstring).
    budget_j1 : the J1 budget for ``budget`` (default: the knee's J1).
    reference_run : run_id of the static point for ``dominate`` (default: the knee).
    evaluations : closed loops to spend.
    seed : seed of the search.
    jobs : parallel closed loops (-1: all cores).
    bounds : (low, high) for steepness, midpoint, alpha1_low, alpha1_high, fuel_share.
    progress : called as ``progress(done, budget, best_value)``.

    Attributes (after ``fit``)
    --------------------------
    schedule_ : the best schedule.
    record_ : its closed-loop objectives and KPIs.
    evaluations_ : DataFrame of every evaluation.
    comparison_ : where it falls against the static front.
    """

    def __init__(
        self,
        *,
        criterion: str = "budget",
        budget_j1: float | None = None,
        reference_run: str | None = None,
        evaluations: int = 30,
        seed: int = 0,
        jobs: int = -1,
        bounds: Sequence[tuple[float, float]] = DEFAULT_BOUNDS,
        progress: Callable[[int, int, float], None] | None = None,
    ) -> None:
        self.criterion = criterion
        self.budget_j1 = budget_j1
        self.reference_run = reference_run
        self.evaluations = evaluations
        self.seed = seed
        self.jobs = jobs
        self.bounds = tuple(bounds)
        self.progress = progress

    def _validate(self) -> None:
        if self.criterion not in CRITERIA:
            raise ConfigError(f"criterion: must be one of {', '.join(CRITERIA)}, got {self.criterion!r}")
        if isinstance(self.evaluations, bool) or not isinstance(self.evaluations, int) or self.evaluations < 1:
            raise ConfigError(f"evaluations: must be an integer >= 1, got {self.evaluations!r}")
        check_jobs(self.jobs)
        if self.budget_j1 is not None and not (self.budget_j1 > 0):
            raise ConfigError(f"budget_j1: must be > 0, got {self.budget_j1!r}")
        if len(self.bounds) != 5 or any(lo > hi for lo, hi in self.bounds):
            raise ConfigError(f"bounds: need five (low, high) pairs with low <= high, got {self.bounds!r}")

    def fit(self, results_dir: str | Path, group: str | None = None) -> ScheduleFitter:
        """Fit against the static front of ``group`` ("GROUP:CYCLE", default the first) in ``results_dir``."""
        self._validate()
        results = ResultsDir(results_dir)
        table = results.load_results()
        scenarios = results.group_scenarios()
        keys = sorted(scenarios) or sorted({group_key(g, c) for g, c in zip(table.group, table.cycle)})
        key = group or keys[0]
        if key not in scenarios:
            raise ConfigError(f"group: {key!r} is not a group of this sweep (groups: {', '.join(keys)})")
        g, cycle = parse_group_key(key)
        static = table[(table.group == g) & (table.cycle == cycle) & (table.status == "ok")]
        if len(static) < 2:
            raise ConfigError(f"group {key}: needs at least 2 successful static runs to fit against")
        scenario = scenarios[key]
        self.group_key_ = key
        self.static_ = static
        knee = knee_row(static)
        self.knee_ = knee
        crit = self._criterion(static, knee)
        q = (scenario.controller.q_position_per_m2, scenario.controller.q_speed_per_mps2)
        a2, a3 = float(knee.alpha2), float(knee.alpha3)
        x0 = np.array(
            [1.0, 0.0, float(knee.alpha1), min(1.0, float(knee.alpha1) + 0.5), a2 / (a2 + a3) if a2 + a3 else 0.5]
        )
        grid = [np.array([k, e0, *x0[2:]]) for k in (0.1, 1.0, 10.0) for e0 in (0.0, 1.0, 5.0)]
        executor = RunExecutor(results, jobs=self.jobs)
        records: dict[str, dict[str, Any]] = {}

        def spec_of(x: np.ndarray):
            return make_spec(g, scenario, scenario.weights, "schedule", _vector_to_schedule(x, q))

        def evaluate(points: list[np.ndarray]) -> list[float]:
            specs = [spec_of(p) for p in points]
            values = []
            for spec, rec in zip(specs, executor.execute(specs)):
                rec = {**spec.policy.to_dict(), **rec}
                rec["criterion_value"] = crit(rec) if rec.get("status") == "ok" else math.inf
                records[spec.run_id] = rec
                values.append(rec["criterion_value"])
            if self.progress is not None:
                self.progress(len(records), self.evaluations, min(r["criterion_value"] for r in records.values()))
            return values

        batch = max(2, workers(self.jobs))
        best_x, best_v, history = minimise_bounded(
            evaluate, x0, self.bounds, grid=grid, budget=self.evaluations, batch=batch, seed=self.seed
        )
        best = spec_of(best_x)
        self.schedule_ = best.policy
        self.record_ = records[best.run_id]
        self.criterion_value_ = best_v
        self.evaluations_ = pd.DataFrame([records[spec_of(x).run_id] for x, _ in history])
        self.comparison_ = compare_to_front(self.record_, static)
        # Control experiment: the same weights on average, held fixed. If this matches the schedule,
        # the gain comes from the weights' level, not from their variation.
        traj = results.read_trajectory(best.run_id)
        mean = traj[["alpha1", "alpha2", "alpha3"]].iloc[:-1].mean()
        share = float(mean.alpha2 / (mean.alpha2 + mean.alpha3)) if mean.alpha2 + mean.alpha3 > 0 else 0.5
        fixed = np.array([0.0, 0.0, float(mean.alpha1), float(mean.alpha1), share])
        evaluate([fixed])
        fixed_rec = records[spec_of(fixed).run_id]
        self.comparison_["static_at_mean_weights"] = {
            "weights": [float(mean.alpha1), float(mean.alpha2), float(mean.alpha3)],
            "J1": fixed_rec.get("J1"),
            "J2": fixed_rec.get("J2"),
            "fuel_g": fixed_rec.get("fuel_g"),
            "status": fixed_rec.get("status"),
        }
        self.scenario_ = scenario
        self.results_ = results
        self.results_dir_ = results.path
        self.best_run_id_ = best.run_id
        return self

    def _criterion(self, static: pd.DataFrame, knee: pd.Series) -> Callable[[dict[str, Any]], float]:
        if self.criterion == "budget":
            budget = self.budget_j1 if self.budget_j1 is not None else float(knee.J1)
            self.budget_used_ = budget
            return lambda r: r["J2"] * (1.0 + 10.0 * max(0.0, r["J1"] / budget - 1.0))
        if self.criterion == "utopia":
            pts = np.array(static[["J1", "J2"]], dtype=float)
            front = pts[is_nondominated(pts)]
            lo, hi = front.min(axis=0), front.max(axis=0)
            span = np.where(hi > lo, hi - lo, 1.0)
            return lambda r: float(np.hypot((r["J1"] - lo[0]) / span[0], (r["J2"] - lo[1]) / span[1]))
        if self.reference_run is not None:
            ref = static[static.run_id == self.reference_run]
            if ref.empty:
                raise ConfigError(f"reference_run: {self.reference_run!r} is not a successful run of this group")
            point = ref.iloc[0]
        else:
            point = knee
        self.reference_point_ = point
        return lambda r: max((r["J1"] - point.J1) / abs(point.J1), (r["J2"] - point.J2) / abs(point.J2))

    def write(self) -> Path:
        """Write ``schedule.json``, the scheduled run's trajectory and the plots into the results directory."""
        out = self.results_dir_
        traj = self.results_.read_trajectory(self.best_run_id_)
        self.results_.write_csv("schedule_trajectory.csv", traj, float_format="%.9g")
        self.results_.write_csv("schedule_evaluations.csv", self.evaluations_)
        doc = {
            "group_key": self.group_key_,
            "schedule": self.schedule_.to_dict(),
            "criterion": self.criterion,
            "criterion_value": self.criterion_value_,
            "budget_j1": getattr(self, "budget_used_", None),
            "reference_run": getattr(self, "reference_point_", pd.Series({"run_id": None})).get("run_id"),
            "evaluations_used": int(len(self.evaluations_)),
            "seed": self.seed,
            "J1": self.record_["J1"],
            "J2": self.record_["J2"],
            "run_id": self.best_run_id_,
            "kpis": {k: self.record_.get(k) for k in RESULT_KPIS if k not in ("J1", "J2")},
            "comparison": self.comparison_,
            "knee": {"run_id": str(self.knee_.run_id), "J1": float(self.knee_.J1), "J2": float(self.knee_.J2)},
        }
        self.results_.write_json("schedule.json", doc)
        _schedule_plots(self.schedule_, traj, out)
        return out / "schedule.json"


def compare_to_front(record: dict[str, Any], static: pd.DataFrame) -> dict[str, Any]:
    """Which static points the scheduled run dominates, and its J2 offset from the front at equal J1."""
    j1, j2 = record["J1"], record["J2"]
    dominated = static[(j1 <= static.J1) & (j2 <= static.J2) & ((j1 < static.J1) | (j2 < static.J2))]
    pts = np.array(static[["J1", "J2"]], dtype=float)
    front = static[is_nondominated(pts)].sort_values("J1")
    dominated_by = static[(static.J1 <= j1) & (static.J2 <= j2) & ((static.J1 < j1) | (static.J2 < j2))]
    if front.J1.min() <= j1 <= front.J1.max() and len(front) > 1:
        j2_front = float(np.interp(j1, front.J1, front.J2))
        offset = j2 - j2_front
    else:
        j2_front, offset = None, None
    return {
        "dominates_static_runs": [str(r) for r in dominated.run_id],
        "dominated_by_static_runs": [str(r) for r in dominated_by.run_id],
        "on_or_beyond_front": bool(dominated_by.empty),
        "front_J2_at_same_J1": j2_front,
        "J2_offset_from_front": offset,
    }


def _schedule_plots(schedule: LogisticSchedule, traj: pd.DataFrame, out: Path) -> None:
    es = traj.position_m - traj.ref_position_m
    ev = traj.speed_mps - traj.ref_speed_mps
    e = schedule.error(es, ev)
    e_max = max(float(np.nanmax(e)) * 1.2, schedule.midpoint * 2 + 1.0)
    grid = np.linspace(0, e_max, 400)
    fig = Figure(figsize=(6.5, 4))
    ax = fig.subplots()
    ax.plot(grid, schedule.alpha1(grid), "C0")
    ax.set_xlabel("tracking error e = q_s es^2 + q_v ev^2 [m^2 + (m/s)^2]")
    ax.set_ylabel("a1 (tracking weight)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title("Logistic schedule a1(e)")
    fig.tight_layout()
    fig.savefig(out / "schedule_alpha1_vs_error.png", dpi=100)
    fig = Figure(figsize=(9, 4))
    ax1 = fig.subplots()
    ax1.plot(traj.time_s, traj.alpha1, "C3", lw=1, label="a1(t)")
    ax1.set_ylabel("a1")
    ax1.set_xlabel("time [s]")
    ax2 = ax1.twinx()
    ax2.plot(traj.time_s, traj.ref_speed_mps, "k--", lw=0.8, label="reference speed")
    ax2.plot(traj.time_s, traj.speed_mps, "C0", lw=0.8, label="speed")
    ax2.set_ylabel("speed [m/s]")
    fig.legend(loc="upper right")
    ax1.set_title("Tracking weight along the cycle")
    fig.tight_layout()
    fig.savefig(out / "schedule_alpha1_along_cycle.png", dpi=100)
