"""Adaptive placement of new weights where a front has its largest gaps.

Every round takes, in every group, the neighbours on the admissible front of P1 (normalised to
[0, 1] by the front's extremes) with the largest gaps, and proposes a triple between their nominal
weights, by one of three rules:

* ``midpoint``: the arithmetic mean of the two triples (a simple variant of the adaptive weighted
  sum of Kim and de Weck 2005, without its extra equality constraints);
* ``log_midpoint``: the geometric mean per coordinate (a coordinate of 0 counts as 1e-3 when the
  other is not 0), renormalised: fronts of P2 crowd at small a1, so weights spread in log space;
* ``chord_normal``: NISE (Cohon 1979): the weighted sum lambda z1 + (1 - lambda) z2 of the
  normalised objectives for which both neighbours tie, lambda = |dz2| / (|dz1| + |dz2|), mapped to
  the tracking weight through the objectives' ranges (a1 ~ lambda / range1 against
  (1 - lambda) / range2), the rest split between a2 and a3 as in the neighbours.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule, admissible_mask
from pareto_shev.analysis.fronts import front_objectives, normalised_hypervolume
from pareto_shev.analysis.pareto import is_nondominated, normalise
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.studies.runner import RunSpec

LOG_FLOOR = 1e-3
SAME_WEIGHTS_REL = 0.01
"""Neighbours whose weights agree within 1 % in every coordinate bound a jump of the front, not a gap:
the front is discontinuous in the weights there (two behaviours meet), and splitting it again only
repeats the jump (the energy set on UDDS spent 30 of 80 runs bisecting one), so such a gap is skipped."""


def _key(group: int, cycle: str, w: Weights) -> tuple:
    return (group, cycle, tuple(round(a, 9) for a in w.as_tuple()))


def _between(rule: str, a: Weights, b: Weights, za: np.ndarray, zb: np.ndarray, span: np.ndarray) -> Weights:
    x, y = np.array(a.as_tuple()), np.array(b.as_tuple())
    if rule == "midpoint":
        return Weights(*((x + y) / 2))
    if rule == "log_midpoint":
        both_zero = (x == 0) & (y == 0)
        mid = np.where(both_zero, 0.0, np.sqrt(np.maximum(x, LOG_FLOOR) * np.maximum(y, LOG_FLOOR)))
        return Weights(*(mid / mid.sum()))
    d1, d2 = abs(zb[0] - za[0]), abs(zb[1] - za[1])
    lam = d2 / (d1 + d2) if d1 + d2 > 0 else 0.5
    w1, w2 = lam / span[0], (1 - lam) / span[1]
    a1 = w1 / (w1 + w2)
    rest = x[1:] + y[1:]
    share = rest / rest.sum() if rest.sum() > 0 else np.array([0.5, 0.5])
    return Weights(a1, (1 - a1) * share[0], (1 - a1) * share[1])


def _same_weights(a: Weights, b: Weights) -> bool:
    x, y = np.array(a.as_tuple()), np.array(b.as_tuple())
    return bool(np.all(np.abs(x - y) <= SAME_WEIGHTS_REL * np.maximum(np.maximum(x, y), LOG_FLOOR)))


def front_gaps(rows: list[tuple[RunSpec, dict[str, Any]]], rule: AdmissibleRule) -> dict[str, Any] | None:
    """The admissible front of one group's ok runs: its points in order, normalised gaps and hypervolume."""
    rows = [(s, r) for s, r in rows if r.get("status") == "ok"]
    if len(rows) < 2:
        return None
    frame = pd.DataFrame([r for _, r in rows])
    keep = admissible_mask(frame, rule)
    rows = [row for row, k in zip(rows, keep) if k]
    if len(rows) < 2:
        return None
    x, y = front_objectives(frame)
    pts = np.array([[r[x], r[y]] for _, r in rows], dtype=float)
    front = np.flatnonzero(is_nondominated(pts))
    if len(front) < 2:
        return None
    order = front[np.argsort(pts[front, 0])]
    z = normalise(pts[order])
    span = np.ptp(pts[order], axis=0)
    span = np.where(span > 0, span, 1.0)
    return {
        "specs": [rows[i][0] for i in order],
        "z": z,
        "span": span,
        "gaps": np.linalg.norm(np.diff(z, axis=0), axis=1),
        "hypervolume": normalised_hypervolume(pts[order]),
    }


def propose(
    bases: list[tuple[int, Scenario]],
    specs: list[RunSpec],
    records: dict[str, dict[str, Any]],
    make: Callable[[int, Scenario, Weights], RunSpec],
    *,
    rule: str = "midpoint",
    admissible: AdmissibleRule | None = None,
    per_group: int = 1,
    groups: set[int | tuple[int, str]] | None = None,
    fronts: dict[tuple[int, str], dict[str, Any] | None] | None = None,
) -> list[tuple[float, RunSpec]]:
    """(gap, spec) proposals, up to ``per_group`` per group (``groups``: only these), largest gaps first.

    ``fronts``: the groups' :func:`front_gaps` when the caller has them for these specs and records.
    """
    admissible = admissible or AdmissibleRule()
    seen = {_key(s.group, s.cycle, s.nominal) for s in specs}
    out: list[tuple[float, RunSpec]] = []
    for g, sc in bases:
        if groups is not None and (g, sc.cycle) not in groups:
            continue
        if fronts is not None and (g, sc.cycle) in fronts:
            front = fronts[(g, sc.cycle)]
        else:
            rows = [(s, records.get(s.run_id, {})) for s in specs if s.group == g and s.cycle == sc.cycle]
            front = front_gaps(rows, admissible)
        if front is None:
            continue
        taken = 0
        for i in np.argsort(-front["gaps"]):
            if taken >= per_group or not math.isfinite(front["gaps"][i]):
                break
            a, b = front["specs"][i].nominal, front["specs"][i + 1].nominal
            if _same_weights(a, b):
                continue
            w = _between(rule, a, b, front["z"][i], front["z"][i + 1], front["span"])
            key = _key(g, sc.cycle, w)
            if key in seen:
                continue
            seen.add(key)
            out.append((float(front["gaps"][i]), make(g, sc, w)))
            taken += 1
    out.sort(key=lambda c: -c[0])
    return out


def midpoint_candidates(
    bases: list[tuple[int, Scenario]],
    specs: list[RunSpec],
    records: dict[str, dict[str, Any]],
    count: int,
    make: Callable[[int, Scenario, Weights], RunSpec],
    rule: AdmissibleRule | None = None,
) -> list[RunSpec]:
    """Up to ``count`` midpoint proposals, one per group per round (``--refine``)."""
    return [s for _, s in propose(bases, specs, records, make, rule="midpoint", admissible=rule)[:count]]
