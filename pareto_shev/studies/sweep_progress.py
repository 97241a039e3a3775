"""One progress count over a sweep's whole budget: every run it may make, across grid, corners, rounds and refinement.

The executor reports each batch on its own (``done`` of that batch's ``total``); :class:`SweepProgress` turns
those into the sweep's count (runs finished or reused so far, of the runs the sweep may make) with the stage
beside it ("grid", "corners", "round 3", "refine"), so a user sees how much of the budget is done. An adaptive
sweep may stop before its budget: :meth:`finish` then closes the count at what was made, with the reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable

SweepProgressFn = Callable[[int, int, float, str], None]
"""Called as ``progress(done, total, eta_s, stage)``: runs finished or reused of the sweep's whole budget."""


class SweepProgress:
    """The sweep's count, fed by the executor's per-batch reports (see module docstring).

    Parameters
    ----------
    report : the user's callback (None: nothing is reported).
    total : the runs the sweep may make (its budget over every group).
    known : a callable giving how many runs have a record so far (finished or reused).
    """

    def __init__(self, report: SweepProgressFn | None, total: int, known: Callable[[], int]) -> None:
        self.report = report
        self.total = max(int(total), 1)
        self.known = known
        self.stage = ""
        self._started = time.perf_counter()
        self._executed = 0

    def enter(self, stage: str) -> None:
        """Name the stage the next batches belong to (shown with the next run that finishes: nothing is shown
        before the first run, so that an error before any run is one line alone)."""
        self.stage = stage

    def batch(self, done: int, total: int, eta_s: float) -> None:
        """The executor's report of one batch (``done`` runs of ``total`` run so far in it)."""
        self._executed += 1
        per_run = (time.perf_counter() - self._started) / self._executed
        self._show(per_run * max(self.total - self.known(), 0))

    def finish(self, why: str = "") -> None:
        """Close the count at the runs made (an adaptive sweep may stop before its budget)."""
        self.total = max(self.known(), 1)
        self.stage = why or "done"
        self._show(0.0)

    def _show(self, eta_s: float) -> None:
        if self.report is not None:
            done = min(self.known(), self.total)
            self.report(done, max(self.total, done), eta_s, self.stage)
