"""The powertrain a scenario names (``Scenario.powertrain``), resolved once per run into a :class:`Case`, and what
cache keys of things built from it cover.

"paper" is built from the scenario's ``vehicle``, ``engine`` and ``battery`` tables (``model.powertrain.
paper_powertrain``: every number as before); a shipped name, ``fastsim:NAME`` or a path is a powertrain file
(``model.files.powertrain_file``), whose limits are checked against the scenario here.

:func:`resolve_case` is the one place a scenario's powertrain is resolved. Every function below the studies
that needs the powertrain takes a :class:`Case` (or, at the public entry points, a scenario it resolves once:
``run``, ``simulate``, ``Plant``, ``MompcController``) and hands the case down, so one run resolves its
powertrain once (a test counts it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.files.powertrain_file import load_powertrain
from pareto_shev.model.plant_truth import plant_powertrain
from pareto_shev.model.powertrain import Powertrain, paper_powertrain

UNKNOWN_TO_CONTROLLER = ("plant", "measurement")
"""The scenario fields the controller does not know (``config.deviations``): a structure the controller builds from
the nominal powertrain (its compiled problem, its engine plan) is keyed without them."""


@dataclass(frozen=True, eq=False)
class Case:
    """A scenario with the powertrain it names, resolved (see module docstring).

    Attributes
    ----------
    scenario : the scenario as run.
    powertrain : its powertrain (``model.powertrain``): the controller's model.
    plant_powertrain : the powertrain the plant drives: ``powertrain`` with the scenario's ``[plant]`` deviations
        (``model.plant_truth``; ``powertrain`` itself when there are none). Made from the other two unless given.
    """

    scenario: Scenario
    powertrain: Powertrain
    plant_powertrain: Powertrain | None = None

    def __post_init__(self) -> None:
        if self.plant_powertrain is None:
            object.__setattr__(self, "plant_powertrain", plant_powertrain(self.powertrain, self.scenario.plant))

    @property
    def truth(self) -> Case:
        """The case the plant is: its powertrain the plant's (what the KPI, the DP references and the audit judge);
        this case when the plant is the controller's model."""
        pt = self.plant_powertrain
        return self if pt is self.powertrain else Case(self.scenario, pt, pt)  # type: ignore[arg-type]

    def with_scenario(self, scenario: Scenario) -> Case:
        """This case for a changed scenario: the same powertrain when nothing it depends on changed (weights, a
        price, the cycle), else resolved again."""
        if _powertrain_parts(scenario) == _powertrain_parts(self.scenario):
            return Case(scenario, self.powertrain)
        return resolve_case(scenario)


def resolve_case(subject: Scenario | Case) -> Case:
    """The case of a scenario (its powertrain resolved: :func:`powertrain_of`), or the case given."""
    if isinstance(subject, Case):
        return subject
    return Case(subject, powertrain_of(subject))


def _powertrain_parts(scenario: Scenario) -> tuple[Any, ...]:
    """What the resolved powertrain depends on (its tables, and the scenario fields its limits are checked
    against)."""
    c = scenario.controller
    return (
        scenario.powertrain,
        scenario.vehicle,
        scenario.engine,
        scenario.battery,
        c.power_balance,
        scenario.soc_initial,
        c.soc_ref,
        scenario.speed_initial_mps,
        scenario.powertrain_fields,
    )


def content_parts(subject: Scenario | Case, *, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """``scenario.parts`` with the powertrain's content (its every number and table, read from its file): what
    a cache key or a run id of something built from the scenario covers (``pareto_shev.cache``)."""
    case = resolve_case(subject)
    parts = case.scenario.parts(exclude=exclude)
    parts["powertrain_content"] = case.powertrain
    return parts


def powertrain_of(scenario: Scenario) -> Powertrain:
    """The scenario's powertrain (called by :func:`resolve_case` only): "paper" built from its tables at each
    call, else the powertrain file it names (read once per content of the file and its tables:
    ``model.files.powertrain_file.load_powertrain``)."""
    name = scenario.powertrain
    if name == "paper":
        pt = paper_powertrain(scenario.vehicle, scenario.engine, scenario.battery, scenario.controller.power_balance)
        pt.engine.check_scenario(scenario)
        return pt
    if scenario.controller.power_balance == "paper":
        raise ConfigError(
            "controller.power_balance: 'paper' (108 % efficient regeneration) applies to the paper "
            f"powertrain only, not to {name!r}"
        )
    pt = load_powertrain(name, scenario.powertrain_fields)
    b = pt.battery
    for field, value in (("soc_initial", scenario.soc_initial), ("controller.soc_ref", scenario.controller.soc_ref)):
        if not b.soc_min <= value <= b.soc_max:
            raise ConfigError(
                f"{field}: must lie within {pt.name}'s SOC window [{b.soc_min}, {b.soc_max}], got {value!r}"
            )
    if not 0 <= scenario.speed_initial_mps <= pt.speed_limit_mps:
        raise ConfigError(
            f"speed_initial_mps: must lie in [0, {pt.speed_limit_mps:g}] for {pt.name}, "
            f"got {scenario.speed_initial_mps!r}"
        )
    pt.engine.check_scenario(scenario)
    return pt
