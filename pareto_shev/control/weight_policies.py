"""Weight policies: the weights in force at each step. A fixed triple, or the logistic schedule
(after Shen, Shi and Buckham, IEEE TCST 2018).

At every step the tracking weight is recomputed from the measured tracking error::

    e(t)  = q_s (s(t) - s_d(t))^2 + q_v (v(t) - v_d(t))^2          [the stage cost of J_m's error part]
    a1(t) = a_lo + (a_hi - a_lo) / (1 + exp(-k (e(t) - e0)))
    a2(t) = (1 - a1(t)) r,   a3(t) = (1 - a1(t)) (1 - r)

with q_s, q_v the controller's Q (so e is in the units of J_m per step: m^2 + (m/s)^2 with Q = I).
When the vehicle falls behind, tracking takes priority; when it tracks well, a1 tends to its value
at e = 0. Shen's form is a_lo = 0, a_hi = 1, e0 = 0: a1 = 1/(1 + exp(-k e)), equal to 1/2 at e = 0.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.weights import Weights
from pareto_shev.errors import ConfigError


class WeightPolicy(Protocol):
    """Something that gives the weights in force at step t (a fixed triple or a schedule)."""

    def weights_at(self, t: int, observation: Any) -> Weights: ...


@dataclass(frozen=True)
class FixedWeights:
    """The same weights at every step."""

    weights: Weights

    def weights_at(self, t: int, observation: Any) -> Weights:
        return self.weights


@dataclass(frozen=True, kw_only=True)
class LogisticSchedule:
    """Parameters of the logistic schedule (see module docstring).

    Attributes
    ----------
    steepness : k [1 / (m^2 + (m/s)^2)], >= 0.
    midpoint : e0, the error at which a1 is halfway between a_lo and a_hi [same unit as e].
    alpha1_low, alpha1_high : a_lo <= a_hi in [0, 1].
    fuel_share : r in [0, 1], the fuel objective's share of the remaining weight 1 - a1.
    q_position_per_m2, q_speed_per_mps2 : the Q weighting used for e (the controller's, by default).
    """

    steepness: float = 1.0
    midpoint: float = 0.0
    alpha1_low: float = 0.0
    alpha1_high: float = 1.0
    fuel_share: float = 0.5
    q_position_per_m2: float = 1.0
    q_speed_per_mps2: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "steepness",
            "midpoint",
            "alpha1_low",
            "alpha1_high",
            "fuel_share",
            "q_position_per_m2",
            "q_speed_per_mps2",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ConfigError(f"schedule.{name}: must be a finite number, got {v!r}")
        if self.steepness < 0:
            raise ConfigError(f"schedule.steepness: must be >= 0, got {self.steepness!r}")
        for name in ("alpha1_low", "alpha1_high", "fuel_share"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"schedule.{name}: must lie in [0, 1], got {getattr(self, name)!r}")
        if self.alpha1_low > self.alpha1_high:
            raise ConfigError(
                f"schedule.alpha1_low: must be <= alpha1_high, got {self.alpha1_low!r} > {self.alpha1_high!r}"
            )
        if self.q_position_per_m2 < 0 or self.q_speed_per_mps2 < 0:
            raise ConfigError("schedule.q_position_per_m2: the Q weights must be >= 0")

    @classmethod
    def shen(cls, steepness: float, fuel_share: float = 0.5) -> LogisticSchedule:
        """Shen et al.'s form: a1 = 1 / (1 + exp(-k e))."""
        return cls(steepness=steepness, midpoint=0.0, alpha1_low=0.0, alpha1_high=1.0, fuel_share=fuel_share)

    def error(self, position_error_m: float, speed_error_mps: float) -> float:
        """e = q_s es^2 + q_v ev^2."""
        return self.q_position_per_m2 * position_error_m**2 + self.q_speed_per_mps2 * speed_error_mps**2

    def alpha1(self, error: float | np.ndarray) -> float | np.ndarray:
        """a1 as a function of e (vectorised, overflow-safe)."""
        x = -self.steepness * (np.asarray(error, dtype=float) - self.midpoint)
        sig = np.where(x >= 0, np.exp(-np.abs(x)) / (1 + np.exp(-np.abs(x))), 1 / (1 + np.exp(-np.abs(x))))
        out = self.alpha1_low + (self.alpha1_high - self.alpha1_low) * sig
        return float(out) if np.ndim(out) == 0 else out

    def weights_for_error(self, error: float) -> Weights:
        a1 = float(self.alpha1(error))
        rest = 1.0 - a1
        if rest <= 0:
            return Weights(1.0, 0.0, 0.0)
        return Weights(a1, rest * self.fuel_share, rest * (1.0 - self.fuel_share))

    def weights_at(self, t: int, observation) -> Weights:
        """The closed loop's WeightPolicy interface: weights from the measured tracking error."""
        ev = observation.speed_mps - observation.ref_speed_mps[0]
        return self.weights_for_error(self.error(observation.position_error_m, ev))

    def to_dict(self) -> dict[str, float]:
        return {
            "steepness": self.steepness,
            "midpoint": self.midpoint,
            "alpha1_low": self.alpha1_low,
            "alpha1_high": self.alpha1_high,
            "fuel_share": self.fuel_share,
            "q_position_per_m2": self.q_position_per_m2,
            "q_speed_per_mps2": self.q_speed_per_mps2,
        }
