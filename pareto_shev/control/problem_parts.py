"""What an objective set builds its terms of the horizon QP from (``control.horizon_problem`` builds the rest)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.model.powertrain import Powertrain

BLOCKS = ("u", "pb", "pe", "ev", "es", "soc")
"""The decision vector's blocks of N entries each, in order (an objective set may add decisions after them)."""


@dataclass
class ProblemParts:
    """What an objective set builds its terms from (``control.objective_sets``)."""

    z: Any
    size: int
    n: int
    idx: dict[str, np.ndarray]
    blocks: dict[str, Any]
    p: dict[str, Any]
    scenario: Scenario
    pt: Powertrain
    wheel_line: Any  # a0 + au u + av ev: the drivetrain's motoring line in the linearised wheel power [kW]

    def quadratic(self, terms: list[tuple[np.ndarray, float, float, float]]) -> Any:
        """sum over terms of weight * sum_k (scale z[i_k] + offset)^2, without the constant part, as z'H z + g'z
        with constant H, g: quad_form of the bare Variable keeps cvxpy from adding auxiliary variables, so the
        solver's x is z itself (the fast backend needs it)."""
        import cvxpy as cp

        h = np.zeros((self.size, self.size))
        g = np.zeros(self.size)
        for index, weight, scale, offset in terms:
            h[index, index] += weight * scale * scale
            g[index] += 2.0 * weight * scale * offset
        return cp.quad_form(self.z, h, assume_PSD=True) + g @ self.z

    def per_step_square(self, weights: Any, block: str) -> Any:
        """weights @ block^2 for a Parameter vector of weights, on the bare Variable (no auxiliaries)."""
        import cvxpy as cp

        i = BLOCKS.index(block)
        return weights @ cp.square(self.z)[i * self.n : (i + 1) * self.n]
