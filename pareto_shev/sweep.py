"""The sweep engine: one closed loop per (group, cycle, weight triple), in parallel, resumable.

Layout of a results directory::

    results.csv          one row per run (objectives, KPIs, weights, status, front membership)
    sweep.json           the definition as run, normalisation scales, timings, versions
    runs/<run_id>.json   one record per finished run (written the moment it finishes)
    runs/<run_id>.trajectory.csv.gz   its trajectory (compact)

A run's id is a hash of its scenario as run (including cycle and weights) and the package
version, so re-running the same command runs only what is missing, and a killed sweep loses
only the runs in flight. Workers get small picklable specs, build (and cache) the controller
themselves, and return the record and the compressed trajectory; only the parent process
writes files, so a Dask cluster needs no shared file system.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev import __version__
from pareto_shev.errors import ConfigError
from pareto_shev.params import Scenario
from pareto_shev.pareto import hypervolume, is_nondominated, knee_index, nondominated_ranks, normalise
from pareto_shev.run_io import write_json
from pareto_shev.sweep_definition import SweepDefinition, corner_weights
from pareto_shev.weights import Weights

BACKENDS = ("loky", "dask")
COMPACT_COLUMNS = (
    "time_s", "ref_position_m", "ref_speed_mps", "position_m", "speed_mps", "accel_mps2",
    "power_request_kw", "engine_power_kw", "battery_power_kw", "brake_power_kw",
    "battery_current_a", "soc", "fuel_rate_gps", "alpha1", "alpha2", "alpha3", "solve_time_s",
    "solver_status", "fallback",
)  # fmt: skip
RESULT_COLUMNS = (
    "run_id", "group", "cycle", "source", "alpha1_nominal", "alpha2_nominal", "alpha3_nominal",
    "alpha1", "alpha2", "alpha3", "J_m", "J_m_tracking", "J_m_effort", "J_f", "J_b", "J1", "J2",
    "fuel_g", "fuel_corrected_g", "soc_initial", "soc_final", "max_abs_current_a",
    "rms_speed_error_mps", "max_abs_position_error_m", "final_position_error_m",
    "steps_at_current_limit", "fallbacks", "accel_cut_steps", "friction_steps", "status", "message",
    "wall_time_s",
)  # fmt: skip
OBJECTIVE_KEYS = ("J_m", "J_f", "J_b")
HV_REFERENCE = 1.1
"""Hypervolumes are of the (J1, J2) front normalised by the group's min and max, reference (1.1, 1.1)."""


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of a sweep (small and picklable)."""

    run_id: str
    group: int
    cycle: str
    nominal: Weights
    source: str
    scenario: Scenario  # with the effective weights

    @property
    def weights(self) -> Weights:
        return self.scenario.weights


def run_id_for(scenario: Scenario) -> str:
    """Hash of the scenario as run (cycle and weights included) and the package version."""
    text = json.dumps({"scenario": scenario.to_dict(), "version": __version__}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- the worker ---------------------------------------------------------------------------------
_CONTROLLERS: dict[str, Any] = {}


def cached_controller(scenario: Scenario):
    """A controller for ``scenario`` from this process's cache (built and compiled once per structure)."""
    from pareto_shev.controller import MompcController

    key = json.dumps({k: v for k, v in scenario.to_dict().items() if k not in ("weights", "cycle")}, sort_keys=True)
    if key not in _CONTROLLERS:
        if len(_CONTROLLERS) >= 8:
            _CONTROLLERS.pop(next(iter(_CONTROLLERS)))
        _CONTROLLERS[key] = MompcController(scenario)
    ctrl = _CONTROLLERS[key]
    ctrl.set_weights(scenario.weights)
    return ctrl


def execute_run(spec: RunSpec) -> tuple[dict[str, Any], bytes | None]:
    """Run one spec; never raises: a failure is returned as a record with status 'failed'."""
    from pareto_shev.closed_loop import simulate

    started = time.perf_counter()
    base = {
        "run_id": spec.run_id,
        "group": spec.group,
        "cycle": spec.cycle,
        "source": spec.source,
        "alpha1_nominal": spec.nominal.alpha1,
        "alpha2_nominal": spec.nominal.alpha2,
        "alpha3_nominal": spec.nominal.alpha3,
        "alpha1": spec.weights.alpha1,
        "alpha2": spec.weights.alpha2,
        "alpha3": spec.weights.alpha3,
        "soc_initial": spec.scenario.soc_initial,
    }
    try:
        result = simulate(spec.scenario, controller=cached_controller(spec.scenario))
    except Exception as exc:  # noqa: BLE001 - any failure of one run is recorded, the sweep goes on
        record = {**base, "status": "failed", "message": f"{type(exc).__name__}: {exc}".splitlines()[0]}
        record["wall_time_s"] = time.perf_counter() - started
        return record, None
    s = result.summary
    record = {**base, **{k: s[k] for k in RESULT_COLUMNS if k in s and k not in base}}
    record["status"] = s["status"]
    record["message"] = s["message"]
    if s["fallbacks"]:
        record["message"] = (record["message"] + "; " if record["message"] else "") + f"{s['fallbacks']} fallback steps"
    record["wall_time_s"] = time.perf_counter() - started
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0) as gz:
        gz.write(result.trajectory[list(COMPACT_COLUMNS)].to_csv(index=False, float_format="%.7g").encode())
    return record, buf.getvalue()


# --- the parent -----------------------------------------------------------------------------------
ProgressFn = Callable[[int, int, float], None]


@dataclass
class SweepResult:
    """The results table and where it is."""

    table: pd.DataFrame
    out_dir: Path
    meta: dict[str, Any] = field(default_factory=dict)


class SweepRunner:
    """Runs a :class:`SweepDefinition` into ``out_dir``.

    Parameters
    ----------
    sweep : the definition.
    out_dir : results directory (created).
    jobs : parallel workers (joblib; -1 = all cores).
    backend : "loky" (local processes) or "dask" (``scheduler`` address, or a local cluster).
    progress : called as ``progress(done, total, eta_s)``.
    retry_failed : run again the runs recorded as failed.
    """

    def __init__(
        self,
        sweep: SweepDefinition,
        out_dir: Path,
        *,
        jobs: int = -1,
        backend: str = "loky",
        scheduler: str | None = None,
        progress: ProgressFn | None = None,
        retry_failed: bool = False,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend: must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if backend == "loky" and scheduler:
            raise ConfigError("scheduler: only used with --backend dask")
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
            raise ConfigError(f"jobs: must be a positive integer or -1 (all cores), got {jobs!r}")
        self.sweep = sweep
        self.out_dir = Path(out_dir)
        self.runs_dir = self.out_dir / "runs"
        self.jobs = jobs
        self.backend = backend
        self.scheduler = scheduler
        self.progress = progress
        self.retry_failed = retry_failed
        self.records: dict[str, dict[str, Any]] = {}
        self.scales: dict[str, dict[str, float]] = {}
        self._ran = 0

    # files
    def _record_path(self, run_id: str) -> Path:
        return self.runs_dir / f"{run_id}.json"

    def _load_done(self, run_id: str) -> dict[str, Any] | None:
        p = self._record_path(run_id)
        if not p.exists():
            return None
        try:
            rec = json.loads(p.read_text())
        except json.JSONDecodeError:
            return None  # a torn file from a crash: run again
        if rec.get("status") == "failed" and self.retry_failed:
            return None
        return rec

    def _store(self, record: dict[str, Any], trajectory: bytes | None) -> None:
        if trajectory is not None:
            tp = self.runs_dir / f"{record['run_id']}.trajectory.csv.gz"
            tmp = tp.with_suffix(".tmp")
            tmp.write_bytes(trajectory)
            tmp.replace(tp)
        write_json(self._record_path(record["run_id"]), record)
        self.records[record["run_id"]] = record

    # execution
    def _execute(self, specs: list[RunSpec]) -> None:
        todo: list[RunSpec] = []
        queued: set[str] = set()
        for spec in specs:
            done = self._load_done(spec.run_id)
            if done is not None:
                self.records[spec.run_id] = done
            elif spec.run_id not in queued:
                queued.add(spec.run_id)
                todo.append(spec)
        if not todo:
            return
        started = time.perf_counter()
        total = len(todo)
        for i, (record, traj) in enumerate(self._map(todo), start=1):
            self._store(record, traj)
            self._ran += 1
            if self.progress is not None:
                elapsed = time.perf_counter() - started
                self.progress(i, total, elapsed / i * (total - i))

    def _map(self, specs: list[RunSpec]) -> Iterable[tuple[dict[str, Any], bytes | None]]:
        if self.backend == "loky" and self.jobs == 1:
            return (execute_run(s) for s in specs)
        from joblib import Parallel, delayed, parallel_config

        if self.backend == "dask":
            return self._map_dask(specs)
        with parallel_config(backend="loky", n_jobs=self.jobs):
            return Parallel(return_as="generator_unordered")(delayed(execute_run)(s) for s in specs)

    def _map_dask(self, specs: list[RunSpec]):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ConfigError("backend dask needs the extra: pip install 'pareto-shev[dask]'") from None
        from joblib import Parallel, delayed, parallel_config

        client = Client(self.scheduler) if self.scheduler else Client(processes=True, n_workers=max(self.jobs, 1))
        try:
            with parallel_config(backend="dask", n_jobs=-1):
                yield from Parallel(return_as="generator_unordered")(delayed(execute_run)(s) for s in specs)
        finally:
            client.close()

    # sweep logic
    def _spec(self, group: int, scenario: Scenario, nominal: Weights, source: str) -> RunSpec:
        effective = self._effective(group, scenario.cycle, nominal)
        sc = scenario.replace(weights=effective)
        return RunSpec(run_id_for(sc), group, scenario.cycle, nominal, source, sc)

    def _scale_key(self, group: int, cycle: str) -> str:
        return f"{group}:{cycle}"

    def _effective(self, group: int, cycle: str, nominal: Weights) -> Weights:
        scale = self.scales.get(self._scale_key(group, cycle))
        if scale is None:
            return nominal
        return Weights(*(a / scale[k] for a, k in zip(nominal.as_tuple(), OBJECTIVE_KEYS)))

    def _bases(self) -> list[tuple[int, Scenario]]:
        return [
            (g, self.sweep.scenario_for(values, cycle))
            for g, values in enumerate(self.sweep.groups())
            for cycle in self.sweep.cycles
        ]

    def _normalise_by_corners(self, bases: list[tuple[int, Scenario]]) -> None:
        corners = self._corner_specs(bases)
        self._execute(corners)
        for g, sc in bases:
            recs = [self.records[s.run_id] for s in corners if s.group == g and s.cycle == sc.cycle]
            scale = {}
            for k in OBJECTIVE_KEYS:
                vals = [r.get(k) for r in recs if r.get("status") == "ok"]
                if len(vals) < 3:
                    raise ConfigError(
                        f"normalisation: the corner runs of group {g} on {sc.cycle} failed; use normalisation = 'none'"
                    )
                span = max(vals) - min(vals)
                scale[k] = span if span > 0 else 1.0
            self.scales[self._scale_key(g, sc.cycle)] = scale

    def run(self, refine: int = 0) -> SweepResult:
        """Run everything missing, then ``refine`` more triples where the fronts have gaps."""
        if isinstance(refine, bool) or not isinstance(refine, int) or refine < 0:
            raise ConfigError(f"refine: must be an integer >= 0, got {refine!r}")
        started = time.perf_counter()
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        bases = self._bases()
        if self.sweep.normalisation == "corners":
            self._normalise_by_corners(bases)
        specs = [self._spec(g, sc, w, "grid") for g, sc in bases for w in self.sweep.weights]
        self._execute(specs)
        all_specs = list(specs) + [s for s in self._corner_specs(bases)]
        budget = refine
        batch = max(1, self._workers())
        while budget > 0:
            new = self._refinement_candidates(bases, all_specs, min(batch, budget))
            if not new:
                break
            self._execute(new)
            all_specs += new
            budget -= len(new)
        table = self._table(all_specs)
        meta = self._meta(table, time.perf_counter() - started, refine)
        tmp = self.out_dir / "results.csv.tmp"
        table.to_csv(tmp, index=False, float_format="%.10g")
        tmp.replace(self.out_dir / "results.csv")
        write_json(self.out_dir / "sweep.json", meta)
        return SweepResult(table, self.out_dir, meta)

    def _workers(self) -> int:
        import os

        return (os.cpu_count() or 1) if self.jobs == -1 else self.jobs

    def _corner_specs(self, bases: list[tuple[int, Scenario]]) -> list[RunSpec]:
        """The single-objective corner runs of every group (normalisation = "corners" only)."""
        if self.sweep.normalisation != "corners":
            return []
        return [self._spec(g, sc, w, "corner") for g, sc in bases for w in corner_weights()]

    def _refinement_candidates(self, bases, specs: list[RunSpec], count: int) -> list[RunSpec]:
        """Midpoints (in weight space) of the neighbours with the largest gaps on each normalised front."""
        seen = {(s.group, s.cycle, tuple(round(a, 9) for a in s.nominal.as_tuple())) for s in specs}
        candidates: list[tuple[float, RunSpec]] = []
        for g, sc in bases:
            mine = [s for s in specs if s.group == g and s.cycle == sc.cycle]
            rows = [(s, self.records.get(s.run_id, {})) for s in mine]
            rows = [(s, r) for s, r in rows if r.get("status") == "ok"]
            if len(rows) < 2:
                continue
            pts = np.array([[r["J1"], r["J2"]] for _, r in rows])
            front = np.flatnonzero(is_nondominated(pts))
            if len(front) < 2:
                continue
            order = front[np.argsort(pts[front, 0])]
            zs = normalise(pts[order])
            gaps = np.linalg.norm(np.diff(zs, axis=0), axis=1)
            for i in np.argsort(-gaps):
                a, b = rows[order[i]][0].nominal, rows[order[i + 1]][0].nominal
                mid = Weights(*((x + y) / 2 for x, y in zip(a.as_tuple(), b.as_tuple())))
                key = (g, sc.cycle, tuple(round(x, 9) for x in mid.as_tuple()))
                if key in seen:
                    continue
                seen.add(key)
                candidates.append((float(gaps[i]), self._spec(g, sc, mid, "refine")))
                break  # one per group per round: the gaps move once it has run
        candidates.sort(key=lambda c: -c[0])
        return [spec for _, spec in candidates[:count]]

    def _table(self, specs: list[RunSpec]) -> pd.DataFrame:
        unique = {s.run_id: s for s in specs}
        groups = self.sweep.groups()
        rows = []
        for spec in unique.values():
            rec = dict(self.records.get(spec.run_id, {"run_id": spec.run_id, "status": "missing"}))
            for dotted, value in groups[spec.group].items():
                rec[dotted] = value
            rows.append(rec)
        table = pd.DataFrame(rows)
        for col in RESULT_COLUMNS:
            if col not in table.columns:
                table[col] = np.nan
        extra = [c for c in table.columns if c not in RESULT_COLUMNS]
        table = table[list(RESULT_COLUMNS) + extra]
        return add_front_columns(table)

    def _meta(self, table: pd.DataFrame, elapsed: float, refine: int) -> dict[str, Any]:
        from pareto_shev.closed_loop import versions

        fronts = {}
        for (group, cycle), sub in table.groupby(["group", "cycle"]):
            fronts[f"{group}:{cycle}"] = front_stats(sub)
        return {
            "name": self.sweep.name,
            "definition": self.sweep.source,
            "groups": self.sweep.groups(),
            "group_scenarios": {f"{g}:{sc.cycle}": sc.to_dict() for g, sc in self._bases()},
            "cycles": list(self.sweep.cycles),
            "normalisation": self.sweep.normalisation,
            "normalisation_scales": self.scales,
            "normalisation_note": (
                "controller weights = nominal a_i / (nadir_i - utopia_i) over the corner runs, renormalised"
                if self.sweep.normalisation == "corners"
                else "none: the controller uses the nominal weights"
            ),
            "runs_total": int(len(table)),
            "runs_ok": int((table.status == "ok").sum()),
            "runs_failed": int((table.status == "failed").sum()),
            "runs_executed_this_call": self._ran,
            "refine_budget": refine,
            "elapsed_s": elapsed,
            "jobs": self.jobs,
            "backend": self.backend,
            "fronts": fronts,
            "versions": versions(),
        }


def add_front_columns(table: pd.DataFrame, objectives: tuple[str, str] = ("J1", "J2")) -> pd.DataFrame:
    """Add ``is_nondominated`` and ``front_rank`` per (group, cycle) over the ok runs."""
    out = table.copy()
    out["is_nondominated"] = False
    out["front_rank"] = -1
    for _, idx in out.groupby(["group", "cycle"]).groups.items():
        sub = out.loc[idx]
        pts = np.array(sub[list(objectives)], dtype=float)
        pts[(sub.status != "ok").to_numpy()] = np.nan
        out.loc[idx, "is_nondominated"] = is_nondominated(pts)
        out.loc[idx, "front_rank"] = nondominated_ranks(pts)
    out["is_nondominated"] = out["is_nondominated"].astype(bool)
    out["front_rank"] = out["front_rank"].astype(int)
    return out


def front_stats(sub: pd.DataFrame, objectives: tuple[str, str] = ("J1", "J2")) -> dict[str, Any]:
    """Front size, knee, and normalised hypervolume of one group's runs."""
    ok = sub[sub.status == "ok"]
    if ok.empty:
        return {"front_size": 0, "runs_failed": int((sub.status != "ok").sum())}
    pts = ok[list(objectives)].to_numpy(dtype=float)
    z = normalise(pts)
    knee = ok.iloc[knee_index(pts)]
    return {
        "front_size": int(is_nondominated(pts).sum()),
        "hypervolume_normalised": hypervolume(z, np.array([HV_REFERENCE, HV_REFERENCE])),
        "knee_run_id": str(knee.run_id),
        "knee_weights": [float(knee.alpha1_nominal), float(knee.alpha2_nominal), float(knee.alpha3_nominal)],
        "knee_J1": float(knee[objectives[0]]),
        "knee_J2": float(knee[objectives[1]]),
        "runs_failed": int((sub.status != "ok").sum()),
        "objective_min": [float(v) for v in pts.min(axis=0)],
        "objective_max": [float(v) for v in pts.max(axis=0)],
    }


def load_results(results_dir: str | Path) -> pd.DataFrame:
    """Read ``results.csv`` from a sweep's results directory."""
    p = Path(results_dir) / "results.csv"
    if not p.is_file():
        raise ConfigError(f"results: no results.csv in {str(results_dir)!r} (run `pareto-shev sweep` first)")
    return pd.read_csv(p, dtype={"run_id": str, "message": str}, keep_default_na=True)


def pareto_front(table: pd.DataFrame, objectives: tuple[str, ...] = ("J1", "J2")) -> pd.DataFrame:
    """The non-dominated ok runs of each (group, cycle) for the chosen objective columns."""
    for col in objectives:
        if col not in table.columns:
            raise ConfigError(f"objectives: unknown column {col!r} (columns: {', '.join(map(str, table.columns))})")
        if not pd.api.types.is_numeric_dtype(table[col]):
            raise ConfigError(f"objectives: column {col!r} is not numeric")
    parts = []
    for _, sub in table.groupby(["group", "cycle"]):
        pts = np.array(sub[list(objectives)], dtype=float)
        pts[(sub.status != "ok").to_numpy()] = np.nan
        parts.append(sub[is_nondominated(pts)].sort_values(list(objectives)))
    if not parts:
        return table.iloc[0:0]
    return pd.concat(parts, ignore_index=True)


def read_trajectory(results_dir: str | Path, run_id: str) -> pd.DataFrame:
    """The compact trajectory of one run of a sweep."""
    p = Path(results_dir) / "runs" / f"{run_id}.trajectory.csv.gz"
    if not p.is_file():
        raise ConfigError(f"run_id: no trajectory for {run_id!r} in {str(results_dir)!r}")
    return pd.read_csv(p, dtype={"solver_status": str})
