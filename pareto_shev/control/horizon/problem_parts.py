"""What an objective set builds its terms of the horizon QP from (``control.horizon.horizon_problem`` builds the
rest)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.horizon.layout import VectorLayout
from pareto_shev.model.components.step_blocks import StepBlock
from pareto_shev.model.powertrain import Powertrain


@dataclass
class ProblemParts:
    """What an objective set builds its terms from (``control.objective_sets``)."""

    z: Any
    layout: VectorLayout
    """The decision vector's named segments (``control.horizon.layout.horizon_layout``)."""
    n: int
    blocks: dict[str, Any]
    p: dict[StepBlock, Any]
    """The Parameters of the step values (``control.horizon.step_layout``), by block."""
    scenario: Scenario
    pt: Powertrain
    wheel_line: Any  # a0 + au u + av ev: the drivetrain's motoring line in the linearised wheel power [kW]

    def quadratic(self, terms: list[tuple[np.ndarray, float, float, float]]) -> Any:
        """sum over terms of weight * sum_k (scale z[i_k] + offset)^2, without the constant part, as z'H z + g'z
        with constant H, g: quad_form of the bare Variable keeps cvxpy from adding auxiliary variables, so the
        solver's x is z itself (the fast backend needs it)."""
        import cvxpy as cp

        size = self.layout.size
        h = np.zeros((size, size))
        g = np.zeros(size)
        for index, weight, scale, offset in terms:
            h[index, index] += weight * scale * scale
            g[index] += 2.0 * weight * scale * offset
        return cp.quad_form(self.z, h, assume_PSD=True) + g @ self.z

    def per_step_square(self, weights: Any, block: str) -> Any:
        """weights @ block^2 for a Parameter vector of weights, on the bare Variable (no auxiliaries)."""
        import cvxpy as cp

        return weights @ cp.square(self.z)[self.layout.slice(block)]

    def index(self, name: str) -> np.ndarray:
        """The positions of a named segment of the decision vector."""
        return self.layout.index(name)
