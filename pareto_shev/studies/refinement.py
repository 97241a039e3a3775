"""Adaptive placement of new weights where a front has its largest gaps.

Every round takes, in every group, the neighbours on the admissible front of P1 (normalised to
[0, 1] by the front's extremes) with the largest gaps, and proposes a triple between their nominal
weights, by one of three rules:

* ``midpoint``: the arithmetic mean of the two triples (a simple variant of the adaptive weighted
  sum of Kim and de Weck 2005, without its extra equality constraints);
* ``log_midpoint``: the midpoint in the coordinates (log a1, fuel share a2 / (a2 + a3)) the tuner
  also searches: the geometric mean of the tracking weights (0 counts as 1e-3 when the other is
  not 0) and the mean of the fuel shares, since fronts of P2 crowd at small a1. (A geometric mean
  per coordinate, renormalised, is not this: between (0.01, 0.99, 0) and (0.01, 0, 0.99) it gives
  (0.14, 0.43, 0.43), fourteen times the tracking weight of both neighbours.)
* ``chord_normal``: NISE (Cohon 1979): the weighted sum lambda z1 + (1 - lambda) z2 of the
  normalised objectives for which both neighbours tie, lambda = |dz2| / (|dz1| + |dz2|), mapped to
  the tracking weight through the objectives' ranges (a1 ~ lambda / range1 against
  (1 - lambda) / range2), the rest split between a2 and a3 as in the neighbours.

A front is refined in the plane ``refine_on`` names: ``P1`` (the objective set's own P1: (J1, J2)
or (J1, fuel_equivalent_g)), ``physical`` (RMS speed error, fuel_equivalent_g: the plane the user
reads) or ``both`` (the largest gaps of either, each front normalised by its own extremes).

Refinement between neighbours never leaves the start design's extent, so the front's economical
end (its admissible run with the worst tracking) is also extended: a triple with the end's tracking
weight divided by ``EXTEND_FACTOR`` (fuel and SOC weights in the end's proportion), down to
``LOG_FLOOR``, ranked before every gap. An extension that comes back inadmissible or dominated
leaves the end where it is, so the same triple is proposed again, found already run, and the
extension stops by itself.

A midpoint between two points of one edge (a2 = 0 or a3 = 0) stays on that edge, and the fronts
lie just off the edges, so such a gap is first split off the edge (fuel share ``OFF_EDGE_SHARE``
from it, same tracking weight); if that run does not join the front, the gap stays, its off-edge
triple is found already run, and the on-edge midpoint follows (as with the extension).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule, admissible_mask
from pareto_shev.analysis.fronts import HV_REFERENCE, PHYSICAL_OBJECTIVES, front_objectives, normalised_hypervolume
from pareto_shev.analysis.pareto import hypervolume, is_nondominated, normalise
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.studies.runner import RunSpec
from pareto_shev.studies.sweep_definition import REFINE_PLANES

LOG_FLOOR = 1e-3
EXTEND_FACTOR = 3.0
OFF_EDGE_SHARE = 0.1
"""Fuel share (or 1 - share) of the triple proposed off an edge; fronts lie just off the edges (UDDS,
paper set: shares 0.005-0.1; HWFET, energy set: 0.05-0.15), so 0.1 (0.05 measured slightly worse)."""
SAME_WEIGHTS_REL = 0.01
"""Neighbours whose weights agree within 1 % in every coordinate bound a jump of the front, not a gap:
the front is discontinuous in the weights there (two behaviours meet), and splitting it again only
repeats the jump (the energy set on UDDS spent 30 of 80 runs bisecting one), so such a gap is skipped."""


def _key(group: int, cycle: str, w: Weights) -> tuple:
    return (group, cycle, tuple(round(a, 9) for a in w.as_tuple()))


def _share(w: Weights) -> float | None:
    """The fuel share a2 / (a2 + a3) of a triple (None at the tracking vertex)."""
    rest = w.alpha2 + w.alpha3
    return w.alpha2 / rest if rest > 0 else None


def _between(rule: str, a: Weights, b: Weights, za: np.ndarray, zb: np.ndarray, span: np.ndarray) -> Weights:
    x, y = np.array(a.as_tuple()), np.array(b.as_tuple())
    if rule == "midpoint":
        return Weights(*((x + y) / 2))
    if rule == "log_midpoint":
        a1 = math.sqrt(max(x[0], LOG_FLOOR) * max(y[0], LOG_FLOOR)) if x[0] + y[0] > 0 else 0.0
        shares = [r for r in (_share(a), _share(b)) if r is not None]
        r = sum(shares) / len(shares) if shares else 0.5
        return Weights(a1, (1 - a1) * r, (1 - a1) * (1 - r))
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


def _extension(a: Weights) -> Weights | None:
    """The end's triple with its tracking weight divided by EXTEND_FACTOR (None at LOG_FLOOR)."""
    if a.alpha1 <= LOG_FLOOR * (1 + 1e-9) or a.alpha1 >= 1.0:
        return None
    a1 = max(a.alpha1 / EXTEND_FACTOR, LOG_FLOOR)
    rest = a.alpha2 + a.alpha3
    return Weights(a1, (1 - a1) * a.alpha2 / rest, (1 - a1) * a.alpha3 / rest)


def front_gaps(
    rows: list[tuple[RunSpec, dict[str, Any]]], rule: AdmissibleRule, objectives: tuple[str, str] | None = None
) -> dict[str, Any] | None:
    """The admissible front of one group's ok runs: its points in order, normalised gaps and hypervolume.

    ``objectives``: the plane (default: the group's P1, ``analysis.fronts.front_objectives``).
    """
    rows = [(s, r) for s, r in rows if r.get("status") == "ok"]
    if len(rows) < 2:
        return None
    frame = pd.DataFrame([r for _, r in rows])
    keep = admissible_mask(frame, rule)
    rows = [row for row, k in zip(rows, keep) if k]
    if len(rows) < 2:
        return None
    x, y = objectives or front_objectives(frame)
    pts = np.array([[r.get(x, math.nan), r.get(y, math.nan)] for _, r in rows], dtype=float)
    pts[~np.isfinite(pts).all(axis=1)] = np.nan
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
        "points": pts[order],
        "plane": (x, y),
    }


def hypervolume_gain(previous: np.ndarray, current: np.ndarray) -> float:
    """What a round added: the hypervolume of the ``current`` front minus that of the ``previous``
    one, both normalised by the current front's extremes (reference 1.1).

    Each front normalised by its own extremes is not comparable across rounds: a run that extends
    the front's end rescales it and can lower its hypervolume although nothing was lost. Under one
    normalisation the gain is >= 0 whenever ``current`` contains ``previous``'s runs.
    """
    lo, hi = current.min(axis=0), current.max(axis=0)
    ref = np.full(current.shape[1], HV_REFERENCE)
    return float(hypervolume(normalise(current, lo, hi), ref) - hypervolume(normalise(previous, lo, hi), ref))


def planes(refine_on: str) -> tuple[tuple[str, str] | None, ...]:
    """The objective planes of ``refine_on`` (None: the group's own P1)."""
    if refine_on not in REFINE_PLANES:
        raise ValueError(f"refine_on: must be one of {', '.join(REFINE_PLANES)}, got {refine_on!r}")
    return {"P1": (None,), "physical": (PHYSICAL_OBJECTIVES,), "both": (None, PHYSICAL_OBJECTIVES)}[refine_on]


def group_fronts(
    rows: list[tuple[RunSpec, dict[str, Any]]], rule: AdmissibleRule, refine_on: str = "P1"
) -> list[dict[str, Any]]:
    """:func:`front_gaps` of one group in every plane of ``refine_on`` (planes without a front left out)."""
    fronts = [front_gaps(rows, rule, plane) for plane in planes(refine_on)]
    return [f for f in fronts if f is not None]


def _off_edge(a: Weights, b: Weights, w: Weights) -> Weights | None:
    """``w`` moved OFF_EDGE_SHARE into the simplex when both neighbours lie on the same edge a2 = 0
    or a3 = 0 (None otherwise): a midpoint of two edge points never leaves the edge."""
    r = _share(a)
    if r is None or r not in (0.0, 1.0) or _share(b) != r or w.alpha1 >= 1.0:
        return None
    r = OFF_EDGE_SHARE if r == 0.0 else 1.0 - OFF_EDGE_SHARE
    return Weights(w.alpha1, (1 - w.alpha1) * r, (1 - w.alpha1) * (1 - r))


def _candidates(front: dict[str, Any], rule: str, extend: bool) -> list[tuple[float, Weights]]:
    """(priority, weights) of one front: its extension first (priority inf), then its gaps, a gap
    between two points of one edge off that edge first (once run, the on-edge midpoint follows)."""
    out: list[tuple[float, Weights]] = []
    if extend:
        w = _extension(front["specs"][-1].nominal)
        if w is not None:
            out.append((math.inf, w))
    for i in np.argsort(-front["gaps"]):
        if not math.isfinite(front["gaps"][i]):
            continue
        a, b = front["specs"][i].nominal, front["specs"][i + 1].nominal
        if _same_weights(a, b):
            continue
        gap = float(front["gaps"][i])
        w = _between(rule, a, b, front["z"][i], front["z"][i + 1], front["span"])
        off = _off_edge(a, b, w)
        if off is not None:
            out.append((math.nextafter(gap, math.inf), off))
        out.append((gap, w))
    return out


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
    fronts: dict[tuple[int, str], list[dict[str, Any]]] | None = None,
    refine_on: str = "P1",
    extend: bool = False,
) -> list[tuple[float, RunSpec]]:
    """(priority, spec) proposals, up to ``per_group`` per group (``groups``: only these), best first.

    The priority is the normalised gap a triple splits (``inf`` for an extension of the front's end,
    ``extend``). ``fronts``: the groups' :func:`group_fronts` when the caller has them for these
    specs, records and ``refine_on``.
    """
    admissible = admissible or AdmissibleRule()
    seen = {_key(s.group, s.cycle, s.nominal) for s in specs}
    out: list[tuple[float, RunSpec]] = []
    for g, sc in bases:
        if groups is not None and (g, sc.cycle) not in groups:
            continue
        if fronts is not None and (g, sc.cycle) in fronts:
            group = fronts[(g, sc.cycle)]
        else:
            rows = [(s, records.get(s.run_id, {})) for s in specs if s.group == g and s.cycle == sc.cycle]
            group = group_fronts(rows, admissible, refine_on)
        candidates = sorted((c for f in group for c in _candidates(f, rule, extend)), key=lambda c: -c[0])
        taken = 0
        for priority, w in candidates:
            if taken >= per_group:
                break
            key = _key(g, sc.cycle, w)
            if key in seen:
                continue
            seen.add(key)
            out.append((priority, make(g, sc, w)))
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
