"""The settings an objective set owns (``[controller.NAME]`` of a scenario file), one frozen dataclass per set.

``ControllerSettings`` holds the sets' settings by the set's name (``ControllerSettings.set_settings``; only those
that differ from the set's defaults, so that registering a set changes no other scenario), so a sweep that varies
``controller.objectives`` gives each set its own; the set reads its own and nothing else. The
energy set's are :class:`EnergySettings`; the paper set has none (its R and P define the reported J_f and J_b of
every run, so they stay in ``ControllerSettings``). A third set declares its own dataclass (its
``default_settings``) and ``control.objective_sets.register_objective_set`` registers it here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from pareto_shev.config.checks import check_number
from pareto_shev.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class EnergySettings:
    """The energy objective set's settings (``[controller.energy]``; README, docs/objective-sets.md).

    Attributes
    ----------
    energy_price_g_per_soc : price of charge at SOC_r [g per unit SOC]; 0 = the co-state of the DP's
        charge-sustaining optimum on the cycle made drivable (calibrated when the run starts).
    price_feedback_per_soc : the price is price (1 - k (SOC - SOC_r)), at least a quarter of it (adaptive ECMS:
        charge looks cheaper above SOC_r, dearer below) [1 / unit SOC]. None: the engine rule's
        (``model.components.engine_rules``: 1 for an engine that is always on, 0 for one that may stop, whose DP
        plan values the charge at the horizon's end), resolved when the run's price is
        (``simulation.energy_value.priced_case``).
    effort_weight_min : floor of the effort weight, so smoothing stays as a1 -> 0 [-].
    soc_floor_weight : weight of max(0, SOC_r - SOC(N))^2 at the horizon's end [-].
    wear_price_g_per_ppm : the price of the battery's wear in the a2 bracket: grams of fuel per ppm of the pack's
        cycle life (the powertrain's ``[battery.life]`` law; docs/battery-life.md derives it from a pack price and
        a fuel price); 0: wear is not priced [g/ppm].
    """

    energy_price_g_per_soc: float = 0.0
    price_feedback_per_soc: float | None = None
    effort_weight_min: float = 0.1
    soc_floor_weight: float = 1.0e4
    wear_price_g_per_ppm: float = 0.0

    def __post_init__(self) -> None:
        names = ["energy_price_g_per_soc", "effort_weight_min", "soc_floor_weight", "wear_price_g_per_ppm"]
        if self.price_feedback_per_soc is not None:
            names.append("price_feedback_per_soc")
        for name in names:
            check_number(f"controller.energy.{name}", getattr(self, name), low=0.0, high=ENERGY_SETTING_MAX[name])


ENERGY_SETTING_MAX = {
    "energy_price_g_per_soc": 1.0e6,  # a 2 MWh pack at 500 g of fuel per kWh; beyond, every horizon QP fails
    "price_feedback_per_soc": 1.0e3,
    "effort_weight_min": 1.0,  # a weight: the weights sum to 1
    "soc_floor_weight": 1.0e8,
    "wear_price_g_per_ppm": 1.0e4,  # a pack worth 10^4 tonnes of fuel
}
"""The largest value each energy-set setting may take (past these the horizon QP is numerically singular)."""


SET_SETTINGS: dict[str, Any] = {"energy": EnergySettings()}
"""The default settings of every objective set that has settings, by the set's name."""


def register_set_settings(name: str, default: Any) -> None:
    """Make ``[controller.NAME]`` hold an instance of ``default``'s (frozen dataclass) type, ``default`` when a
    scenario does not give it.

    Raises
    ------
    ConfigError
        When ``default`` is not a dataclass instance or the name already has settings.
    """
    if not dataclasses.is_dataclass(default) or isinstance(default, type):
        raise ConfigError(f"objective set {name}: default_settings must be a dataclass instance, got {default!r}")
    if name in SET_SETTINGS:
        raise ConfigError(f"objective set {name}: already has settings")
    SET_SETTINGS[name] = default


def normal_set_settings(value: Any) -> tuple[tuple[str, Any], ...]:
    """``ControllerSettings.objective_settings`` in its one form: (name, settings of that set's type) pairs sorted by
    name, those equal to the set's defaults left out (so that a default given and one left out are one scenario).

    Raises
    ------
    ConfigError
        For anything but such pairs, one per registered name.
    """
    if not isinstance(value, tuple):
        raise ConfigError(f"controller.objective_settings: must be (name, settings) pairs, got {value!r}")
    seen: dict[str, Any] = {}
    for item in value:
        if not (isinstance(item, tuple) and len(item) == 2 and item[0] in SET_SETTINGS) or item[0] in seen:
            raise ConfigError(f"controller.objective_settings: not a (set name, settings) pair: {item!r}")
        name, settings = item
        if type(settings) is not type(SET_SETTINGS[name]):
            raise ConfigError(f"controller.{name}: must be a {type(SET_SETTINGS[name]).__name__}, got {settings!r}")
        seen[name] = settings
    return tuple((n, seen[n]) for n in sorted(seen) if seen[n] != SET_SETTINGS[n])
