"""Named layouts of flat vectors: the horizon problem's decisions, the exact problem's parameters and decisions.

A solver sees one flat vector; the code that builds or reads it names its pieces. A :class:`VectorLayout` is
an ordered list of named segments, each of a given length, so that ``layout.slice("soc")`` or
``layout.index("floor_slack")`` replaces offset arithmetic (six blocks times N, the weights at four plus twice N
in the exact problem's parameters) and a new piece (an engine-on binary per step) is one more segment, not a
shift of every offset after it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

HORIZON_BLOCKS = ("u", "pb", "pe", "ev", "es", "soc")
"""The horizon problem's blocks of N entries each, in order: acceleration [m/s^2], battery power [kW], engine
power [kW] for k = 0..N-1; speed error [m/s], distance error [m], SOC for k = 1..N."""


@dataclass(frozen=True)
class VectorLayout:
    """Ordered named segments of a flat vector.

    Attributes
    ----------
    segments : (name, length) pairs, in order.
    """

    segments: tuple[tuple[str, int], ...]
    _offsets: dict[str, tuple[int, int]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        offsets, start = {}, 0
        for name, length in self.segments:
            if name in offsets:
                raise ValueError(f"layout: segment {name!r} appears twice")
            if length < 0:
                raise ValueError(f"layout: segment {name!r} has length {length}")
            offsets[name] = (start, start + int(length))
            start += int(length)
        object.__setattr__(self, "_offsets", offsets)

    @property
    def size(self) -> int:
        """The vector's length."""
        return sum(length for _, length in self.segments)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.segments)

    def __contains__(self, name: object) -> bool:
        return name in self._offsets

    def slice(self, name: str) -> slice:
        """Where segment ``name`` lies."""
        start, stop = self._offsets[name]
        return slice(start, stop)

    def index(self, name: str) -> np.ndarray:
        """The positions of segment ``name`` (an integer array)."""
        start, stop = self._offsets[name]
        return np.arange(start, stop)

    def position(self, name: str) -> int:
        """The position of a segment of length 1."""
        start, stop = self._offsets[name]
        if stop - start != 1:
            raise ValueError(f"layout: segment {name!r} has length {stop - start}, not 1")
        return start

    def slices(self, names: Sequence[str] | None = None) -> dict[str, slice]:
        """``{name: slice}`` of ``names`` (every segment by default)."""
        return {name: self.slice(name) for name in (self.names if names is None else names)}

    def after(self, name: str) -> np.ndarray:
        """The positions after segment ``name`` (the decisions an objective set adds after the horizon blocks)."""
        return np.arange(self._offsets[name][1], self.size)

    def split(self, vector: Any) -> dict[str, Any]:
        """``{name: vector[slice]}`` (numpy arrays, cvxpy and casadi expressions alike)."""
        return {name: vector[self.slice(name)] for name in self.names}

    def pack(self, values: Mapping[str, Any]) -> np.ndarray:
        """The flat vector of ``values`` (one entry per segment, each of its segment's length)."""
        parts = []
        for name, length in self.segments:
            part = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if part.size != length:
                raise ValueError(f"layout: {name} has {part.size} values, its segment {length}")
            parts.append(part)
        return np.concatenate(parts) if parts else np.zeros(0)


def horizon_layout(horizon: int, extras: Sequence[str] = ()) -> VectorLayout:
    """The horizon problem's decision vector: the :data:`HORIZON_BLOCKS` of ``horizon`` entries each, then the
    objective set's scalar decisions ``extras`` by name."""
    return VectorLayout(tuple((name, horizon) for name in HORIZON_BLOCKS) + tuple((name, 1) for name in extras))
