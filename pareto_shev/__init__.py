"""pareto-shev: Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV.

``import pareto_shev as ps`` gives the public API (``ps.__all__``). Names are imported on first
use, so ``import pareto_shev`` stays light (the CLI and the workers of a sweep start fast).
"""

from __future__ import annotations

import importlib
from typing import Any

from pareto_shev._version import __version__

_API = {
    # configuration
    "Battery": "pareto_shev.config.parameters",
    "ControllerSettings": "pareto_shev.config.parameters",
    "Engine": "pareto_shev.config.parameters",
    "Vehicle": "pareto_shev.config.parameters",
    "Scenario": "pareto_shev.config.scenario",
    "default_scenario": "pareto_shev.config.scenario",
    "load_scenario": "pareto_shev.config.scenario",
    "scenario_from_dict": "pareto_shev.config.scenario",
    "scenario_to_toml": "pareto_shev.config.scenario",
    "Weights": "pareto_shev.config.weights",
    # model
    "Cycle": "pareto_shev.model.cycles",
    "load_cycle": "pareto_shev.model.cycles",
    "load_powertrain": "pareto_shev.model.files.powertrain_file",
    "import_fastsim": "pareto_shev.model.files.fastsim_writer",
    "FastsimImportOptions": "pareto_shev.model.files.fastsim_import",
    # control
    "MompcController": "pareto_shev.control.mompc",
    "ExactNmpcController": "pareto_shev.control.exact.nmpc",
    "LogisticSchedule": "pareto_shev.control.weight_policies",
    "FixedWeights": "pareto_shev.control.weight_policies",
    "ObjectiveSet": "pareto_shev.control.objective_sets",
    "PaperObjectives": "pareto_shev.control.objective_sets",
    "EnergyObjectives": "pareto_shev.control.objective_sets",
    "register_objective_set": "pareto_shev.control.objective_sets",
    "StepBlock": "pareto_shev.model.components.step_blocks",
    "StepValues": "pareto_shev.model.components.step_blocks",
    # simulation
    "simulate": "pareto_shev.simulation.closed_loop",
    "run": "pareto_shev.simulation.evaluation",
    "evaluate": "pareto_shev.simulation.evaluation",
    "RunResult": "pareto_shev.simulation.closed_loop",
    "build_scenario": "pareto_shev.simulation.inputs",
    "prepare_cycle": "pareto_shev.simulation.inputs",
    "write_run": "pareto_shev.simulation.run_files",
    "check_writable": "pareto_shev.simulation.run_files",
    "writing_folder": "pareto_shev.simulation.run_files",
    "run_warnings": "pareto_shev.simulation.summary",
    "with_energy_price": "pareto_shev.simulation.energy_value",
    # analysis
    "pareto_front": "pareto_shev.analysis.fronts",
    "is_nondominated": "pareto_shev.analysis.pareto",
    "hypervolume": "pareto_shev.analysis.pareto",
    "knee_index": "pareto_shev.analysis.pareto",
    # baselines
    "solve_dp": "pareto_shev.baselines.dp",
    "DpSettings": "pareto_shev.control.dp.soc_dp",
    "Thermostat": "pareto_shev.baselines.rules",
    "Ecms": "pareto_shev.baselines.rules",
    # studies
    "load_sweep": "pareto_shev.studies.sweep_definition",
    "sweep_from_dict": "pareto_shev.studies.sweep_definition",
    "resolve_sweep": "pareto_shev.studies.sweep_definition",
    "default_out_dir": "pareto_shev.studies.sweep_definition",
    "default_sweep": "pareto_shev.studies.sweep_definition",
    "SweepRunner": "pareto_shev.studies.sweep",
    "ResultsDir": "pareto_shev.studies.results_dir",
    "load_results": "pareto_shev.studies.results_dir",
    "read_trajectory": "pareto_shev.studies.results_dir",
    "run_baselines": "pareto_shev.studies.baseline_study",
    "life_bounds": "pareto_shev.studies.life_study",
    "life_ageing": "pareto_shev.studies.ageing_study",
    "daily_duty": "pareto_shev.simulation.blast_ageing",
    "blast_ageing": "pareto_shev.simulation.blast_ageing",
    "wear_bound": "pareto_shev.simulation.wear_bound",
    "WearBound": "pareto_shev.simulation.wear_bound",
    "Tuner": "pareto_shev.studies.tune",
    "tune": "pareto_shev.studies.tune",
    "gap_study": "pareto_shev.studies.nlp_check",
    "check_times": "pareto_shev.studies.nlp_check",
    "move_summary": "pareto_shev.studies.nlp_check",
    "gap_summary": "pareto_shev.studies.nlp_check",
    "pattern_study": "pareto_shev.studies.engine_enumeration",
    "pattern_summary": "pareto_shev.studies.engine_enumeration",
    "PatternCheck": "pareto_shev.studies.engine_enumeration",
    "warm_ipopt_times": "pareto_shev.studies.nlp_check",
    # report
    "build_report": "pareto_shev.report.html_report",
    "answer_tables": "pareto_shev.report.html_report",
    "out_of_sample": "pareto_shev.report.robust_view",
    "run_fresh_samples": "pareto_shev.studies.fresh_samples",
    "RobustnessPlan": "pareto_shev.studies.robustness",
    "aggregated_table": "pareto_shev.analysis.sample_aggregates",
    "PlantDeviations": "pareto_shev.config.deviations",
    "MeasurementError": "pareto_shev.config.deviations",
    "write_run_figures": "pareto_shev.report.run_figures",
    # errors
    "ParetoShevError": "pareto_shev.errors",
    "ConfigError": "pareto_shev.errors",
    "CycleError": "pareto_shev.errors",
    "SolverError": "pareto_shev.errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'pareto_shev' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
