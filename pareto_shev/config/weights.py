"""Weight triples of the weighted-sum problem P2."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

from pareto_shev.config.checks import check_number
from pareto_shev.errors import ConfigError


@dataclass(frozen=True)
class Weights:
    """The weights (alpha1, alpha2, alpha3) of J_m, J_f and J_b, normalised to sum 1.

    The constructor accepts any non-negative triple that is not all zero and stores it
    divided by its sum, so ``Weights(0.33, 0.33, 0.33)`` is (1/3, 1/3, 1/3).

    Raises
    ------
    ConfigError
        If a weight is negative, not finite, or all three are zero.
    """

    alpha1: float
    alpha2: float
    alpha3: float

    def __post_init__(self) -> None:
        values = (self.alpha1, self.alpha2, self.alpha3)
        for i, value in enumerate(values, start=1):
            plain = float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else value
            check_number(f"weights.alpha{i}", plain, low=0.0)
        total = sum(values)
        if total <= 0:
            raise ConfigError(f"weights: at least one weight must be > 0, got {values!r}")
        for name, value in zip(("alpha1", "alpha2", "alpha3"), values):
            object.__setattr__(self, name, float(value) / total)

    @classmethod
    def parse(cls, text: str) -> Weights:
        """Parse ``"a1,a2,a3"`` (as given on the command line)."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 3:
            raise ConfigError(f"weights: expected three comma-separated numbers a1,a2,a3, got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"weights: expected three comma-separated numbers a1,a2,a3, got {text!r}") from None
        return cls(*values)

    def as_tuple(self) -> tuple[float, float, float]:
        """The normalised triple."""
        return (self.alpha1, self.alpha2, self.alpha3)

    def to_dict(self) -> dict[str, float]:
        return {"alpha1": self.alpha1, "alpha2": self.alpha2, "alpha3": self.alpha3}


def format_weights(a1: float, a2: float, a3: float) -> str:
    """A triple as text: two decimals, but two significant digits below 0.1.

    Small tracking weights matter (the fronts crowd at a1 = 0.001 to 0.03), and two decimals would
    print a1 = 0.0033 as 0.00, which reads as "no tracking at all".
    """

    def one(v: float) -> str:
        return f"{v:.2f}" if v == 0 or v >= 0.1 else f"{v:.2g}"

    return f"({one(a1)}, {one(a2)}, {one(a3)})"
