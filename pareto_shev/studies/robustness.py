"""Robust sweeps: every weight triple run on the same samples of a plant and a measurement the controller does not
know (``[robustness]`` in a sweep definition).

A definition's table::

    [robustness]
    samples = 16                       # samples per triple (and one nominal run, sample -1)
    seed = 1                           # the draws' seed
    [robustness.plant]                 # any field of [plant] (config.deviations.PlantDeviations)
    mass_factor = { uniform = [0.9, 1.1] }
    aux_load_w = { normal = [500, 200] }
    [robustness.measurement]           # any field of [measurement]
    soc_bias = [-0.02, 0.0, 0.02]      # a list: drawn from these values (an empirical distribution)

The samples are drawn once from the seed, field by field in sorted order, and shared by every triple (common
random numbers); each sample also draws the seeds of the plant's grade noise and of the measurement's noise. A
draw outside what a field takes (a normal's tail below 0) is an error naming the field and the sample. The
aggregates of each triple over its samples: ``analysis.sample_aggregates``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pareto_shev.analysis.sample_aggregates import HIGHER_IS_BETTER, aggregate
from pareto_shev.config.checks import check_seed
from pareto_shev.config.deviations import MeasurementError, PlantDeviations
from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.studies.runner import RunSpec, make_spec

NOMINAL_SAMPLE = -1
"""The ``sample`` of a triple's run on the nominal plant, measured exactly (not counted in its aggregates)."""

SAMPLES_MAX = 10_000
TABLES = {"plant": PlantDeviations, "measurement": MeasurementError}
"""The scenario tables a robust sweep may draw, and their fields' dataclass."""
_NOT_DRAWN = {"seed", "grade_file"}


class Distribution(Protocol):
    """Where a deviation's samples come from."""

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray: ...

    def to_dict(self) -> Any: ...


@dataclass(frozen=True)
class Normal:
    mean: float
    std: float

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.mean + self.std * rng.standard_normal(n)

    def to_dict(self) -> Any:
        return {"normal": [self.mean, self.std]}


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, n)

    def to_dict(self) -> Any:
        return {"uniform": [self.low, self.high]}


@dataclass(frozen=True)
class Empirical:
    values: tuple[float, ...]

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.asarray(self.values, dtype=float)[rng.integers(0, len(self.values), n)]

    def to_dict(self) -> Any:
        return list(self.values)


@dataclass(frozen=True)
class RobustnessPlan:
    """A parsed ``[robustness]`` table (module docstring).

    Attributes
    ----------
    samples : samples per triple.
    seed : the draws' seed.
    fields : (table, field, distribution), sorted by table and field.
    """

    samples: int
    seed: int
    fields: tuple[tuple[str, str, Distribution], ...]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"samples": self.samples, "seed": self.seed}
        for table, name, dist in self.fields:
            out.setdefault(table, {})[name] = dist.to_dict()
        return out

    def draws(self) -> list[dict[str, dict[str, Any]]]:
        """Each sample's deviations as scenario overrides ({table: {field: value}}), seeds included."""
        rng = np.random.default_rng(self.seed)
        values = {(t, f): dist.draw(rng, self.samples) for t, f, dist in self.fields}
        seeds = rng.integers(0, 2**31 - 1, size=(self.samples, len(TABLES)))
        out = []
        for i in range(self.samples):
            sample: dict[str, dict[str, Any]] = {t: {"seed": int(seeds[i, j])} for j, t in enumerate(TABLES)}
            for (t, f), v in values.items():
                sample[t][f] = float(v[i])
            out.append(sample)
        return out

    def scenarios(self, scenario: Scenario) -> list[Scenario]:
        """``scenario`` on each sample (its own [plant] and [measurement] fields kept where not drawn).

        Raises
        ------
        ConfigError
            Naming the field and the sample whose draw the field does not take.
        """
        out = []
        for i, sample in enumerate(self.draws()):
            changes = {}
            for table, values in sample.items():
                current = getattr(scenario, table)
                for name, value in values.items():
                    try:
                        current = dataclasses.replace(current, **{name: value})
                    except ConfigError as exc:
                        raise ConfigError(f"robustness.{table}.{name}: sample {i} drew {value!r}: {exc}") from None
                changes[table] = current
            out.append(scenario.replace(**changes))
        return out


def parse_robustness(data: Any) -> RobustnessPlan:
    """Validate a ``[robustness]`` table (module docstring).

    Raises
    ------
    ConfigError
        Naming the field: unknown keys, samples < 1, a std < 0, uniform bounds reversed, an empty list.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"robustness: must be a table, got {data!r}")
    for key in data:
        if key not in {"samples", "seed", *TABLES}:
            raise ConfigError(f"robustness.{key}: unknown field (known: measurement, plant, samples, seed)")
    samples, seed = data.get("samples", 16), data.get("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= SAMPLES_MAX:
        raise ConfigError(f"robustness.samples: must be an integer in [1, {SAMPLES_MAX}], got {samples!r}")
    check_seed("robustness.seed", seed)
    fields = []
    for table, cls in TABLES.items():
        given = data.get(table, {})
        if not isinstance(given, Mapping):
            raise ConfigError(f"robustness.{table}: must be a table of distributions, got {given!r}")
        known = {f.name for f in dataclasses.fields(cls)} - _NOT_DRAWN
        for name in sorted(given):
            if name not in known:
                raise ConfigError(
                    f"robustness.{table}.{name}: not a field to draw (fields: {', '.join(sorted(known))})"
                )
            fields.append((table, name, _distribution(f"robustness.{table}.{name}", given[name])))
    if not fields:
        raise ConfigError(
            "robustness: give at least one distribution in [robustness.plant] or [robustness.measurement]"
        )
    return RobustnessPlan(samples, seed, tuple(fields))


def _number(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{field}: must be a finite number, got {value!r}")
    return float(value)


def _distribution(field: str, value: Any) -> Distribution:
    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{field}: an empty list of values")
        return Empirical(tuple(_number(f"{field}[{i}]", v) for i, v in enumerate(value)))
    if not isinstance(value, Mapping) or len(value) != 1 or next(iter(value)) not in ("normal", "uniform"):
        raise ConfigError(
            f"{field}: must be {{ normal = [mean, std] }}, {{ uniform = [lo, hi] }} or a list, got {value!r}"
        )
    kind, pair = next(iter(value.items()))
    if not isinstance(pair, list) or len(pair) != 2:
        raise ConfigError(f"{field}.{kind}: must be two numbers, got {pair!r}")
    a, b = _number(f"{field}.{kind}[0]", pair[0]), _number(f"{field}.{kind}[1]", pair[1])
    if kind == "normal":
        if b < 0:
            raise ConfigError(f"{field}.normal: the std must be >= 0, got {b!r}")
        return Normal(a, b)
    if b < a:
        raise ConfigError(f"{field}.uniform: the bounds are reversed ({a!r} > {b!r})")
    return Uniform(a, b)


@dataclass(frozen=True)
class SampledRuns:
    """A search's candidates on a robust sweep's samples (``pareto-shev tune --sample-aggregate``): each of a
    candidate's runs expanded onto the samples, their records aggregated by ``how`` into one."""

    plan: RobustnessPlan
    how: str

    def specs(self, specs: list[RunSpec]) -> list[RunSpec]:
        """Each spec's runs on the samples (not the nominal plant: the search judges the aggregate)."""
        return [
            make_spec(s.group, sample, s.nominal, s.source, s.policy, s.energy_kpi, sample=i)
            for s in specs
            for i, sample in enumerate(self.plan.scenarios(s.scenario))
        ]

    def record(self, records: list[dict[str, Any]]) -> dict[str, Any]:
        """One record of a candidate's runs on the samples: ok only where every sample is, each number its
        aggregate, the rest the first sample's."""
        failed = [r for r in records if r.get("status") != "ok"]
        if failed:
            return {
                **records[0],
                "status": failed[0].get("status", "failed"),
                "message": f"{len(failed)} of {len(records)} samples did not end ok",
            }
        out = dict(records[0])
        for key, value in records[0].items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and key not in ("group", "sample"):
                values = np.array([r.get(key, math.nan) for r in records], dtype=float)
                out[key] = aggregate(values, self.how, key in HIGHER_IS_BETTER)
        return out
