"""The powertrain a scenario names (``Scenario.powertrain``), and what cache keys of things built from it cover.

"paper" is built from the scenario's ``vehicle``, ``engine`` and ``battery`` tables (``model.powertrain.
paper_powertrain``: every number as before); a shipped name or a path is a powertrain file
(``model.powertrain_file``), whose limits are checked against the scenario here.
"""

from __future__ import annotations

from typing import Any

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.powertrain import Powertrain, paper_powertrain
from pareto_shev.model.powertrain_file import load_powertrain


def content_parts(scenario: Scenario, *, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """``scenario.parts`` with the powertrain's content (its every number and table, read from its file): what
    a cache key or a run id of something built from the scenario covers (``pareto_shev.cache``)."""
    parts = scenario.parts(exclude=exclude)
    parts["powertrain_content"] = powertrain_of(scenario)
    return parts


def powertrain_of(scenario: Scenario) -> Powertrain:
    """The scenario's powertrain: "paper" built from its tables at each call, else the powertrain file it names
    (read once per content of the file and its tables: ``model.powertrain_file.load_powertrain``)."""
    name = scenario.powertrain
    if name == "paper":
        return paper_powertrain(scenario.vehicle, scenario.engine, scenario.battery, scenario.controller.power_balance)
    if scenario.controller.power_balance == "paper":
        raise ConfigError("controller.power_balance: 'paper' (108 % efficient regeneration) applies to the paper "
                          f"powertrain only, not to {name!r}")  # fmt: skip
    pt = load_powertrain(name)
    b = pt.battery
    for field, value in (("soc_initial", scenario.soc_initial), ("controller.soc_ref", scenario.controller.soc_ref)):
        if not b.soc_min <= value <= b.soc_max:
            raise ConfigError(f"{field}: must lie within {pt.name}'s SOC window [{b.soc_min}, {b.soc_max}], "
                              f"got {value!r}")  # fmt: skip
    if not 0 <= scenario.speed_initial_mps <= pt.speed_limit_mps:
        raise ConfigError(f"speed_initial_mps: must lie in [0, {pt.speed_limit_mps:g}] for {pt.name}, "
                          f"got {scenario.speed_initial_mps!r}")  # fmt: skip
    return pt
