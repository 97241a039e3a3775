"""What the tuner searches: fixed weights, or a logistic weight schedule (Shen et al. 2018), as two objects.

A :class:`SearchSpace` says what a candidate is and how it is run: its Optuna distributions, the candidate of a
trial's parameters, a key that identifies it, the run specs of it on each cycle, the weights in force that a
run of it recorded, which stored runs seed the search, and the trial parameters of seed weights. ``Tuner`` asks
it and never branches on the policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.studies.runner import RunSpec, make_spec

SCHEDULE_BOUNDS = {
    "steepness": (0.01, 20.0),
    "midpoint": (0.0, 10.0),
    "alpha1_low": (1e-3, 1.0),
    "alpha1_high": (1e-3, 1.0),
    "fuel_share": (0.0, 1.0),
}
SCHEDULE_LOG = ("steepness", "alpha1_low", "alpha1_high")
"""Searched on a log scale: the a1 range as the fixed weights' log10(a1) in [-3, 0], so that the schedule
reaches the small tracking weights the best fixed weights use (0.001 to 0.005 on US06 and WLTC 3b)."""
A1_LOG10_MIN = -3.0


def weights_of(log10_a1: float, fuel_share: float) -> Weights:
    a1 = 10.0**log10_a1
    return Weights(a1, (1 - a1) * fuel_share, (1 - a1) * (1 - fuel_share))


def params_of(w: Weights) -> dict[str, float]:
    rest = w.alpha2 + w.alpha3
    return {
        "log10_a1": min(0.0, max(A1_LOG10_MIN, math.log10(max(w.alpha1, 10**A1_LOG10_MIN)))),
        "fuel_share": w.alpha2 / rest if rest > 0 else 0.5,
    }


class SearchSpace(Protocol):
    """What a tuning searches (see module docstring)."""

    def distributions(self, optuna: Any) -> dict[str, Any]: ...
    def candidate(self, params: dict[str, float]) -> Any: ...
    def key(self, candidate: Any) -> tuple: ...
    def specs(self, candidate: Any, group: int, base: Scenario, cycles: list[str]) -> list[RunSpec]: ...
    def weights_in_force(self, candidate: Any, first: dict[str, Any], base: Scenario) -> Weights: ...
    def seeds(self, rows: pd.DataFrame) -> pd.DataFrame: ...
    def trial_params(self, weights: Weights) -> dict[str, float]: ...


@dataclass(frozen=True)
class FixedWeightsSpace:
    """Fixed weights, searched as log10(a1) in [-3, 0] and the fuel share r = a2 / (a2 + a3) in [0, 1]."""

    def distributions(self, optuna: Any) -> dict[str, Any]:
        return {
            "log10_a1": optuna.distributions.FloatDistribution(A1_LOG10_MIN, 0.0),
            "fuel_share": optuna.distributions.FloatDistribution(0.0, 1.0),
        }

    def candidate(self, params: dict[str, float]) -> Weights:
        return weights_of(params["log10_a1"], params["fuel_share"])

    def key(self, candidate: Weights) -> tuple:
        return tuple(round(float(a), 12) for a in candidate.as_tuple())

    def specs(self, candidate: Weights, group: int, base: Scenario, cycles: list[str]) -> list[RunSpec]:
        return [make_spec(group, base.replace(cycle=c, weights=candidate), candidate, "tune") for c in cycles]

    def weights_in_force(self, candidate: Weights, first: dict[str, Any], base: Scenario) -> Weights:
        return candidate

    def seeds(self, rows: pd.DataFrame) -> pd.DataFrame:
        """The group's own stored runs seed the search."""
        return rows

    def trial_params(self, weights: Weights) -> dict[str, float]:
        return params_of(weights)


@dataclass(frozen=True)
class ScheduleSpace:
    """A logistic schedule (``control.weight_policies.LogisticSchedule``): steepness, midpoint, the a1 range and
    the fuel share, with the base scenario's tracking weights Q."""

    q_position_per_m2: float
    q_speed_per_mps2: float

    def distributions(self, optuna: Any) -> dict[str, Any]:
        return {
            name: optuna.distributions.FloatDistribution(lo, hi, log=name in SCHEDULE_LOG)
            for name, (lo, hi) in SCHEDULE_BOUNDS.items()
        }

    def candidate(self, params: dict[str, float]) -> LogisticSchedule:
        lo, hi = sorted((params["alpha1_low"], params["alpha1_high"]))
        return LogisticSchedule(
            steepness=params["steepness"],
            midpoint=params["midpoint"],
            alpha1_low=lo,
            alpha1_high=hi,
            fuel_share=params["fuel_share"],
            q_position_per_m2=self.q_position_per_m2,
            q_speed_per_mps2=self.q_speed_per_mps2,
        )

    def key(self, candidate: LogisticSchedule) -> tuple:
        return tuple(round(float(a), 12) for a in candidate.to_dict().values())

    def specs(self, candidate: LogisticSchedule, group: int, base: Scenario, cycles: list[str]) -> list[RunSpec]:
        # the policy sets the weights at every step; the scenario's are not used
        return [make_spec(group, base.replace(cycle=c), base.weights, "tune", policy=candidate) for c in cycles]

    def weights_in_force(self, candidate: LogisticSchedule, first: dict[str, Any], base: Scenario) -> Weights:
        """A schedule's run records the mean weights in force."""
        if first.get("status") != "ok":
            return base.weights
        return Weights(first.get("alpha1", 1.0), first.get("alpha2", 0.0), first.get("alpha3", 0.0))

    def seeds(self, rows: pd.DataFrame) -> pd.DataFrame:
        """None: the static runs are another policy, the schedule's search starts from its own trials."""
        return rows.iloc[0:0]

    def trial_params(self, weights: Weights) -> dict[str, float]:
        return params_of(weights)
