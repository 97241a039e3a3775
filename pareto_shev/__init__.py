"""pareto-shev: Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV."""

from __future__ import annotations

__version__ = "0.1.0"

from pareto_shev.errors import ConfigError, CycleError, ParetoShevError, SolverError  # noqa: E402
from pareto_shev.params import (  # noqa: E402
    Battery,
    ControllerSettings,
    Engine,
    Scenario,
    Vehicle,
)
from pareto_shev.weights import Weights  # noqa: E402

__all__ = [
    "Battery",
    "ConfigError",
    "ControllerSettings",
    "CycleError",
    "Engine",
    "ParetoShevError",
    "Scenario",
    "SolverError",
    "Vehicle",
    "Weights",
    "__version__",
]
