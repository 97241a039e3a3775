"""Sweep definitions: which weight triples, cycles and scenario variants to run.

A definition is TOML::

    name = "paper_udds"
    cycles = ["udds"]                 # one front per cycle
    normalisation = "none"            # or "corners" (see below)
    [weights]
    source = "lattice"                # lattice (step), list (triples), random (count, seed),
                                      # adaptive (budget, rule, refine_on, extend, max_gap,
                                      #           min_hv_gain, patience)
    step = 0.1
    [scenario]                        # overrides as in `pareto-shev run`; a list varies the field
    soc_initial = [0.6, 0.66]
    [scenario.controller]
    horizon_steps = [10, 15]

Every combination of the listed values is a *group* with a front of its own. ``normalisation =
"corners"`` first runs the three single-objective corners of each group and divides each
objective by its utopia-nadir range over them: the nominal weights a_i then act as
a_i / range_i (renormalised), so equal weights mean equal priorities.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.config.scenario import Scenario, read_toml, scenario_from_dict
from pareto_shev.config.weights import Weights
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.inputs import prepare_cycle
from pareto_shev.studies.robustness import RobustnessPlan, parse_robustness
from pareto_shev.studies.stop_rules import BudgetSpent, GapsClosed, NoGain, StopIfAny

NORMALISATIONS = ("none", "corners")
WEIGHT_SOURCES = ("lattice", "list", "random", "adaptive")
REFINE_RULES = ("log_midpoint", "midpoint", "chord_normal")
REFINE_PLANES = ("P1", "physical", "both")


@dataclass(frozen=True, kw_only=True)
class AdaptivePlan:
    """An adaptive sweep: a start design of log-spaced weights, then rounds of new weights where each
    group's admissible front has its largest normalised gaps, until ``budget`` runs per group, or the
    largest gap is below ``max_gap``, or ``patience`` rounds in a row gain less than ``min_hv_gain``
    of normalised hypervolume (``studies.refinement.hypervolume_gain``; a round that only extended
    the front's end does not count). Fronts with jumps gain nothing for several rounds and then a
    lot (the paper set on UDDS: three rounds of zero, then 0.05), hence the patience of 5.
    ``refine_on``: the plane whose gaps are split (``P1``, ``physical`` or ``both``, see
    ``studies.refinement``); ``extend``: also extend the front's economical end.
    """

    budget: int = 40
    rule: str = "log_midpoint"
    refine_on: str = "both"
    extend: bool = True
    max_gap: float = 0.02
    min_hv_gain: float = 0.0005
    patience: int = 5

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def stop_rule(self) -> StopIfAny:
        """The plan's stop rules, in order: the budget, the gaps closed, no gain for ``patience`` rounds."""
        return StopIfAny((BudgetSpent(self.budget), GapsClosed(self.max_gap), NoGain(self.min_hv_gain, self.patience)))


def log_edge_design() -> list[Weights]:
    """13 start triples: the tracking vertex, a1 in {0.3, 0.1, 0.03, 0.01} on the a2 = 0 and a3 = 0
    edges, and a1 in {0.3, 0.03} with the fuel share a2 / (a2 + a3) in {0.05, 0.5}.

    Log-spaced in a1, since fronts of P2 crowd at small a1; the fuel share 0.05 puts an interior
    point near the a2 = 0 edge, because the front lies just off that edge (on UDDS its best points
    have a2 / (a2 + a3) between 0.005 and 0.1, which refinement between edge points alone never reaches).
    """
    out = [Weights(1.0, 0.0, 0.0)]
    for a1 in (0.3, 0.1, 0.03, 0.01):
        out += [Weights(a1, 0.0, 1.0 - a1), Weights(a1, 1.0 - a1, 0.0)]
    out += [Weights(a1, r * (1.0 - a1), (1.0 - r) * (1.0 - a1)) for a1 in (0.3, 0.03) for r in (0.05, 0.5)]
    return out


_KNOWN = {
    "name",
    "cycles",
    "normalisation",
    "weights",
    "scenario",
    "duration_s",
    "description",
    "admissible",
    "robustness",
}
_TUPLE_FIELDS = {"operating_line_power_kw", "operating_line_speed_radps"}


def simplex_lattice(step: float) -> list[Weights]:
    """All triples a_i = k_i h with sum 1 (vertices and edges included); h must divide 1."""
    if not (isinstance(step, (int, float)) and 0 < step <= 1):
        raise ConfigError(f"weights.step: must lie in (0, 1], got {step!r}")
    m = round(1.0 / step)
    if not math.isclose(m * step, 1.0, rel_tol=1e-9):
        raise ConfigError(f"weights.step: 1/step must be a whole number, got step {step!r}")
    out = []
    for i in range(m, -1, -1):
        for j in range(m - i, -1, -1):
            out.append(Weights(i / m, j / m, (m - i - j) / m))
    return out


def simplex_random(count: int, seed: int) -> list[Weights]:
    """``count`` quasi-random points on the simplex (scrambled Halton, uniform on the triangle)."""
    from scipy.stats import qmc

    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f"weights.count: must be an integer >= 1, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"weights.seed: must be an integer, got {seed!r}")
    r = qmc.Halton(d=2, scramble=True, seed=seed).random(count)
    s = np.sqrt(r[:, 0])
    return [Weights(1 - a, a * (1 - b), a * b) for a, b in zip(s, r[:, 1])]


def corner_weights() -> list[Weights]:
    return [Weights(1, 0, 0), Weights(0, 1, 0), Weights(0, 0, 1)]


@dataclass(frozen=True)
class SweepDefinition:
    """A parsed sweep definition (see module docstring).

    Attributes
    ----------
    name : sweep name (the default results directory is ``sweeps/out/<name>``).
    cycles : cycles to run, each with its own front.
    weights : the nominal weight triples.
    base : scenario overrides common to every run.
    varied : (dotted field, values) pairs whose product defines the groups.
    normalisation : "none" or "corners".
    source : the definition as read (written back beside the results).
    admissible : which runs count (``[admissible]`` table; ``analysis.admissible``).
    adaptive : the adaptive plan when ``weights.source = "adaptive"`` (then ``weights`` is its start design).
    robustness : the samples every triple runs on (``[robustness]``; ``studies.robustness``), or None.
    """

    name: str
    cycles: tuple[str, ...]
    weights: tuple[Weights, ...]
    base: Mapping[str, Any]
    varied: tuple[tuple[str, tuple[Any, ...]], ...]
    normalisation: str
    source: Mapping[str, Any]
    admissible: AdmissibleRule = AdmissibleRule()
    adaptive: AdaptivePlan | None = None
    robustness: RobustnessPlan | None = None

    def groups(self) -> list[dict[str, Any]]:
        """Each combination of the varied fields as {dotted field: value}."""
        if not self.varied:
            return [{}]
        names = [name for name, _ in self.varied]
        return [dict(zip(names, combo)) for combo in itertools.product(*[vals for _, vals in self.varied])]

    def scenario_for(self, group: Mapping[str, Any], cycle: str) -> Scenario:
        """The scenario of one group and cycle (weights left at the default)."""
        overrides: dict[str, Any] = _deep_copy(self.base)
        for dotted, value in group.items():
            _set_dotted(overrides, dotted, value)
        overrides["cycle"] = cycle
        return scenario_from_dict(overrides)


def _deep_copy(m: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, Mapping) else v for k, v in m.items()}


def _set_dotted(d: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


def _split_varied(scn: Mapping[str, Any], prefix: str = "") -> tuple[dict[str, Any], list[tuple[str, tuple]]]:
    base: dict[str, Any] = {}
    varied: list[tuple[str, tuple]] = []
    for key, value in scn.items():
        dotted = prefix + key
        if isinstance(value, Mapping) and key != "weights":
            sub_base, sub_varied = _split_varied(value, dotted + ".")
            base[key] = sub_base
            varied += sub_varied
        elif isinstance(value, list) and key not in _TUPLE_FIELDS and key != "weights":
            if not value:
                raise ConfigError(f"scenario.{dotted}: an empty list varies nothing")
            varied.append((dotted, tuple(value)))
        elif isinstance(value, list) and key in _TUPLE_FIELDS and value and isinstance(value[0], list):
            varied.append((dotted, tuple(tuple(v) for v in value)))
        else:
            base[key] = value
    return base, varied


def sweep_from_dict(data: Mapping[str, Any], default_name: str = "sweep") -> SweepDefinition:
    """Validate and parse a sweep definition.

    Raises
    ------
    ConfigError
        Naming the bad field, for an unknown key, bad weights source, or an invalid scenario.
    """
    for key in data:
        if key not in _KNOWN:
            raise ConfigError(f"sweep.{key}: unknown field (known: {', '.join(sorted(_KNOWN))})")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ "):
        raise ConfigError(f"sweep.name: must be a non-empty word without slashes or spaces, got {name!r}")
    cycles = data.get("cycles", ["udds"])
    if isinstance(cycles, str):
        cycles = [cycles]
    if not isinstance(cycles, list) or not cycles or not all(isinstance(c, str) for c in cycles):
        raise ConfigError(f"sweep.cycles: must be a non-empty list of cycle names or paths, got {cycles!r}")
    normalisation = data.get("normalisation", "none")
    if normalisation not in NORMALISATIONS:
        raise ConfigError(f"sweep.normalisation: must be one of {', '.join(NORMALISATIONS)}, got {normalisation!r}")
    weights, adaptive = _parse_weights(data.get("weights", {"source": "lattice", "step": 0.1}))
    scn = data.get("scenario", {})
    if not isinstance(scn, Mapping):
        raise ConfigError(f"sweep.scenario: must be a table of scenario overrides, got {scn!r}")
    if "cycle" in scn:
        raise ConfigError("sweep.scenario.cycle: give cycles in the top-level 'cycles' list")
    if "weights" in scn:
        raise ConfigError("sweep.scenario.weights: give weights in the [weights] table")
    base, varied = _split_varied(scn)
    if "duration_s" in data:
        base["duration_s"] = data["duration_s"]
    from pareto_shev.model.cycles import load_cycle

    for i, cycle in enumerate(cycles):
        try:
            load_cycle(cycle)
        except ConfigError as exc:
            raise ConfigError(f"sweep.cycles[{i}]: {exc}") from None
    admissible = AdmissibleRule.from_dict(data.get("admissible", {}))
    robustness = _robustness_of(data, adaptive, normalisation)
    sweep = SweepDefinition(
        name,
        tuple(cycles),
        tuple(weights),
        base,
        tuple(varied),
        normalisation,
        dict(data),
        admissible,
        adaptive,
        robustness,
    )
    _check_scenarios(sweep)
    return sweep


def _check_scenarios(sweep: SweepDefinition) -> None:
    """Every group's scenario on every cycle (and sample) resolved now, naming the field, rather than in a worker."""
    robustness = sweep.robustness
    for group in sweep.groups():
        for i, cycle in enumerate(sweep.cycles):
            try:
                scenario = sweep.scenario_for(group, cycle)
            except ConfigError as exc:
                raise ConfigError(f"sweep.scenario: {exc}") from None
            try:
                case = resolve_case(scenario)
            except ConfigError as exc:
                raise ConfigError(f"sweep.scenario.powertrain = {scenario.powertrain!r}: {exc}") from None
            try:
                prepare_cycle(case)
            except ConfigError as exc:
                raise ConfigError(f"sweep.cycles[{i}]: {exc}") from None
            if robustness is not None:
                for sample in robustness.scenarios(scenario):  # every draw a scenario takes, named where not
                    resolve_case(sample)


def _robustness_of(data: Mapping[str, Any], adaptive: AdaptivePlan | None, normalisation: str) -> RobustnessPlan | None:
    """The ``[robustness]`` plan, or None; a robust sweep's weights are given (a lattice, a list or random)."""
    if "robustness" not in data:
        return None
    plan = parse_robustness(data["robustness"])
    if adaptive is not None:
        raise ConfigError("robustness: a robust sweep takes given weights (lattice, list or random), not adaptive")
    if normalisation != "none":
        raise ConfigError("robustness: a robust sweep takes normalisation = 'none'")
    return plan


def _parse_weights(w: Any) -> tuple[list[Weights], AdaptivePlan | None]:
    if not isinstance(w, Mapping):
        raise ConfigError(f"sweep.weights: must be a table with a 'source', got {w!r}")
    source = w.get("source", "lattice")
    allowed = {
        "lattice": {"source", "step"},
        "list": {"source", "triples"},
        "random": {"source", "count", "seed"},
        "adaptive": {"source", "budget", "rule", "refine_on", "extend", "max_gap", "min_hv_gain", "patience"},
    }
    if source not in allowed:
        raise ConfigError(f"sweep.weights.source: must be one of {', '.join(WEIGHT_SOURCES)}, got {source!r}")
    for key in w:
        if key not in allowed[source]:
            raise ConfigError(
                f"sweep.weights.{key}: not a field of source {source!r} (fields: {sorted(allowed[source])})"
            )
    if source == "adaptive":
        return log_edge_design(), _parse_adaptive(w)
    if source == "lattice":
        return simplex_lattice(w.get("step", 0.1)), None
    if source == "random":
        return simplex_random(w.get("count", 20), w.get("seed", 0)), None
    triples = w.get("triples")
    if not isinstance(triples, list) or not triples:
        raise ConfigError(f"sweep.weights.triples: must be a non-empty list of [a1, a2, a3], got {triples!r}")
    out = []
    for i, t in enumerate(triples):
        if not isinstance(t, list) or len(t) != 3:
            raise ConfigError(f"sweep.weights.triples[{i}]: must be [a1, a2, a3], got {t!r}")
        try:
            out.append(Weights(*t))
        except ConfigError as exc:
            raise ConfigError(f"sweep.weights.triples[{i}]: {exc}") from None
    return out, None


def _parse_adaptive(w: Mapping[str, Any]) -> AdaptivePlan:
    plan = AdaptivePlan()
    budget = w.get("budget", plan.budget)
    start = len(log_edge_design())
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < start:
        raise ConfigError(
            f"sweep.weights.budget: must be an integer >= the start design's {start} runs, got {budget!r}"
        )
    rule = w.get("rule", plan.rule)
    if rule not in REFINE_RULES:
        raise ConfigError(f"sweep.weights.rule: must be one of {', '.join(REFINE_RULES)}, got {rule!r}")
    refine_on = w.get("refine_on", plan.refine_on)
    if refine_on not in REFINE_PLANES:
        raise ConfigError(f"sweep.weights.refine_on: must be one of {', '.join(REFINE_PLANES)}, got {refine_on!r}")
    extend = w.get("extend", plan.extend)
    if not isinstance(extend, bool):
        raise ConfigError(f"sweep.weights.extend: must be true or false, got {extend!r}")
    for name in ("max_gap", "min_hv_gain"):
        v = w.get(name, getattr(plan, name))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ConfigError(f"sweep.weights.{name}: must be a number >= 0, got {v!r}")
    patience = w.get("patience", plan.patience)
    if isinstance(patience, bool) or not isinstance(patience, int) or patience < 1:
        raise ConfigError(f"sweep.weights.patience: must be an integer >= 1, got {patience!r}")
    return AdaptivePlan(
        budget=budget,
        rule=rule,
        refine_on=refine_on,
        extend=extend,
        max_gap=float(w.get("max_gap", plan.max_gap)),
        min_hv_gain=float(w.get("min_hv_gain", plan.min_hv_gain)),
        patience=patience,
    )


DEFAULT_SWEEP_FILE = Path("sweeps/default.toml")
"""The definition ``pareto-shev sweep`` runs without one, when it exists in the working directory."""


def resolve_sweep(definition: str | Path | None = None) -> SweepDefinition:
    """The definition ``pareto-shev sweep DEFINITION`` runs: the file given, else ``sweeps/default.toml`` in the
    working directory, else the same sweep embedded (:func:`default_sweep`)."""
    if definition is not None:
        return load_sweep(definition)
    return load_sweep(DEFAULT_SWEEP_FILE) if DEFAULT_SWEEP_FILE.is_file() else default_sweep()


def default_out_dir(sweep: SweepDefinition) -> Path:
    """Where a sweep's results go when no directory is given: ``sweeps/out/NAME``."""
    return Path("sweeps/out") / sweep.name


def load_sweep(path: str | Path) -> SweepDefinition:
    """Read a sweep definition file (the name defaults to the file's stem)."""
    p = Path(path)
    try:
        data = read_toml(p)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("scenario:", "sweep:", 1)) from None
    return sweep_from_dict(data, default_name=p.stem)


def default_sweep() -> SweepDefinition:
    """The paper's scenario on UDDS, both objective sets, explored adaptively (40 runs per group);
    the same as the shipped ``sweeps/default.toml``."""
    return sweep_from_dict(
        {
            "name": "default",
            "cycles": ["udds"],
            "weights": {"source": "adaptive", "budget": 40},
            "scenario": {"controller": {"objectives": ["paper", "energy"]}},
        },
        "default",
    )
