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
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pareto_shev.config.checks import check_number, check_positive
from pareto_shev.errors import ConfigError

CASADI_ABS_SMOOTHING_A = 0.01
"""The smoothing of |I| in the exact problem's wear [A]."""

GAS_CONSTANT_J_PER_MOL_K = 8.314
"""R as Wang et al. use it [J/(mol K)]."""


@runtime_checkable
class BatteryLife(Protocol):
    """A model of the share of a pack's life a drive uses."""

    def life_used(self, current_a: np.ndarray, dt_s: np.ndarray, capacity_ah: float) -> float:
        """The fraction of the pack's life used by currents ``current_a`` [A] held over ``dt_s`` [s] each, for a
        pack of ``capacity_ah`` [A h]."""
        ...

    def step_wear(self, current_a: np.ndarray, dt_s: float, capacity_ah: float) -> np.ndarray:
        """The fraction of life each step uses, current ``current_a`` [A] held ``dt_s`` [s]: psi(|I|), with
        :meth:`life_used` their sum."""
        ...

    def step_wear_slope(self, current_a: np.ndarray, dt_s: float, capacity_ah: float) -> np.ndarray:
        """d psi / d|I| at ``current_a`` [1/A]."""
        ...

    def casadi_step_wear(self, ca: Any, current_a: Any, dt_s: float, capacity_ah: float) -> Any:
        """:meth:`step_wear` as a casadi expression (the exact problem's)."""
        ...

    def kernel_terms(self, price: float, dt_s: float, capacity_ah: float) -> tuple:
        """``price`` times :meth:`step_wear` as the compiled DP's numbers (``control.dp.soc_dp_kernels.step_wear``)."""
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

    def step_wear(self, current_a: np.ndarray, dt_s: float, capacity_ah: float) -> np.ndarray:
        """psi(|I|) = (|I| dt / 3600) (Q_ref / Q_b) / Gamma(|I| / Q_b): each step's share of the life [-]."""
        amps = np.abs(np.asarray(current_a, dtype=float))
        return amps * dt_s / 3600.0 * (self.reference_cell_ah / capacity_ah) / self.life_ah(amps / capacity_ah)

    def step_wear_slope(self, current_a: np.ndarray, dt_s: float, capacity_ah: float) -> np.ndarray:
        """d psi / d|I| [1/A]: psi (1/|I| + (1/z)(B'(c)/B(c) + k_c/(R T)) / Q_b), B' the slope of B's segment (0
        outside its points); at |I| = 0 the limit psi/|I|."""
        amps = np.abs(np.asarray(current_a, dtype=float))
        c = amps / capacity_ah
        per_amp = dt_s / 3600.0 * (self.reference_cell_ah / capacity_ah) / self.life_ah(c)  # psi / |I|
        rates, b = np.asarray(self.rate_points_per_h), np.asarray(self.b_factor)
        segment = np.clip(np.searchsorted(rates, c, side="right") - 1, 0, max(rates.size - 2, 0))
        slope_b = np.zeros_like(c)
        if rates.size > 1:
            inside = (c > rates[0]) & (c < rates[-1])
            slope_b = np.where(inside, (b[segment + 1] - b[segment]) / (rates[segment + 1] - rates[segment]), 0.0)
        rt = GAS_CONSTANT_J_PER_MOL_K * self.temperature_k
        log_slope = (slope_b / self.b_at(c) + self.rate_coeff_j_per_mol / rt) / self.ah_exponent  # d ln(1/Gamma)/dc
        return per_amp * (1.0 + c * log_slope)

    def kernel_terms(self, price: float, dt_s: float, capacity_ah: float) -> tuple:
        """(price, rates, B, E_a, k_c, R T, 1/z, dt Q_ref / (3600 Q_b), Q_eol, Q_b): the compiled DP's wear
        (``control.dp.soc_dp_kernels.step_wear``), ``price`` in grams per unit of life."""
        return (
            float(price),
            np.asarray(self.rate_points_per_h, dtype=float),
            np.asarray(self.b_factor, dtype=float),
            float(self.activation_j_per_mol),
            float(self.rate_coeff_j_per_mol),
            GAS_CONSTANT_J_PER_MOL_K * self.temperature_k,
            1.0 / self.ah_exponent,
            dt_s / 3600.0 * self.reference_cell_ah / capacity_ah,
            float(self.end_of_life_loss_pct),
            float(capacity_ah),
        )

    def casadi_step_wear(self, ca: Any, current_a: Any, dt_s: float, capacity_ah: float) -> Any:
        """:meth:`step_wear` in casadi: B(c) as a sum of hinges (the same piecewise-linear function as ``np.interp``
        between and beyond its points), |I| as sqrt(I^2 + e^2) - e with e = ``CASADI_ABS_SMOOTHING_A`` (IPOPT needs
        a derivative at zero current; the wear differs by less than e psi')."""
        amps = ca.sqrt(current_a * current_a + CASADI_ABS_SMOOTHING_A**2) - CASADI_ABS_SMOOTHING_A
        c = amps / capacity_ah
        rates, b = self.rate_points_per_h, self.b_factor
        b_c = b[0]
        for j in range(len(rates) - 1):  # segment j's slope from its start, clamped at both ends
            slope = (b[j + 1] - b[j]) / (rates[j + 1] - rates[j])
            b_c = b_c + slope * (ca.fmin(ca.fmax(c, rates[j]), rates[j + 1]) - rates[j])
        rt = GAS_CONSTANT_J_PER_MOL_K * self.temperature_k
        loss = b_c * ca.exp((-self.activation_j_per_mol + self.rate_coeff_j_per_mol * c) / rt)
        inv_life = (loss / self.end_of_life_loss_pct) ** (1.0 / self.ah_exponent)
        return amps * dt_s / 3600.0 * (self.reference_cell_ah / capacity_ah) * inv_life


LIFE_MODELS: dict[str, type[SeverityLife]] = {"severity": SeverityLife}
"""The battery life models a powertrain file's ``[battery.life]`` may name (``model = ...``)."""
