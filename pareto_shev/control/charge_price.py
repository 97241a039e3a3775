"""The energy objective set's price of charge, fed back from the SOC (adaptive ECMS)."""

from __future__ import annotations

from pareto_shev.config.objective_settings import EnergySettings
from pareto_shev.errors import ConfigError

PRICE_FLOOR_FRACTION = 0.25


def charge_price_g_per_soc(settings: EnergySettings, soc_ref: float, soc: float) -> float:
    """price (1 - k (SOC - SOC_r)), at least a quarter of the price: always positive, so charge thrown
    away always costs [g per unit SOC]."""
    if settings.energy_price_g_per_soc <= 0:
        raise ConfigError(
            "controller.energy.energy_price_g_per_soc: the energy objective set needs a price of charge > 0 "
            "(0 = calibrate it on the cycle; simulate and sweep do that before the run starts)"
        )
    if settings.price_feedback_per_soc is None:
        raise ConfigError(
            "controller.energy.price_feedback_per_soc: not resolved (None: the engine rule's; "
            "simulation.energy_value.priced_case resolves it before a run)"
        )
    factor = 1.0 - settings.price_feedback_per_soc * (soc - soc_ref)
    return settings.energy_price_g_per_soc * max(PRICE_FLOOR_FRACTION, factor)
