"""When a group of an adaptive sweep stops, as rule objects (in the spirit of pymoo's termination criteria).

Each rule looks at one group's :class:`GroupProgress` after a round and gives the reason it stops, or None;
:class:`StopIfAny` stops at the first rule that does, in order. ``AdaptivePlan`` (``studies.sweep_definition``)
makes the plan's rules: its budget, its largest-gap bound and its patience for rounds of small hypervolume
gain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class GroupProgress:
    """One group's state after a round: its runs, the largest normalised gap of its fronts, and how many rounds in
    a row gained less hypervolume than the plan asks."""

    runs: int
    largest_gap: float
    stale_rounds: int


class StopRule(Protocol):
    def reason(self, progress: GroupProgress) -> str | None: ...


@dataclass(frozen=True)
class BudgetSpent:
    budget: int

    def reason(self, progress: GroupProgress) -> str | None:
        return f"budget of {self.budget} runs" if progress.runs >= self.budget else None


@dataclass(frozen=True)
class GapsClosed:
    max_gap: float

    def reason(self, progress: GroupProgress) -> str | None:
        if progress.largest_gap < self.max_gap:
            return f"largest normalised gap {progress.largest_gap:.4f} < max_gap {self.max_gap}"
        return None


@dataclass(frozen=True)
class NoGain:
    min_hv_gain: float
    patience: int

    def reason(self, progress: GroupProgress) -> str | None:
        if progress.stale_rounds >= self.patience:
            return f"hypervolume gain < {self.min_hv_gain} for {self.patience} rounds"
        return None


@dataclass(frozen=True)
class StopIfAny:
    rules: tuple[StopRule, ...]

    def reason(self, progress: GroupProgress) -> str | None:
        for rule in self.rules:
            why = rule.reason(progress)
            if why is not None:
                return why
        return None
