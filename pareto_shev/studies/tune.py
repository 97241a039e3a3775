"""Weight tuning for a target: minimise one KPI subject to KPI bounds, on one cycle or robustly on several.

``Tuner`` (and ``pareto-shev tune``) seeds itself from the runs already in a results directory,
proposes new weight triples with Optuna's TPE sampler (constraints as Optuna constraints; ask/tell,
so the project's own runner runs each batch in parallel and stores every run, and nothing stored
is ever run again), and writes ``tune.json``. Weights are searched as log10(a1) in [-3, 0] and the
fuel share r = a2 / (a2 + a3) in [0, 1]: fronts of P2 crowd at small a1.

With several cycles every constraint must hold on every cycle, and the objective is the worst
(``aggregate = "worst"``) or the mean of the KPI over the cycles.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import admissible_mask
from pareto_shev.analysis.sample_aggregates import SAMPLE_AGGREGATES, aggregated_table
from pareto_shev.config.weights import Weights
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.errors import ConfigError, ParetoShevError
from pareto_shev.model.cycles import load_cycle
from pareto_shev.simulation.summary import NUMERIC_KPIS, RESULT_KPIS
from pareto_shev.studies.executor import RunExecutor, check_jobs
from pareto_shev.studies.results_dir import ResultsDir, parse_group_key
from pareto_shev.studies.robustness import SampledRuns, parse_robustness
from pareto_shev.studies.tune_policies import (  # noqa: F401 - the search spaces' names, re-exported
    A1_LOG10_MIN,
    SCHEDULE_BOUNDS,
    SCHEDULE_LOG,
    FixedWeightsSpace,
    ScheduleSpace,
    SearchSpace,
    params_of,
    weights_of,
)

AGGREGATES = ("worst", "mean")
POLICIES = ("fixed", "schedule")
TUNE_FILES = {"fixed": "tune.json", "schedule": "tune_schedule.json"}
"""The document each policy writes, so a fixed-weight tuning and a schedule tuning sit side by side."""
_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*([-+0-9.eE]+)\s*$")


class InfeasibleError(ParetoShevError):
    """No evaluated run satisfies the constraints (the message names the closest one)."""


@dataclass(frozen=True)
class Constraint:
    """``kpi <= value`` or ``kpi >= value``."""

    kpi: str
    op: str
    value: float

    @classmethod
    def parse(cls, text: str) -> Constraint:
        m = _CONSTRAINT.match(text)
        if not m:
            raise ConfigError(f"subject_to: expected KPI<=VALUE or KPI>=VALUE, got {text!r}")
        try:
            value = float(m.group(3))
        except ValueError:
            raise ConfigError(f"subject_to: {text!r}: {m.group(3)!r} is not a number") from None
        return cls(m.group(1), m.group(2), value)

    def violation(self, x: float) -> float:
        """> 0 when violated (by how much), <= 0 when satisfied (its slack, negated)."""
        if not math.isfinite(x):
            return math.inf
        return x - self.value if self.op == "<=" else self.value - x

    def __str__(self) -> str:
        return f"{self.kpi}{self.op}{self.value:g}"


def _number(value: Any) -> float:
    """A record's KPI as a float: NaN when it is missing or null (a KPI that could not be computed)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def aggregate_kpi(values: Sequence[float], how: str) -> float:
    """The worst (largest) or the mean of a KPI over cycles; NaN when any cycle's value is missing (a failed
    run or a KPI that could not be computed), so that a candidate is never judged on part of its cycles."""
    if not values or not all(math.isfinite(v) for v in values):
        return math.nan
    return max(values) if how == "worst" else float(np.mean(values))


class Tuner:
    """Tune the weights of one group of a results directory (scikit-learn style: ``run`` does the work).

    Parameters
    ----------
    results_dir : a sweep's results directory (its runs seed the search).
    minimise : the KPI to minimise (any numeric column of the results).
    subject_to : constraints "KPI<=VALUE" / "KPI>=VALUE".
    cycles : cycles to hold the constraints and aggregate the objective on (default: the group's).
    aggregate : "worst" or "mean" over cycles.
    policy : "fixed" (weights held through the run) or "schedule" (the logistic schedule of
        ``control.weight_policies``: steepness, midpoint, a1 range and fuel share searched; the result
        carries a control run at the schedule's mean weights held fixed).
    group : "GROUP:CYCLE" of the scenario to tune (default: the first).
    budget : closed-loop runs the sampler may propose beyond the seeds (a run on each cycle counts once);
        runs already stored are not run again, so a resumed search costs only what is missing.
    jobs, seed : parallel workers; seed of the sampler.
    progress : called as ``progress(done, budget, best)`` after every batch.
    """

    def __init__(
        self,
        results_dir: str | Path,
        *,
        minimise: str,
        subject_to: Sequence[str] = (),
        cycles: Sequence[str] | None = None,
        aggregate: str = "worst",
        policy: str = "fixed",
        group: str | None = None,
        budget: int = 25,
        jobs: int = -1,
        seed: int = 0,
        progress: Callable[[int, int, float], None] | None = None,
        sample_aggregate: str | None = None,
    ) -> None:
        self.results = ResultsDir(results_dir)
        self.minimise = minimise
        self.constraints = [Constraint.parse(c) for c in subject_to]
        self.cycles = list(cycles) if cycles is not None else None
        self.aggregate = aggregate
        self.policy = policy
        self.group = group
        self.budget = budget
        self.jobs = jobs
        self.seed = seed
        self.progress = progress
        self.sample_aggregate = sample_aggregate

    def _validate(self, table: pd.DataFrame) -> None:
        if self.aggregate not in AGGREGATES:
            raise ConfigError(f"aggregate: must be one of {', '.join(AGGREGATES)}, got {self.aggregate!r}")
        if self.policy not in POLICIES:
            raise ConfigError(f"policy: must be one of {', '.join(POLICIES)}, got {self.policy!r}")
        robust = "robustness" in self.results.meta()
        if self.sample_aggregate is not None and self.sample_aggregate not in SAMPLE_AGGREGATES:
            raise ConfigError(
                f"sample_aggregate: must be one of {', '.join(SAMPLE_AGGREGATES)}, got {self.sample_aggregate!r}"
            )
        if self.sample_aggregate is not None and not robust:
            raise ConfigError(
                f"sample_aggregate: {self.sample_aggregate!r}, but the sweep in {self.results.path} has no samples "
                "([robustness])"
            )
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ConfigError(f"budget: must be an integer >= 1, got {self.budget!r}")
        check_jobs(self.jobs)
        for kpi in [self.minimise] + [c.kpi for c in self.constraints]:
            if kpi not in NUMERIC_KPIS:
                kind = "not a number" if kpi in RESULT_KPIS else "unknown"
                raise ConfigError(f"KPI: {kpi!r} is {kind} (numeric KPIs: {', '.join(NUMERIC_KPIS)})")
        if self.cycles is not None and not any(isinstance(c, str) and c.strip() for c in self.cycles):
            raise ConfigError("cycles: give at least one cycle name")
        for i, name in enumerate(self.cycles or []):
            if not isinstance(name, str) or not name.strip():
                raise ConfigError(f"cycles[{i}]: empty cycle name in {self.cycles!r}")
            try:
                load_cycle(name)
            except ConfigError as exc:
                raise ConfigError(f"cycles[{i}]: {exc}") from None

    def run(self) -> dict[str, Any]:
        """Search, then write and return the document (``tune.json``, or ``tune_schedule.json`` for a schedule)."""
        import optuna  # a core dependency (the toolkit's own weight tuning)

        table = self.results.load_results()
        self._validate(table)
        self.results.check_writable()  # before any closed loop runs
        with self.results.lock():
            return self._search(table, optuna)

    def _search(self, table: pd.DataFrame, optuna) -> dict[str, Any]:
        scenarios = self.results.group_scenarios()
        keys = sorted(scenarios)
        key = self.group or (keys[0] if keys else None)
        if key not in scenarios:
            raise ConfigError(f"group: {key!r} is not a group of this sweep (groups: {', '.join(keys)})")
        base = scenarios[key]
        space: SearchSpace = (
            ScheduleSpace(base.controller.q_position_per_m2, base.controller.q_speed_per_mps2)
            if self.policy == "schedule"
            else FixedWeightsSpace()
        )
        search = _Search(self, table, optuna, key, base, space)
        search.seed()
        stop = search.explore()
        schedule_specs = search.specs_for if isinstance(space, ScheduleSpace) else None
        return self._write(key, search.cycles, search.evaluated, search.new_runs, stop, schedule_specs, search.executor)

    def _rule(self):
        from pareto_shev.analysis.admissible import AdmissibleRule

        meta = self.results.meta().get("admissible") or {}
        return AdmissibleRule(**meta) if meta else AdmissibleRule()

    def _infeasible(self, entries: list[dict], cycles: list[str]) -> InfeasibleError:
        """The error when no evaluated weighting meets the constraints: it names the closest and its values."""
        closest = min(
            entries,
            key=lambda e: (
                sum(max(v, 0) for v in e["violation"] if math.isfinite(v))
                if all(math.isfinite(v) for v in e["violation"])
                else math.inf
            ),
        )
        w = closest["weights"]
        recs = closest["records"]
        values = "; ".join(
            f"{c}: {con.kpi} {_number(recs[c].get(con.kpi)):.5g}" for c in cycles for con in self.constraints
        )
        return InfeasibleError(
            f"subject_to: no run satisfies {', '.join(map(str, self.constraints)) or 'admissibility'} on "
            f"{', '.join(cycles)}; closest: weights ({w.alpha1:.4g}, {w.alpha2:.4g}, {w.alpha3:.4g})"
            + (f" with {values}" if values else " (not admissible: it does not drive the cycle)")
        )

    def _write(
        self, key: str, cycles: list[str], evaluated: dict, new_runs: int, stop: str, schedule_specs=None, executor=None
    ) -> dict[str, Any]:
        entries = list(evaluated.values())
        feasible = [e for e in entries if max(e["violation"], default=0.0) <= 0 and math.isfinite(e["objective"])]
        if not feasible:
            raise self._infeasible(entries, cycles)
        best = min(feasible, key=lambda e: e["objective"])
        w = best["weights"]
        slack = {str(c): -v for c, v in zip(self.constraints, best["violation"])}
        relative = {str(c): abs(-v) / max(abs(c.value), 1e-12) for c, v in zip(self.constraints, best["violation"])}
        binding = min(relative, key=relative.get) if relative else None
        doc = {
            "group_key": key,
            "minimise": self.minimise,
            "subject_to": [str(c) for c in self.constraints],
            "cycles": cycles,
            "aggregate": self.aggregate,
            "sample_aggregate": (self.sample_aggregate or "mean") if "robustness" in self.results.meta() else None,
            "policy": self.policy,
            "weights": [w.alpha1, w.alpha2, w.alpha3],
            "objective": best["objective"],
            "kpis": {c: {k: best["records"][c].get(k) for k in RESULT_KPIS} for c in cycles},
            "run_ids": {c: best["records"][c].get("run_id") for c in cycles},
            "constraint_slack": slack,
            "binding_constraint": binding,
            "runs_evaluated": len(entries),
            "new_runs": new_runs,
            "budget": self.budget,
            "seed": self.seed,
            "stopping_reason": stop,
            "evaluations": [
                {"weights": list(e["weights"].as_tuple()), "objective": e["objective"], "violation": e["violation"]}
                for e in entries
            ],
        }
        if len(cycles) > 1:
            doc["robustness"] = self._robustness(entries, best, cycles)
        if schedule_specs is not None:
            doc["schedule"] = best["candidate"].to_dict()
            doc["control_fixed_mean"] = self._fixed_mean_control(best, cycles, schedule_specs, executor)
            doc["new_runs"] += doc["control_fixed_mean"]["new_runs"]  # the control is a closed loop too
        doc["file"] = TUNE_FILES[self.policy]
        self.results.write_json(doc["file"], doc)
        return doc

    def _fixed_mean_control(self, best: dict, cycles: list[str], specs_for, executor) -> dict[str, Any]:
        """The schedule's mean weights held fixed (a constant schedule): if it matches the schedule, the gain
        came from the weights' level, not from varying them."""
        w = best["weights"]
        rest = w.alpha2 + w.alpha3
        share = w.alpha2 / rest if rest > 0 else 0.5
        c = best["candidate"]
        fixed = LogisticSchedule(
            steepness=0.0,
            midpoint=0.0,
            alpha1_low=w.alpha1,
            alpha1_high=w.alpha1,
            fuel_share=share,
            q_position_per_m2=c.q_position_per_m2,
            q_speed_per_mps2=c.q_speed_per_mps2,
        )
        specs = specs_for(fixed)
        missing = sum(1 for s in specs if executor.results.load_record(s.run_id) is None)
        recs = executor.execute(specs)
        values = [_number(r.get(self.minimise)) for r in recs]
        return {
            "new_runs": missing,
            "weights": [w.alpha1, w.alpha2, w.alpha3],
            "objective": aggregate_kpi(values, self.aggregate),
            "kpis": {r["cycle"]: {k: r.get(k) for k in RESULT_KPIS} for r in recs},
        }

    def _robustness(self, entries: list[dict], best: dict, cycles: list[str]) -> dict[str, Any]:
        """Each cycle's KPI for the tuned weights against that cycle's best evaluated run under the same
        constraints (regret in %), and the same for the weights the search would pick on the first
        cycle alone (among the same evaluated weightings): does a one-cycle tuning carry over?"""
        kpi = self.minimise

        def value(e: dict, c: str) -> float:
            v = e["records"][c].get(kpi)
            return float(v) if v is not None else math.nan

        best_on = {}
        for c in cycles:
            pool = [value(e, c) for e in entries if e["feasible_on"][c] and math.isfinite(value(e, c))]
            best_on[c] = min(pool) if pool else math.nan

        def regret(e: dict) -> dict[str, float | None]:
            out = {}
            for c in cycles:
                b = best_on[c]
                out[c] = 100.0 * (value(e, c) - b) / abs(b) if math.isfinite(b) and b != 0 else None
            return out

        home = cycles[0]
        home_pool = [e for e in entries if e["feasible_on"][home] and math.isfinite(value(e, home))]
        home_best = min(home_pool, key=lambda e: value(e, home)) if home_pool else None
        doc: dict[str, Any] = {
            "cycle_best": best_on,
            "tuned_regret_pct": regret(best),
            "tuned_feasible_on": best["feasible_on"],
        }
        if home_best is not None:
            doc[f"{home}_only"] = {
                "weights": list(home_best["weights"].as_tuple()),
                "kpi": {c: value(home_best, c) for c in cycles},
                "regret_pct": regret(home_best),
                "feasible_on": home_best["feasible_on"],
            }
        return doc


class _Search:
    """One tuning's search state: the candidates evaluated, the pools of runs admissibility is judged in, the
    Optuna study (ask/tell), and the executor that runs and stores each batch."""

    def __init__(self, tuner: Tuner, table: pd.DataFrame, optuna: Any, key: str, base: Any, space: SearchSpace) -> None:
        self.tuner, self.optuna, self.base, self.space = tuner, optuna, base, space
        self.group, self.home = parse_group_key(key)
        robustness = tuner.results.meta().get("robustness")
        self.samples = (
            SampledRuns(parse_robustness(robustness), tuner.sample_aggregate or "mean") if robustness else None
        )
        self.table = table if self.samples is None else aggregated_table(table, self.samples.how)
        table = self.table
        self.cycles = tuner.cycles or [self.home]
        self.runs_per_candidate = len(self.cycles) * (self.samples.plan.samples if self.samples else 1)
        self.rule = tuner._rule()
        self.executor = RunExecutor(tuner.results, jobs=tuner.jobs)
        self.evaluated: dict[tuple, dict[str, Any]] = {}  # candidate key -> its evaluation
        self.new_runs = 0
        g = self.group
        self.pools = {c: [r for _, r in table[(table.group == g) & (table.cycle == c)].iterrows()] for c in self.cycles}
        with warnings.catch_warnings():  # Optuna 5 deprecates constraints_func (3.x has only it)
            warnings.simplefilter("ignore", FutureWarning)
            sampler = optuna.samplers.TPESampler(
                seed=tuner.seed, constraints_func=lambda t: t.user_attrs["violation"], n_startup_trials=5
            )
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(direction="minimize", sampler=sampler)
        self.dists = space.distributions(optuna)

    def specs_for(self, candidate: Any) -> list:
        specs = self.space.specs(candidate, self.group, self.base, self.cycles)
        return specs if self.samples is None else self.samples.specs(specs)

    def _records(self, candidate: Any) -> dict[str, dict[str, Any]]:
        """The candidate's record on each cycle (a robust sweep's: aggregated over its samples)."""
        by_cycle: dict[str, list[dict[str, Any]]] = {}
        for s in self.specs_for(candidate):
            by_cycle.setdefault(s.cycle, []).append(
                self.executor.results.load_record(s.run_id) or {"status": "missing"}
            )
        if self.samples is None:
            return {c: recs[0] for c, recs in by_cycle.items()}
        return {c: self.samples.record(recs) for c, recs in by_cycle.items()}

    def admissible(self, rec: dict[str, Any], cycle: str) -> bool:
        """Admissible against the group's best tracking on that cycle (stored runs and tuned ones)."""
        frame = pd.DataFrame([*[dict(r) for r in self.pools[cycle]], rec])
        return bool(admissible_mask(frame, self.rule)[-1])

    def score(self, recs: dict[str, dict[str, Any]], adm: dict[str, bool]) -> tuple[float, list[float]]:
        t = self.tuner
        vals = [_number(recs[c].get(t.minimise)) if recs[c].get("status") == "ok" else math.nan for c in self.cycles]
        obj = aggregate_kpi(vals, t.aggregate)
        viol = [max(con.violation(_number(recs[c].get(con.kpi))) for c in self.cycles) for con in t.constraints]
        # a run that does not drive its cycle, or whose KPI is missing on any cycle, is never an answer
        viol.append(0.0 if all(adm.values()) and math.isfinite(obj) else 1.0)
        return (obj if math.isfinite(obj) else math.inf), viol

    def record(self, cand: Any, recs: dict[str, dict[str, Any]], trial: Any = None) -> None:
        """Judge one candidate's runs and tell the study (a seed is added to it as a finished trial)."""
        cycles, constraints = self.cycles, self.tuner.constraints
        for c in cycles:
            if recs[c].get("status") == "ok" and c != self.home:
                self.pools[c].append(pd.Series(recs[c]))
        adm = {c: recs[c].get("status") == "ok" and self.admissible(recs[c], c) for c in cycles}
        obj, viol = self.score(recs, adm)
        w = self.space.weights_in_force(cand, recs[cycles[0]], self.base)
        feasible_on = {
            c: adm[c] and all(con.violation(_number(recs[c].get(con.kpi))) <= 0 for con in constraints) for c in cycles
        }
        self.evaluated[self.space.key(cand)] = {
            "weights": w,
            "candidate": cand,
            "records": recs,
            "objective": obj,
            "violation": viol,
            "feasible_on": feasible_on,
        }
        if trial is None:
            self.study.add_trial(
                self.optuna.trial.create_trial(
                    params=self.space.trial_params(w),
                    distributions=self.dists,
                    value=obj,
                    user_attrs={"violation": viol},
                    system_attrs={"constraints": viol},
                )
            )
        else:
            trial.set_user_attr("violation", viol)
            self.study.tell(trial, obj)

    def seed(self) -> None:
        """The group's own runs (on its cycle); with other cycles, the best few are evaluated there too."""
        t, table = self.tuner, self.table
        rows = table[(table.group == self.group) & (table.cycle == self.home) & (table.status == "ok")]
        seeds = self.space.seeds(rows).sort_values(t.minimise)
        if len(self.cycles) > 1 or self.home not in self.cycles:
            seeds = seeds.head(3)
        seed_weights = [Weights(r.alpha1_nominal, r.alpha2_nominal, r.alpha3_nominal) for _, r in seeds.iterrows()]
        extra = [
            s for w in seed_weights for s in self.specs_for(w) if self.executor.results.load_record(s.run_id) is None
        ]
        self.new_runs += len(extra)
        self.executor.execute(extra)
        for w in seed_weights:
            self.record(w, self._records(w))

    def explore(self) -> str:
        """Ask the sampler for batches until the budget is spent; returns why it stopped."""
        t, n_cycles = self.tuner, self.runs_per_candidate
        batch = max(1, self.executor.workers // n_cycles)
        proposed = 0  # runs proposed by the sampler, stored ones included (a resumed search proposes them again)
        while proposed + n_cycles <= t.budget:
            trials, specs = self._ask(batch, proposed)
            if not trials:
                return "the sampler proposed only weights already evaluated"
            proposed += len(specs)
            self.new_runs += sum(1 for s in specs if self.executor.results.load_record(s.run_id) is None)
            self.executor.execute(specs)
            for trial, cand in trials:
                self.record(cand, self._records(cand), trial)
            if t.progress is not None:
                feasible = [e["objective"] for e in self.evaluated.values() if max(e["violation"], default=0) <= 0]
                t.progress(self.new_runs, t.budget, min(feasible, default=math.nan))
        return f"budget of {t.budget} runs"

    def _ask(self, batch: int, proposed: int) -> tuple[list, list]:
        """Up to ``batch`` new candidates within the budget (one already evaluated is pruned, not run again)."""
        trials, specs = [], []
        n_cycles = self.runs_per_candidate
        while len(trials) < batch and proposed + n_cycles * (len(trials) + 1) <= self.tuner.budget:
            trial = self.study.ask(self.dists)
            cand = self.space.candidate(trial.params)
            if self.space.key(cand) in self.evaluated:
                self.study.tell(trial, state=self.optuna.trial.TrialState.PRUNED)
                continue
            trials.append((trial, cand))
            specs += self.specs_for(cand)
        return trials, specs


def tune(results_dir: str | Path, **kwargs: Any) -> dict[str, Any]:
    """``Tuner(results_dir, **kwargs).run()``."""
    return Tuner(results_dir, **kwargs).run()
