"""Adaptive refinement of a sweep: new weights where a front has its largest gaps.

Each round takes, in every group, the two neighbours on the admissible front of P1 (normalised to
[0, 1] by the front's extremes) with the largest gap, and proposes the triple midway between
their nominal weights (a simple variant of the adaptive weighted sum of Kim and de Weck 2005).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule, admissible_mask
from pareto_shev.analysis.fronts import front_objectives
from pareto_shev.analysis.pareto import is_nondominated, normalise
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.studies.runner import RunSpec


def _key(group: int, cycle: str, w: Weights) -> tuple:
    return (group, cycle, tuple(round(a, 9) for a in w.as_tuple()))


def midpoint_candidates(
    bases: list[tuple[int, Scenario]],
    specs: list[RunSpec],
    records: dict[str, dict[str, Any]],
    count: int,
    make: Callable[[int, Scenario, Weights], RunSpec],
    rule: AdmissibleRule | None = None,
) -> list[RunSpec]:
    """Up to ``count`` new specs (one per group per round), the largest normalised gaps first.

    ``make(group, base_scenario, nominal_weights)`` builds the spec of a proposed triple. Only the
    admissible runs (``rule``) form the fronts, on P1 of each group's objective set.
    """
    rule = rule or AdmissibleRule()
    seen = {_key(s.group, s.cycle, s.nominal) for s in specs}
    candidates: list[tuple[float, RunSpec]] = []
    for g, sc in bases:
        rows = [(s, records.get(s.run_id, {})) for s in specs if s.group == g and s.cycle == sc.cycle]
        rows = [(s, r) for s, r in rows if r.get("status") == "ok"]
        if len(rows) < 2:
            continue
        frame = pd.DataFrame([r for _, r in rows])
        keep = admissible_mask(frame, rule)
        rows = [row for row, k in zip(rows, keep) if k]
        if len(rows) < 2:
            continue
        x, y = front_objectives(frame)
        pts = np.array([[r[x], r[y]] for _, r in rows], dtype=float)
        front = np.flatnonzero(is_nondominated(pts))
        if len(front) < 2:
            continue
        order = front[np.argsort(pts[front, 0])]
        zs = normalise(pts[order])
        gaps = np.linalg.norm(np.diff(zs, axis=0), axis=1)
        for i in np.argsort(-gaps):
            a, b = rows[order[i]][0].nominal, rows[order[i + 1]][0].nominal
            mid = Weights(*((x + y) / 2 for x, y in zip(a.as_tuple(), b.as_tuple())))
            key = _key(g, sc.cycle, mid)
            if key in seen:
                continue
            seen.add(key)
            candidates.append((float(gaps[i]), make(g, sc, mid)))
            break  # one per group per round: the gaps move once it has run
    candidates.sort(key=lambda c: -c[0])
    return [spec for _, spec in candidates[:count]]
