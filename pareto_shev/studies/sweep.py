"""The sweep: one closed loop per (group, cycle, weight triple), in parallel, resumable.

The runs go through :class:`~pareto_shev.studies.runner.RunExecutor` into a
:class:`~pareto_shev.studies.results_dir.ResultsDir`; this module decides which runs a sweep
holds (the definition's weights, the corner runs of the normalisation, the refinement) and writes
the results table and ``sweep.json``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import admissible_mask
from pareto_shev.analysis.fronts import add_front_columns, front_objectives, front_stats
from pareto_shev.analysis.sample_aggregates import add_sample_aggregates, aggregated_table
from pareto_shev.cache import code_fingerprint
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.energy_value import cycle_energy, with_energy_price
from pareto_shev.simulation.inputs import plant_cycle
from pareto_shev.simulation.provenance import versions
from pareto_shev.studies.executor import RunExecutor
from pareto_shev.studies.refinement import group_fronts, hypervolume_gain, midpoint_candidates, propose
from pareto_shev.studies.results_dir import ResultsDir, group_key, results_table
from pareto_shev.studies.robustness import NOMINAL_SAMPLE
from pareto_shev.studies.runner import RunSpec, make_spec
from pareto_shev.studies.stop_rules import GroupProgress, StopIfAny
from pareto_shev.studies.sweep_definition import SweepDefinition, corner_weights
from pareto_shev.studies.sweep_progress import SweepProgress, SweepProgressFn


@dataclass
class SweepResult:
    """The results table and where it is."""

    table: pd.DataFrame
    out_dir: Path
    meta: dict[str, Any] = field(default_factory=dict)


class _AdaptiveState:
    """An adaptive sweep's bookkeeping between rounds: runs per group, the fronts' points of the last round, the
    gain, which groups only extended their front's end, the stale rounds, and the groups still active."""

    def __init__(self, bases: list[tuple[int, Scenario]], specs: list[RunSpec], stop: StopIfAny) -> None:
        self.bases = bases
        self.keys = [(g, sc.cycle) for g, sc in bases]
        self.count = {k: sum(1 for s in specs if (s.group, s.cycle) == k) for k in self.keys}
        self.last_points: dict[tuple[int, str], dict[tuple[str, str], np.ndarray]] = {}
        self.gain: dict[tuple[int, str], float | None] = {}
        self.extending: set[tuple[int, str]] = set()  # groups whose last round only extended the front's end
        self.stale = dict.fromkeys(self.keys, 0)
        self.active = set(self.keys)
        self.stop = stop

    def update(self, k: tuple[int, str], fronts: list, min_hv_gain: float) -> str | None:
        """Take group ``k``'s fronts of this round; why it stops now (None: it goes on)."""
        gap = max(float(f["gaps"].max()) for f in fronts)
        now = {f["plane"]: f["points"] for f in fronts}
        before = self.last_points.get(k, {})
        gains = [hypervolume_gain(before[p], pts) for p, pts in now.items() if p in before]
        self.gain[k] = max(gains) if gains else None
        if k in self.extending:
            pass  # the last round only extended the end: a dominated extension says nothing of the gaps
        elif gains and max(gains) < min_hv_gain:
            self.stale[k] += 1
        else:
            self.stale[k] = 0
        self.last_points[k] = now
        return self.stop.reason(GroupProgress(self.count[k], gap, self.stale[k]))

    def round_record(self, round_no: int, stats: dict) -> dict[str, Any]:
        """What ``sweep.json`` records of a round."""
        keys = self.keys
        return {
            "round": round_no,
            "runs": {group_key(*k): self.count[k] for k in keys},
            "hypervolume": {group_key(*k): (f[0]["hypervolume"] if f else None) for k, f in stats.items()},
            "largest_gap": {
                group_key(*k): (max(float(x["gaps"].max()) for x in f) if f else None) for k, f in stats.items()
            },
            "hypervolume_gain": {group_key(*k): self.gain.get(k) for k in keys},
        }


class SweepRunner:
    """Runs a :class:`SweepDefinition` into ``out_dir``.

    Parameters
    ----------
    sweep : the definition.
    out_dir : results directory (created).
    jobs : parallel workers (joblib; -1 = all cores).
    backend : "loky" (local processes) or "dask" (``scheduler`` address, or a local cluster).
    progress : called as ``progress(done, total, eta_s, stage)``: runs finished or reused of every run the sweep
        may make (its whole budget), and the stage ("grid", "round 2", ...; ``studies.sweep_progress``).
    retry_failed : run again the runs recorded as failed.
    energy_kpi : compute the DP-based energy KPI of every run (False: NaN, for fast exploration studies).
    waiting : called with a message when another process is writing into ``out_dir`` (this one waits for it).
    """

    def __init__(
        self,
        sweep: SweepDefinition,
        out_dir: Path,
        *,
        jobs: int = -1,
        backend: str = "loky",
        scheduler: str | None = None,
        progress: SweepProgressFn | None = None,
        retry_failed: bool = False,
        energy_kpi: bool = True,
        waiting: Callable[[str], None] | None = None,
    ) -> None:
        self.sweep = sweep
        self.waiting = waiting
        self.energy_kpi = energy_kpi
        self.out_dir = Path(out_dir)
        self.results = ResultsDir(self.out_dir)
        self.executor = RunExecutor(
            self.results,
            jobs=jobs,
            backend=backend,
            scheduler=scheduler,
            progress=None,
            retry_failed=retry_failed,
        )
        self.jobs = jobs
        self.backend = backend
        self.scales: dict[str, dict[str, float]] = {}
        self._bases_cache: list[tuple[int, Scenario]] | None = None
        self.rounds: list[dict[str, Any]] = []
        self.stop_reason: dict[str, str] = {}
        self.progress = progress

    @property
    def records(self) -> dict[str, dict[str, Any]]:
        return self.executor.records

    def _spec(self, group: int, scenario: Scenario, nominal: Weights, source: str) -> RunSpec:
        effective = self._effective(group, scenario.cycle, nominal)
        return make_spec(group, scenario.replace(weights=effective), nominal, source, energy_kpi=self.energy_kpi)

    def _grid_specs(self, bases: list[tuple[int, Scenario]]) -> list[RunSpec]:
        """The runs of the given weights: one per (group, triple), or, in a robust sweep, one on the nominal plant
        and one per sample (``studies.robustness``: the samples drawn once, shared by every triple)."""
        plan = self.sweep.robustness
        if plan is None:
            return [self._spec(g, sc, w, "grid") for g, sc in bases for w in self.sweep.weights]
        specs = []
        for g, sc in bases:
            samples = [(NOMINAL_SAMPLE, sc), *enumerate(plan.scenarios(sc))]
            for w in self.sweep.weights:
                for i, sample in samples:
                    specs.append(
                        make_spec(g, sample.replace(weights=w), w, "grid", energy_kpi=self.energy_kpi, sample=i)
                    )
        return specs

    def _effective(self, group: int, cycle: str, nominal: Weights) -> Weights:
        scale = self.scales.get(group_key(group, cycle))
        if scale is None:
            return nominal
        return Weights(*(a / span for a, span in zip(nominal.as_tuple(), scale.values())))  # in weight order

    def _bases(self) -> list[tuple[int, Scenario]]:
        """Every (group, base scenario); the energy set's price of charge is calibrated here, once per group."""
        if self._bases_cache is None:
            self._bases_cache = [
                (g, with_energy_price(self.sweep.scenario_for(values, cycle)))
                for g, values in enumerate(self.sweep.groups())
                for cycle in self.sweep.cycles
            ]
        return self._bases_cache

    def _normalise_by_corners(self, bases: list[tuple[int, Scenario]]) -> None:
        corners = self._corner_specs(bases)
        self.executor.execute(corners)
        for g, sc in bases:
            recs = [self.records[s.run_id] for s in corners if s.group == g and s.cycle == sc.cycle]
            keep = admissible_mask(pd.DataFrame(recs), self.sweep.admissible)
            recs = [r for r, k in zip(recs, keep) if k]  # an inadmissible corner never sets a scale
            scale = {}  # the span of the KPI each weight scales, in weight order
            for k in objective_set(sc.controller.objectives).weight_kpis:
                vals = [r.get(k) for r in recs]
                if len(vals) < 2:
                    raise ConfigError(
                        f"normalisation: fewer than 2 corner runs of group {g} on {sc.cycle} are admissible (they "
                        "do not drive the cycle); use normalisation = 'none'"
                    )
                span = max(vals) - min(vals)
                scale[k] = span if span > 0 else 1.0
            self.scales[group_key(g, sc.cycle)] = scale

    def run(self, refine: int = 0) -> SweepResult:
        """Run everything missing, then ``refine`` more triples where the fronts have gaps."""
        if isinstance(refine, bool) or not isinstance(refine, int) or refine < 0:
            raise ConfigError(f"refine: must be an integer >= 0, got {refine!r}")
        if refine and self.sweep.robustness is not None:
            raise ConfigError(f"refine: a robust sweep runs its given weights only, got refine {refine!r}")
        self.results.check_writable()  # before any closed loop runs
        with self.results.lock(self.waiting):
            return self._run(refine)

    def _run(self, refine: int) -> SweepResult:
        started = time.perf_counter()
        bases = self._bases()
        tracker = SweepProgress(self.progress, self._planned_runs(bases, refine), lambda: len(self.records))
        self.executor.progress = tracker.batch
        self._tracker = tracker
        if self.sweep.normalisation == "corners":
            tracker.enter("corners")
            self._normalise_by_corners(bases)
        specs = self._grid_specs(bases)
        tracker.enter("grid")
        self.executor.execute(specs)
        all_specs = list(specs) + self._corner_specs(bases)
        if self.sweep.adaptive is not None:
            all_specs = self._adapt(bases, all_specs)
        budget = refine
        batch = max(1, self.executor.workers)
        while budget > 0:
            new = midpoint_candidates(
                bases,
                all_specs,
                self.records,
                min(batch, budget),
                lambda g, sc, w: self._spec(g, sc, w, "refine"),
                self.sweep.admissible,
            )
            if not new:
                break
            tracker.enter("refine")
            self.executor.execute(new)
            all_specs += new
            budget -= len(new)
        tracker.finish()
        table = self._table(all_specs)
        meta = self._meta(table, time.perf_counter() - started, refine)
        self.results.write_results(table)
        self.results.write_meta(meta)
        return SweepResult(table, self.out_dir, meta)

    def _adapt(self, bases: list[tuple[int, Scenario]], specs: list[RunSpec]) -> list[RunSpec]:
        """Rounds of new weights where the admissible fronts have their largest gaps (``AdaptivePlan``)."""
        plan = self.sweep.adaptive
        assert plan is not None
        state = _AdaptiveState(bases, specs, plan.stop_rule())
        self.stop_reason: dict[str, str] = {}
        self.rounds: list[dict[str, Any]] = []
        round_no = 0
        while state.active:
            stats = self._judge_round(state, specs)
            self.rounds.append(state.round_record(round_no, stats))
            if not state.active:
                break
            new = self._propose_round(state, specs, stats)
            if not new:
                for k in list(state.active):
                    self.stop_reason[group_key(*k)] = "no new weights between front neighbours"
                break
            round_no += 1
            self._tracker.enter(f"round {round_no}")
            self.executor.execute(new)
            specs = specs + new
        return specs

    def _judge_round(self, state: _AdaptiveState, specs: list[RunSpec]) -> dict:
        """Each group's fronts after a round; a group that the plan's stop rules end leaves ``state.active``."""
        plan = self.sweep.adaptive
        assert plan is not None
        stats = {}
        for g, sc in state.bases:
            k = (g, sc.cycle)
            rows = [(s, self.records.get(s.run_id, {})) for s in specs if (s.group, s.cycle) == k]
            fronts = group_fronts(rows, self.sweep.admissible, plan.refine_on)
            stats[k] = fronts
            if k not in state.active:
                continue
            if not fronts:
                state.active.discard(k)
                self.stop_reason[group_key(*k)] = "fewer than 2 admissible non-dominated runs"
                continue
            reason = state.update(k, fronts, plan.min_hv_gain)
            if reason is not None:
                state.active.discard(k)
                self.stop_reason[group_key(*k)] = reason
        return stats

    def _propose_round(self, state: _AdaptiveState, specs: list[RunSpec], stats: dict) -> list[RunSpec]:
        """The next round's new weights, within each group's budget (every worker kept busy)."""
        plan = self.sweep.adaptive
        assert plan is not None
        make = lambda g, sc, w: self._spec(g, sc, w, "adaptive")  # noqa: E731
        per_group = max(1, -(-self.executor.workers // len(state.active)))
        new = []
        kinds: dict[tuple[int, str], set[bool]] = {}
        for priority, spec in propose(
            state.bases,
            specs,
            self.records,
            make,
            rule=plan.rule,
            admissible=self.sweep.admissible,
            per_group=per_group,
            groups=state.active,
            fronts=stats,
            refine_on=plan.refine_on,
            extend=plan.extend,
        ):
            k = (spec.group, spec.cycle)
            if state.count[k] < plan.budget:
                new.append(spec)
                state.count[k] += 1
                kinds.setdefault(k, set()).add(math.isinf(priority))
        state.extending = {k for k, v in kinds.items() if v == {True}}
        return new

    def _planned_runs(self, bases: list[tuple[int, Scenario]], refine: int) -> int:
        """Every run the sweep may make: per group its weights (at least its adaptive budget), corners, refinement."""
        per_group = len(self.sweep.weights) + len(corner_weights() if self.sweep.normalisation == "corners" else ())
        if self.sweep.robustness is not None:
            per_group *= self.sweep.robustness.samples + 1  # each sample and the nominal plant
        if self.sweep.adaptive is not None:
            per_group = max(per_group, self.sweep.adaptive.budget)
        return per_group * len(bases) + refine

    def _corner_specs(self, bases: list[tuple[int, Scenario]]) -> list[RunSpec]:
        """The single-objective corner runs of every group (normalisation = "corners" only)."""
        if self.sweep.normalisation != "corners":
            return []
        return [self._spec(g, sc, w, "corner") for g, sc in bases for w in corner_weights()]

    def _table(self, specs: list[RunSpec]) -> pd.DataFrame:
        unique = list({s.run_id: s for s in specs})
        records = [self.records.get(r, {"run_id": r, "status": "missing"}) for r in unique]
        table = results_table(records, self.sweep.groups(), self.sweep.admissible)
        return table if self.sweep.robustness is None else add_sample_aggregates(table)

    def _fields_changed(self) -> dict[str, Any]:
        """``group_powertrain_fields``: the powertrain file's fields each group changed, the other side of a
        sign-symmetric limit included (nothing when no group changes any)."""
        changed = {group_key(g, sc.cycle): dict(resolve_case(sc).powertrain.fields_changed) for g, sc in self._bases()}
        return {"group_powertrain_fields": changed} if any(changed.values()) else {}

    def _meta(self, table: pd.DataFrame, elapsed: float, refine: int) -> dict[str, Any]:
        fronts = {}
        triples = table
        if self.sweep.robustness is not None:  # the fronts of the triples on their samples' mean
            triples = add_front_columns(aggregated_table(table, "mean"), rule=self.sweep.admissible)
        for (group, cycle), sub in triples.groupby(["group", "cycle"]):
            fronts[group_key(group, cycle)] = front_stats(sub, front_objectives(sub))
        return {
            "name": self.sweep.name,
            "definition": self.sweep.source,
            "groups": self.sweep.groups(),
            "group_scenarios": {group_key(g, sc.cycle): sc.to_dict() for g, sc in self._bases()},
            **self._fields_changed(),
            "cycles": list(self.sweep.cycles),
            "normalisation": self.sweep.normalisation,
            "admissible": self.sweep.admissible.to_dict(),
            "adaptive": (
                {**self.sweep.adaptive.to_dict(), "rounds": self.rounds, "stop_reason": self.stop_reason}
                if self.sweep.adaptive is not None
                else None
            ),
            **({"robustness": self.sweep.robustness.to_dict()} if self.sweep.robustness is not None else {}),
            "normalisation_scales": self.scales,
            "normalisation_note": (
                "controller weights = nominal a_i / (nadir_i - utopia_i) over the corner runs, renormalised"
                if self.sweep.normalisation == "corners"
                else "none: the controller uses the nominal weights"
            ),
            "runs_total": int(len(table)),
            "runs_ok": int((table.status == "ok").sum()),
            "runs_failed": int((table.status == "failed").sum()),
            "runs_executed_this_call": self.executor.ran,
            "runs_reused": self.executor.reused,
            "runs_ignored_other_code": self.executor.ignored_other_code,
            "runs_rerun_damaged": self.executor.rerun_damaged,
            "code": code_fingerprint(),
            "run_ids": [str(r) for r in table.run_id],
            "refine_budget": refine,
            "elapsed_s": elapsed,
            "jobs": self.jobs,
            "backend": self.backend,
            "fronts": fronts,
            "cycle_energy": {  # the DP reference of the plant's truth (the controller's model unless [plant] differs)
                group_key(g, sc.cycle): cycle_energy(resolve_case(sc).truth, plant_cycle(sc)).to_dict()
                for g, sc in self._bases()
            },
            "cycle_energy_note": (
                "DP on the cycle made drivable, charge-sustaining: the fuel for the cycle itself; a run's "
                "dp_fuel_charge_sustaining_g minus it is the fuel for its driving style, its fuel_equivalent_g "
                "minus dp_fuel_charge_sustaining_g the fuel lost by its energy management"
            ),
            "versions": versions(),
        }
