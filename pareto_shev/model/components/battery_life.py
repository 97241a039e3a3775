"""Battery life: how much of a pack's cycle life a run uses, by a severity-factor model in closed form.

:class:`SeverityLife` is an Ah-throughput ageing law with a rate-dependent Arrhenius factor, Wang et al. 2011
(J. Power Sources 196, 3942-3948, graphite/LiFePO4 2.2 Ah cells) by default::

    Q_loss [%] = B(c) exp((-E_a + k_c c) / (R T)) A^z

with c the C-rate |I_b| / Q_b [1/h], A the Ah throughput of the reference cell, T the cell temperature [K] and
B(c) linear between its points (constant outside them). At a constant rate the cell reaches the end-of-life loss
(20 %) after Gamma(c) = (Q_eol / (B(c) exp(...)))^(1/z) Ah; a run uses the fraction
F = sum_k (|I_k| dt_k / 3600) (Q_ref / Q_b) / Gamma(c_k) of the pack's life (the severity-factor rule of Serrao,
Onori et al.: each Ah at rate c wears as 1 / Gamma(c) of a life). |I| counts charge and discharge alike.

The numbers are data: another chemistry is another table (``[battery.life]`` in a powertrain file); for a pack
of unknown chemistry the LFP default is an assumption.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from pareto_shev.config.checks import check_number, check_positive
from pareto_shev.errors import ConfigError

GAS_CONSTANT_J_PER_MOL_K = 8.314
"""R as Wang et al. use it [J/(mol K)]."""


@runtime_checkable
class BatteryLife(Protocol):
    """A model of the share of a pack's life a drive uses."""

    def life_used(self, current_a: np.ndarray, dt_s: np.ndarray, capacity_ah: float) -> float:
        """The fraction of the pack's life used by currents ``current_a`` [A] held over ``dt_s`` [s] each, for a
        pack of ``capacity_ah`` [A h]."""
        ...


@dataclass(frozen=True, kw_only=True)
class SeverityLife:
    """Wang et al. 2011's cycle-life law as a severity factor (see module docstring); defaults are Wang's fit.

    Attributes
    ----------
    temperature_k : cell temperature T [K].
    rate_points_per_h : the C-rates at which B is given [1/h], increasing.
    b_factor : B(c) at those rates [-] (pre-exponential factor of Q_loss in %).
    activation_j_per_mol : E_a [J/mol].
    rate_coeff_j_per_mol : k_c, the activation energy's change per unit C-rate [J/mol].
    ah_exponent : z, the power of the Ah throughput [-].
    reference_cell_ah : Q_ref, the capacity of the cell the law was fitted on [A h].
    end_of_life_loss_pct : Q_eol, the capacity loss that ends the life [%].
    source : where the numbers come from.
    """

    temperature_k: float = 298.15
    rate_points_per_h: tuple[float, ...] = (0.5, 2.0, 6.0, 10.0)
    b_factor: tuple[float, ...] = (31630.0, 21681.0, 12934.0, 15512.0)
    activation_j_per_mol: float = 31700.0
    rate_coeff_j_per_mol: float = 370.3
    ah_exponent: float = 0.55
    reference_cell_ah: float = 2.2
    end_of_life_loss_pct: float = 20.0
    source: str = "Wang et al. 2011, J. Power Sources 196, 3942-3948 (graphite/LiFePO4, 2.2 Ah cells)"

    def __post_init__(self) -> None:
        check_positive("battery.life.temperature_k", self.temperature_k)
        rates, b = self.rate_points_per_h, self.b_factor
        if len(rates) != len(b) or not rates:
            raise ConfigError(
                f"battery.life.b_factor: needs one value per rate_points_per_h ({len(rates)}), got {len(b)}"
            )
        for i, (rate, factor) in enumerate(zip(rates, b, strict=True)):
            check_number(f"battery.life.rate_points_per_h[{i}]", rate, low=0.0)
            check_positive(f"battery.life.b_factor[{i}]", factor)
        for prev, nxt in zip(rates, rates[1:], strict=False):
            if not nxt > prev:
                raise ConfigError(f"battery.life.rate_points_per_h: must increase, got {list(rates)!r}")
        for name in ("ah_exponent", "reference_cell_ah", "end_of_life_loss_pct"):
            check_positive(f"battery.life.{name}", getattr(self, name))
        for name in ("activation_j_per_mol", "rate_coeff_j_per_mol"):
            check_number(f"battery.life.{name}", getattr(self, name))

    def b_at(self, rate_per_h: np.ndarray) -> np.ndarray:
        """B(c), linear between the points and constant outside them [-]."""
        return np.interp(rate_per_h, self.rate_points_per_h, self.b_factor)

    def loss_per_ah_z(self, rate_per_h: np.ndarray) -> np.ndarray:
        """B(c) exp((-E_a + k_c c) / (R T)): the loss [%] per (reference-cell Ah)^z at a constant rate c."""
        c = np.asarray(rate_per_h, dtype=float)
        rt = GAS_CONSTANT_J_PER_MOL_K * self.temperature_k
        return self.b_at(c) * np.exp((-self.activation_j_per_mol + self.rate_coeff_j_per_mol * c) / rt)

    def life_ah(self, rate_per_h: np.ndarray) -> np.ndarray:
        """Gamma(c): the reference cell's Ah throughput at a constant rate c until end of life [A h]."""
        return (self.end_of_life_loss_pct / self.loss_per_ah_z(rate_per_h)) ** (1.0 / self.ah_exponent)

    def life_used(self, current_a: np.ndarray, dt_s: np.ndarray, capacity_ah: float) -> float:
        """F = sum_k (|I_k| dt_k / 3600) (Q_ref / Q_b) / Gamma(|I_k| / Q_b): the pack's life used [-]."""
        amps = np.abs(np.asarray(current_a, dtype=float))
        cell_ah = amps * np.asarray(dt_s, dtype=float) / 3600.0 * (self.reference_cell_ah / capacity_ah)
        return float(np.sum(cell_ah / self.life_ah(amps / capacity_ah)))


LIFE_MODELS: dict[str, type[SeverityLife]] = {"severity": SeverityLife}
"""The battery life models a powertrain file's ``[battery.life]`` may name (``model = ...``)."""
