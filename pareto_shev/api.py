"""Convenience functions that the CLI uses and that Python users can call directly."""

from __future__ import annotations

from pathlib import Path

from pareto_shev.cycles import load_cycle
from pareto_shev.params import Scenario
from pareto_shev.scenario import load_scenario
from pareto_shev.weights import Weights


def build_scenario(
    scenario_file: str | Path | None = None,
    *,
    cycle: str | None = None,
    weights: str | Weights | None = None,
    duration_s: float | None = None,
) -> Scenario:
    """The paper's scenario, overridden by a TOML file and then by explicit arguments.

    The cycle is loaded once here so that a bad name or file fails before any work starts.
    """
    sc = load_scenario(scenario_file)
    changes: dict = {}
    if cycle is not None:
        changes["cycle"] = cycle
    if weights is not None:
        changes["weights"] = Weights.parse(weights) if isinstance(weights, str) else weights
    if duration_s is not None:
        changes["duration_s"] = float(duration_s)
    sc = sc.replace(**changes) if changes else sc
    load_cycle(sc.cycle)
    return sc
