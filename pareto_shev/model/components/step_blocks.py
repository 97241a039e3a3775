"""The controller's horizon-problem step values as declared blocks: what a component contributes to the QP each step.

The horizon QP (``control.horizon``) is compiled once per case; what changes from step to step (the measured state,
the linearisation of the drivetrain, the battery and the fuel curve, the weights, the engine's bound) is one flat
parameter vector. Each contributor declares the blocks it fills as :class:`StepBlock` constants (name, whether one
value or one per horizon step, unit, meaning, whether it enters the cost's quadratic part) and fills and reads them
through one :class:`StepValues`, keyed by the block objects themselves (not by text): the horizon problem
(``control.horizon.step_layout``) owns the common blocks and the order, the objective set, the genset's fuel model
and the engine rule add their own. A solver reads :attr:`StepValues.theta`, the parameters in the compiled order
with a trailing 1.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class StepBlock:
    """One named block of the horizon problem's step values (compared and hashed by identity: one object a block).

    Attributes
    ----------
    name : the Parameter's name in the compiled problem (and in a copy written out for a check).
    per_step : True for one value per horizon step (N), False for one value.
    unit : its unit.
    meaning : what it holds.
    weight : whether it enters the quadratic part of the cost (a non-negative Parameter).
    parameter : False for a value a contributor reads but the QP does not (the plan's current).
    """

    name: str
    per_step: bool
    unit: str
    meaning: str
    weight: bool = False
    parameter: bool = True

    def shape(self, horizon: int) -> tuple[int, ...]:
        """Its shape for a horizon of ``horizon`` steps."""
        return (horizon,) if self.per_step else ()

    def size(self, horizon: int) -> int:
        return horizon if self.per_step else 1


class StepValues:
    """The values of a horizon problem's declared blocks, in one buffer (see module docstring).

    ``values[block]`` is a float for a one-value block and a read-only view of the buffer for a per-step one (so
    a value read stays what the buffer holds: write a block by assigning it, never in place); ``values[block] = x``
    copies ``x`` in. Every block starts at 0.

    Parameters
    ----------
    blocks
        The blocks, the QP's parameters in their compiled order first; a block appears once.
    horizon
        The number of horizon steps N.
    """

    __slots__ = ("blocks", "horizon", "theta", "_buffer", "_where", "_views")

    def __init__(self, blocks: Sequence[StepBlock], horizon: int) -> None:
        blocks = tuple(blocks)
        if len({b.name for b in blocks}) != len(blocks):
            raise ValueError(f"step values: a block appears twice in {[b.name for b in blocks]}")
        params = [b for b in blocks if b.parameter]
        if [b for b in blocks if b.parameter] != list(blocks[: len(params)]):
            raise ValueError("step values: the QP's parameters come before the other blocks")
        n_theta = sum(b.size(horizon) for b in params)
        self.blocks = blocks
        self.horizon = horizon
        self._buffer = np.zeros(n_theta + 1 + sum(b.size(horizon) for b in blocks[len(params) :]))
        self._buffer[n_theta] = 1.0
        self.theta = self._buffer[: n_theta + 1]
        """The parameters in their compiled order, then 1 (the solver's parameter vector; a view: read, never
        written by a solver)."""
        self._where: dict[StepBlock, int | slice] = {}
        self._views: dict[StepBlock, np.ndarray] = {}  # read-only views of the per-step blocks, made on first read
        offset = 0
        for i, block in enumerate(blocks):
            if i == len(params):
                offset += 1  # the trailing 1 of theta
            size = block.size(horizon)
            self._where[block] = slice(offset, offset + size) if block.per_step else offset
            offset += size

    def __getitem__(self, block: StepBlock) -> np.ndarray | float:
        view = self._views.get(block)
        if view is not None:
            return view
        where = self._where[block]
        if isinstance(where, slice):
            view = self._buffer[where]
            view.flags.writeable = False
            self._views[block] = view
            return view
        return float(self._buffer[where])

    def __setitem__(self, block: StepBlock, value: np.ndarray | float) -> None:
        self._buffer[self._where[block]] = value

    def parameters(self) -> Iterable[StepBlock]:
        """The blocks that are QP parameters, in their compiled order."""
        return (b for b in self.blocks if b.parameter)

    def copy(self) -> StepValues:
        """An independent copy (for a check to solve the same problem again; the layout shared, not rebuilt)."""
        out = object.__new__(StepValues)
        out.blocks, out.horizon, out._where, out._views = self.blocks, self.horizon, self._where, {}
        out._buffer = self._buffer.copy()
        out.theta = out._buffer[: self.theta.size]
        return out

    def as_table(self) -> dict[str, np.ndarray]:
        """``{block name: a copy of its values}`` (for writing out or printing; nothing in the package reads it
        back by name)."""
        return {b.name: np.array(self[b], copy=True) for b in self.blocks}
