"""Running many closed loops: run ids, the worker, and the parallel, resumable executor.

A run's id is a hash of its scenario as run (cycle and weights included), its weight policy when it
has one, and the package version, so re-running the same study runs only what is missing and a
killed study loses only the runs in flight. Workers get small picklable specs, build (and cache)
the controller themselves, and return the record and the compressed trajectory; only the parent
process writes files (through :class:`~pareto_shev.studies.results_dir.ResultsDir`), so a Dask
cluster needs no shared file system. Sweeps, schedule fits and tuning all run through here.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from pareto_shev._version import __version__
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.closed_loop import simulate
from pareto_shev.simulation.summary import RESULT_KPIS
from pareto_shev.studies.results_dir import ResultsDir

BACKENDS = ("loky", "dask")
COMPACT_COLUMNS = (
    "time_s", "ref_position_m", "ref_speed_mps", "position_m", "speed_mps", "accel_mps2",
    "power_request_kw", "engine_power_kw", "battery_power_kw", "brake_power_kw",
    "battery_current_a", "soc", "fuel_rate_gps", "alpha1", "alpha2", "alpha3", "solve_time_s",
    "solver_status", "fallback",
)  # fmt: skip
"""Trajectory columns stored per run of a study."""

ProgressFn = Callable[[int, int, float], None]
"""Called as ``progress(done, total, eta_s)``."""


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of a study (small and picklable).

    ``policy`` None: the scenario's weights at every step; else a weight schedule.
    """

    run_id: str
    group: int
    cycle: str
    nominal: Weights
    source: str
    scenario: Scenario  # with the effective weights
    policy: LogisticSchedule | None = None
    energy_kpi: bool = True

    @property
    def weights(self) -> Weights:
        return self.scenario.weights


def run_id_for(scenario: Scenario, policy: LogisticSchedule | None = None, energy_kpi: bool = True) -> str:
    """Hash of the scenario as run (cycle and weights included), the policy if any, and the package version
    (and of ``energy_kpi`` when it is off, so that a run without the KPI is never taken for one with it)."""
    doc: dict[str, Any] = {"scenario": scenario.to_dict(), "version": __version__}
    if policy is not None:
        doc["policy"] = policy.to_dict()
    if not energy_kpi:
        doc["energy_kpi"] = False
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_spec(
    group: int,
    scenario: Scenario,
    nominal: Weights,
    source: str,
    policy: LogisticSchedule | None = None,
    energy_kpi: bool = True,
) -> RunSpec:
    """The spec of a run of ``scenario`` (whose weights are the effective ones)."""
    run_id = run_id_for(scenario, policy, energy_kpi)
    return RunSpec(run_id, group, scenario.cycle, nominal, source, scenario, policy, energy_kpi)


# --- the worker ---------------------------------------------------------------------------------
_CONTROLLERS: dict[str, MompcController] = {}


def cached_controller(scenario: Scenario) -> MompcController:
    """A controller for ``scenario`` from this process's cache (built and compiled once per structure)."""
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
    started = time.perf_counter()
    base: dict[str, Any] = {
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
        "objective_set": spec.scenario.controller.objectives,
    }
    if spec.policy is not None:
        base["policy"] = json.dumps(spec.policy.to_dict(), sort_keys=True)
    try:
        result = simulate(
            spec.scenario, policy=spec.policy, controller=cached_controller(spec.scenario), energy_kpi=spec.energy_kpi
        )
    except Exception as exc:  # noqa: BLE001 - any failure of one run is recorded, the study goes on
        record = {**base, "status": "failed", "message": f"{type(exc).__name__}: {exc}".splitlines()[0]}
        record["wall_time_s"] = time.perf_counter() - started
        return record, None
    s = result.summary
    record = {**base, **{k: s[k] for k in RESULT_KPIS if k not in base}}
    if spec.policy is not None:
        for i, k in enumerate(("alpha1", "alpha2", "alpha3"), start=1):
            record[k] = s["weights_mean"][k]  # the mean weights in force
            record[f"alpha{i}_nominal"] = s["weights_mean"][k]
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
def check_jobs(jobs: int) -> int:
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ConfigError(f"jobs: must be a positive integer or -1 (all cores), got {jobs!r}")
    return jobs


def workers(jobs: int) -> int:
    """Parallel workers that ``jobs`` means on this machine."""
    return (os.cpu_count() or 1) if jobs == -1 else jobs


class RunExecutor:
    """Runs specs not yet stored in a results directory, in parallel, and stores each as it finishes.

    Parameters
    ----------
    results : the results directory.
    jobs : parallel workers (joblib; -1 = all cores).
    backend : "loky" (local processes) or "dask" (``scheduler`` address, or a local cluster).
    progress : called as ``progress(done, total, eta_s)`` after each run of a batch.
    retry_failed : run again the runs recorded as failed.
    """

    def __init__(
        self,
        results: ResultsDir,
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
        self.results = results
        self.jobs = check_jobs(jobs)
        self.backend = backend
        self.scheduler = scheduler
        self.progress = progress
        self.retry_failed = retry_failed
        self.records: dict[str, dict[str, Any]] = {}
        self.ran = 0

    @property
    def workers(self) -> int:
        return workers(self.jobs)

    def _done(self, run_id: str) -> dict[str, Any] | None:
        rec = self.results.load_record(run_id)
        if rec is not None and rec.get("status") == "failed" and self.retry_failed:
            return None
        return rec

    def execute(self, specs: Iterable[RunSpec]) -> list[dict[str, Any]]:
        """Run what is missing of ``specs``; returns the records of all of them, in order."""
        specs = list(specs)
        todo: list[RunSpec] = []
        queued: set[str] = set()
        for spec in specs:
            if spec.run_id in self.records or spec.run_id in queued:
                continue
            done = self._done(spec.run_id)
            if done is not None:
                self.records[spec.run_id] = done
            else:
                queued.add(spec.run_id)
                todo.append(spec)
        if todo:
            started = time.perf_counter()
            total = len(todo)
            for i, (record, traj) in enumerate(self._map(todo), start=1):
                self.results.store(record, traj)
                self.records[record["run_id"]] = record
                self.ran += 1
                if self.progress is not None:
                    elapsed = time.perf_counter() - started
                    self.progress(i, total, elapsed / i * (total - i))
        return [self.records[s.run_id] for s in specs]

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
