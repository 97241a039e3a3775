"""The adaptive sweep's placement rules (studies.refinement): midpoints, planes and the end's extension."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.studies.refinement import EXTEND_FACTOR, LOG_FLOOR, _between, group_fronts, propose
from pareto_shev.studies.runner import make_spec

SC = default_scenario()


def make(g, scenario, w):
    return make_spec(g, scenario.replace(weights=w), w, "adaptive")


def share(w: Weights) -> float:
    return w.alpha2 / (w.alpha2 + w.alpha3)


def test_log_midpoint_between_the_two_edges_keeps_the_tracking_weight():
    # the geometric mean per coordinate, renormalised, would give (0.14, 0.43, 0.43) here
    w = _between("log_midpoint", Weights(0.01, 0.99, 0.0), Weights(0.01, 0.0, 0.99), None, None, None)
    np.testing.assert_allclose(w.as_tuple(), (0.01, 0.495, 0.495), atol=1e-12)
    w = _between("log_midpoint", Weights(1.0, 0.0, 0.0), Weights(0.3, 0.0, 0.7), None, None, None)
    np.testing.assert_allclose(w.as_tuple(), (math.sqrt(0.3), 0.0, 1 - math.sqrt(0.3)), atol=1e-12)


triple = st.tuples(st.floats(1e-3, 0.999), st.floats(0.0, 1.0)).map(
    lambda t: Weights(t[0], (1 - t[0]) * t[1], (1 - t[0]) * (1 - t[1]))
)


@settings(max_examples=200, deadline=None)
@given(triple, triple)
def test_log_midpoint_lies_between_its_neighbours_in_log_a1_and_fuel_share(a, b):
    w = _between("log_midpoint", a, b, None, None, None)
    assert math.isclose(sum(w.as_tuple()), 1.0, abs_tol=1e-12) and min(w.as_tuple()) >= 0
    lo, hi = sorted((a.alpha1, b.alpha1))
    assert lo * (1 - 1e-12) <= w.alpha1 <= hi * (1 + 1e-12)
    assert math.isclose(math.log(w.alpha1), (math.log(a.alpha1) + math.log(b.alpha1)) / 2, abs_tol=1e-9)
    assert math.isclose(share(w), (share(a) + share(b)) / 2, abs_tol=1e-9)


def rows_of(points: list[tuple[Weights, float, float, float, float]]):
    """(spec, record) of runs with weights and (J1, J2, rms_speed_error_mps, fuel_equivalent_g)."""
    out = []
    for w, j1, j2, rms, fuel in points:
        spec = make(0, SC, w)
        out.append(
            (
                spec,
                {
                    "status": "ok",
                    "objective_set": "paper",
                    "J1": j1,
                    "J2": j2,
                    "rms_speed_error_mps": rms,
                    "fuel_equivalent_g": fuel,
                },
            )
        )
    return out


POINTS = [
    (Weights(1.0, 0.0, 0.0), 1.0, 10.0, 0.10, 310.0),
    (Weights(0.1, 0.0, 0.9), 2.0, 5.0, 0.11, 311.0),  # on the (J1, J2) front, dominated physically
    (Weights(0.01, 0.5, 0.49), 4.0, 1.0, 0.30, 300.0),
]


def test_planes_pick_the_objectives_they_name():
    rows = rows_of(POINTS)
    rule = AdmissibleRule()
    (p1,) = group_fronts(rows, rule, "P1")
    (phys,) = group_fronts(rows, rule, "physical")
    assert len(p1["specs"]) == 3 and len(phys["specs"]) == 2
    assert [f["specs"] for f in group_fronts(rows, rule, "both")] == [p1["specs"], phys["specs"]]
    with pytest.raises(ValueError, match="refine_on"):
        group_fronts(rows, rule, "J3")


def test_the_economical_end_is_extended_first_and_only_once():
    rows = rows_of(POINTS)
    specs = [s for s, _ in rows]
    records = {s.run_id: r for s, r in rows}
    out = propose([(0, SC)], specs, records, make, rule="log_midpoint", extend=True, per_group=2, refine_on="P1")
    (p0, first), (p1, second) = out
    end = POINTS[-1][0]
    assert p0 == math.inf and math.isclose(first.nominal.alpha1, end.alpha1 / EXTEND_FACTOR)
    assert math.isclose(share(first.nominal), share(end)) and math.isfinite(p1)
    # once the extension has run (here: dominated, so the end stays), it is not proposed again
    done = rows_of(POINTS + [(first.nominal, 9.0, 9.0, 0.5, 320.0)])
    again = propose(
        [(0, SC)],
        [s for s, _ in done],
        {s.run_id: r for s, r in done},
        make,
        rule="log_midpoint",
        extend=True,
        per_group=2,
        refine_on="P1",
    )
    assert all(math.isfinite(p) for p, _ in again)
    assert propose([(0, SC)], specs, records, make, rule="log_midpoint", extend=False, refine_on="P1")[0][0] < 1


def test_no_extension_below_the_log_floor():
    floor = [
        (Weights(1.0, 0.0, 0.0), 1.0, 10.0, 0.1, 310.0),
        (Weights(LOG_FLOOR, 0.5, 0.5 - LOG_FLOOR), 4.0, 1.0, 0.3, 300.0),
    ]
    rows = rows_of(floor)
    out = propose(
        [(0, SC)],
        [s for s, _ in rows],
        {s.run_id: r for s, r in rows},
        make,
        rule="log_midpoint",
        extend=True,
        per_group=3,
        refine_on="P1",
    )
    assert out and all(math.isfinite(p) for p, _ in out)


pts = st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10)), min_size=1, max_size=12)


@settings(max_examples=200, deadline=None)
@given(pts, pts)
def test_hypervolume_gain_is_never_negative_when_runs_are_added(old, added):
    from pareto_shev.analysis.pareto import is_nondominated
    from pareto_shev.studies.refinement import hypervolume_gain

    before = np.array(old, dtype=float)
    union = np.vstack([before, np.array(added, dtype=float)])
    before_front, now_front = before[is_nondominated(before)], union[is_nondominated(union)]
    assert hypervolume_gain(before_front, now_front) >= -1e-12
    assert hypervolume_gain(now_front, now_front) == 0.0


def test_extending_the_front_is_a_gain_although_its_own_normalisation_shrinks_it():
    from pareto_shev.analysis.fronts import normalised_hypervolume
    from pareto_shev.studies.refinement import hypervolume_gain

    before = np.array([[0.0, 1.0], [0.1, 0.1], [1.0, 0.0]])
    after = np.vstack([before, [[1.1, -1.0]]])  # a new end, far out: the old front crowds to one side
    assert normalised_hypervolume(after) < normalised_hypervolume(before)
    assert hypervolume_gain(before, after) > 0


def test_a_gap_between_two_edge_points_is_split_off_the_edge_first():
    from pareto_shev.studies.refinement import OFF_EDGE_SHARE

    edge = [
        (Weights(0.1, 0.0, 0.9), 1.0, 10.0, 0.10, 310.0),
        (Weights(0.01, 0.0, 0.99), 4.0, 1.0, 0.30, 300.0),
    ]
    rows = rows_of(edge)
    specs, records = [s for s, _ in rows], {s.run_id: r for s, r in rows}
    (p_off, off), (p_on, on) = propose(
        [(0, SC)], specs, records, make, rule="log_midpoint", per_group=2, refine_on="P1"
    )
    assert p_off > p_on and math.isclose(off.nominal.alpha1, on.nominal.alpha1)
    assert math.isclose(share(off.nominal), OFF_EDGE_SHARE) and on.nominal.alpha2 == 0.0
    # the off-edge run came back dominated: the same gap now gives the on-edge midpoint
    done = rows_of(edge + [(off.nominal, 9.0, 9.0, 0.5, 320.0)])
    ((_, nxt),) = propose(
        [(0, SC)], [s for s, _ in done], {s.run_id: r for s, r in done}, make, rule="log_midpoint", refine_on="P1"
    )
    assert nxt.nominal == on.nominal
    # neighbours with different shares: no off-edge candidate
    mixed = rows_of([edge[0], (Weights(0.01, 0.5, 0.49), 4.0, 1.0, 0.3, 300.0)])
    out = propose(
        [(0, SC)],
        [s for s, _ in mixed],
        {s.run_id: r for s, r in mixed},
        make,
        rule="log_midpoint",
        per_group=3,
        refine_on="P1",
    )
    assert len(out) == 1
