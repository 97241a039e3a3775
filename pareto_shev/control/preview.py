"""What the controller knows of the reference over its horizon (``controller.preview``).

The paper assumes the reference is known exactly ("Suppose the acceleration of the HEV can be accurately
predicted"); the other previews know the reference speed only up to now and predict the rest:

* :class:`ExactPreview`: the cycle's speeds and grades at t .. t + N;
* :class:`ConstantPreview`: the reference speed at t held over the horizon;
* :class:`DecayPreview`: the reference acceleration of the last step, a = (v_d(t) - v_d(t-1)) / dt (0 at t = 0),
  decaying with time constant tau: v_k = v_d(t) + a tau (1 - exp(-k dt / tau)), at least 0;
* :class:`NoisyPreview`: the cycle's speeds plus a seeded random walk, sigma sqrt(k dt) at lead k dt (sigma the
  error one second ahead), at least 0.

The grade the predictions carry is the cycle's at t, held (the exact and noisy previews: the cycle's). Only the
exact preview may plan on the cycle before the run (:meth:`Preview.planning_cycle`): with any other, the energy
set's price of charge and the start-stop MIQP's terminal value come from the powertrain, not from this cycle's DP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pareto_shev.config.parameters import ControllerSettings
from pareto_shev.model.cycles import Cycle


class Preview(Protocol):
    """What the controller is told of the reference at step t (module docstring)."""

    def window(self, cycle: Cycle, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """(speeds [m/s], grades [-]) at t .. t + horizon as the controller predicts them."""
        ...

    def planning_cycle(self, cycle: Cycle) -> Cycle | None:
        """The cycle a plan made before the run may read: the cycle itself where its future is known, else None."""
        ...


@dataclass(frozen=True)
class ExactPreview:
    """The cycle's reference over the horizon (the paper's assumption)."""

    def window(self, cycle: Cycle, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        return cycle.reference_window(t, horizon)

    def planning_cycle(self, cycle: Cycle) -> Cycle | None:
        return cycle


def _held_grade(cycle: Cycle, t: int, horizon: int) -> np.ndarray:
    return np.full(horizon + 1, cycle.grade[min(t, cycle.steps)])


@dataclass(frozen=True)
class ConstantPreview:
    """The reference speed now, held over the horizon."""

    def window(self, cycle: Cycle, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        now = cycle.speed_mps[min(t, cycle.steps)]
        return np.full(horizon + 1, now), _held_grade(cycle, t, horizon)

    def planning_cycle(self, cycle: Cycle) -> Cycle | None:
        return None


@dataclass(frozen=True)
class DecayPreview:
    """The last step's reference acceleration, decaying with ``decay_s`` [s]."""

    decay_s: float

    def window(self, cycle: Cycle, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        t = min(t, cycle.steps)
        v = cycle.speed_mps
        accel = (v[t] - v[t - 1]) / cycle.dt_s if t > 0 else 0.0
        lead = np.arange(horizon + 1) * cycle.dt_s
        speeds = v[t] + accel * self.decay_s * (1.0 - np.exp(-lead / self.decay_s))
        return np.maximum(speeds, 0.0), _held_grade(cycle, t, horizon)

    def planning_cycle(self, cycle: Cycle) -> Cycle | None:
        return None


@dataclass(frozen=True)
class NoisyPreview:
    """The cycle's reference plus a seeded random walk of ``noise_mps`` one second ahead."""

    noise_mps: float
    seed: int
    _walks: dict = field(default_factory=dict, compare=False, repr=False)

    def window(self, cycle: Cycle, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        speeds, grades = cycle.reference_window(t, horizon)
        walk = self._walk(cycle, horizon)[min(t, cycle.steps)]
        return np.maximum(speeds + walk, 0.0), grades

    def _walk(self, cycle: Cycle, horizon: int) -> np.ndarray:
        """The error at each step (rows) and lead (columns), drawn once per cycle and horizon from the seed."""
        key = (cycle.name, cycle.steps, horizon, cycle.dt_s)
        if key not in self._walks:
            rng = np.random.default_rng(self.seed)
            steps = self.noise_mps * math.sqrt(cycle.dt_s) * rng.standard_normal((cycle.steps + 1, horizon))
            self._walks[key] = np.concatenate((np.zeros((cycle.steps + 1, 1)), np.cumsum(steps, axis=1)), axis=1)
        return self._walks[key]

    def planning_cycle(self, cycle: Cycle) -> Cycle | None:
        return None


def preview_of(settings: ControllerSettings) -> Preview:
    """The preview ``controller.preview`` names, with its settings."""
    return {
        "exact": lambda: ExactPreview(),
        "constant": lambda: ConstantPreview(),
        "decay": lambda: DecayPreview(settings.preview_decay_s),
        "noisy": lambda: NoisyPreview(settings.preview_noise_mps, settings.preview_seed),
    }[settings.preview]()
