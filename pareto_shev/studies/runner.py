"""Running many closed loops: run ids, the worker, and the parallel, resumable executor.

A run's *case* is its scenario as run (cycle and weights included) and its weight policy when it has
one; its id is a hash of the case and of the fingerprint of the package's code
(``pareto_shev.cache.code_fingerprint``), so re-running the same study runs only what is missing, a
killed study loses only the runs in flight, and a run stored by other code is never taken as this
code's (it is counted as ignored). Workers get small picklable specs, build (and cache)
the controller themselves, and return the record and the compressed trajectory; only the parent
process writes files (``studies.executor``), so a Dask cluster needs no shared file system.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from typing import Any

from pareto_shev.cache import MemoryCache, canonical, code_fingerprint
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.model.scenario_powertrain import UNKNOWN_TO_CONTROLLER, Case, content_parts, resolve_case
from pareto_shev.simulation.evaluation import run
from pareto_shev.simulation.measurement import ESTIMATE_COLUMNS
from pareto_shev.simulation.summary import RESULT_KPIS
from pareto_shev.simulation.trajectory_files import to_npz_bytes

COMPACT_COLUMNS = (
    "time_s",
    "ref_position_m",
    "ref_speed_mps",
    "position_m",
    "speed_mps",
    "accel_mps2",
    "power_request_kw",
    "engine_power_kw",
    "battery_power_kw",
    "brake_power_kw",
    "battery_current_a",
    "soc",
    "fuel_rate_gps",
    "alpha1",
    "alpha2",
    "alpha3",
    "solve_time_s",
    "solver_status",
    "fallback",
    "engine_on",
    "start_fuel_g",
)
"""Trajectory columns stored per run of a study (and those a component records, ``GensetResponse.trajectory_columns``:
P_avail of a genset that takes time to answer)."""


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of a study (small and picklable).

    ``policy`` None: the scenario's weights at every step; else a weight schedule.
    """

    run_id: str
    case_id: str
    group: int
    cycle: str
    nominal: Weights
    source: str
    scenario: Scenario  # with the effective weights
    policy: LogisticSchedule | None = None
    energy_kpi: bool = True
    sample: int | None = None
    """The robust sweep's sample the run is on (``studies.robustness``; -1 the nominal plant), None outside one."""

    @property
    def weights(self) -> Weights:
        return self.scenario.weights


def case_id_for(scenario: Scenario, policy: LogisticSchedule | None = None, energy_kpi: bool = True) -> str:
    """Hash of what a run computes whatever the code: the scenario as run (cycle and weights included), the
    policy if any (and ``energy_kpi`` when it is off, so that a run without the KPI is never taken for one
    with it)."""
    doc: dict[str, Any] = {"scenario": canonical(scenario), "powertrain": canonical(resolve_case(scenario).powertrain)}
    if policy is not None:
        doc["policy"] = canonical(policy)
    if not energy_kpi:
        doc["energy_kpi"] = False
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def run_id_of_case(case_id: str) -> str:
    """Hash of a run's case (:func:`case_id_for`) and of this code's fingerprint."""
    return hashlib.sha256(f"{case_id}:{code_fingerprint()}".encode()).hexdigest()[:16]


def run_id_for(scenario: Scenario, policy: LogisticSchedule | None = None, energy_kpi: bool = True) -> str:
    """The id of a run of ``scenario`` by this code."""
    return run_id_of_case(case_id_for(scenario, policy, energy_kpi))


def make_spec(
    group: int,
    scenario: Scenario,
    nominal: Weights,
    source: str,
    policy: LogisticSchedule | None = None,
    energy_kpi: bool = True,
    sample: int | None = None,
) -> RunSpec:
    """The spec of a run of ``scenario`` (whose weights are the effective ones)."""
    case = case_id_for(scenario, policy, energy_kpi)
    run_id = run_id_of_case(case)
    return RunSpec(run_id, case, group, scenario.cycle, nominal, source, scenario, policy, energy_kpi, sample)


# --- the worker ---------------------------------------------------------------------------------
CONTROLLERS: MemoryCache[MompcController] = MemoryCache("controller", size=8)
"""Controllers of this worker process, keyed by every scenario field but the weights and the cycle."""


def cached_controller(subject: Scenario | Case) -> MompcController:
    """A controller for the case (or scenario) from this process's cache (built and compiled once per structure)."""
    case = resolve_case(subject)
    key = CONTROLLERS.key(content_parts(case, exclude=("weights", "cycle", *UNKNOWN_TO_CONTROLLER)))
    ctrl = CONTROLLERS.get_or_build(key, lambda: MompcController(case))
    ctrl.set_weights(case.scenario.weights)
    return ctrl


def execute_run(spec: RunSpec) -> tuple[dict[str, Any], bytes | None]:
    """Run one spec; never raises: a failure is returned as a record with status 'failed'."""
    started = time.perf_counter()
    base: dict[str, Any] = {
        "run_id": spec.run_id,
        "case_id": spec.case_id,
        "code": code_fingerprint(),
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
    if spec.sample is not None:  # a robust sweep's run: its sample and what was drawn for it
        base["sample"] = spec.sample
        for table in UNKNOWN_TO_CONTROLLER:
            for name, value in dataclasses.asdict(getattr(spec.scenario, table)).items():
                base[f"{table}.{name}"] = value
    try:
        case = resolve_case(spec.scenario)  # the run's one resolution of its powertrain
        result = run(case, policy=spec.policy, controller=cached_controller(case), energy_kpi=spec.energy_kpi)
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
    measured = tuple(c for c in ESTIMATE_COLUMNS if c in result.trajectory)
    return record, to_npz_bytes(
        result.trajectory, COMPACT_COLUMNS + case.powertrain.genset_response.trajectory_columns + measured
    )
