"""Admissible runs and constraint domination, against brute force (hypothesis)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.analysis.admissible import AdmissibleRule, admissible_mask
from pareto_shev.analysis.fronts import add_front_columns
from pareto_shev.errors import ConfigError

FIELDS = ("J1", "J2", "rms_speed_error_mps", "final_position_error_m", "distance_m", "fallbacks", "status")
row = st.fixed_dictionaries(
    {
        "J1": st.floats(0, 10, allow_nan=False),
        "J2": st.floats(0, 10, allow_nan=False),
        "rms_speed_error_mps": st.floats(0, 3),
        "final_position_error_m": st.floats(-50, 50),
        "distance_m": st.floats(1000, 2000),
        "fallbacks": st.integers(0, 30),
        "status": st.sampled_from(["ok", "ok", "ok", "failed"]),
    }
)


def naive_admissible(rows: list[dict], rule: AdmissibleRule) -> list[bool]:
    ok_rms = [r["rms_speed_error_mps"] for r in rows if r["status"] == "ok"]
    best = min(ok_rms) if ok_rms else None
    out = []
    for r in rows:
        good = r["status"] == "ok"
        good = good and r["rms_speed_error_mps"] <= best + rule.rms_above_best_mps + 1e-12
        cycle = r["distance_m"] - r["final_position_error_m"]
        good = good and abs(r["final_position_error_m"]) <= rule.final_position_error_fraction * abs(cycle) + 1e-9
        good = good and r["fallbacks"] <= rule.fallback_fraction * 1000 + 1e-9
        out.append(bool(good))
    return out


def dominates(a, b) -> bool:
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


@settings(max_examples=200, deadline=None)
@given(st.lists(row, min_size=0, max_size=25))
def test_admissible_and_constraint_domination_match_brute_force(rows):
    rule = AdmissibleRule()
    table = pd.DataFrame(rows, columns=list(FIELDS))
    table["steps"] = 1000
    table["group"], table["cycle"], table["run_id"] = 0, "udds", [str(i) for i in range(len(table))]
    expected = naive_admissible(rows, rule)
    assert list(admissible_mask(table, rule)) == expected
    out = add_front_columns(table, objectives=("J1", "J2"), rule=rule)
    assert list(out.is_admissible) == expected
    pts = [(r["J1"], r["J2"]) for r in rows]
    for i in range(len(rows)):
        if not expected[i]:  # an inadmissible run is never on the front, whatever its objectives
            assert not out.is_nondominated.iloc[i] and out.front_rank.iloc[i] == -1
            continue
        others = [pts[j] for j in range(len(rows)) if expected[j] and j != i]
        strictly = any(dominates(p, pts[i]) for p in others)
        dup_before = any(pts[j] == pts[i] for j in range(i) if expected[j])
        assert out.is_nondominated.iloc[i] == (not strictly and not dup_before)


def test_rule_validation_names_the_field():
    with pytest.raises(ConfigError, match="admissible.rms_above_best_mps: must be a number >= 0"):
        AdmissibleRule(rms_above_best_mps=-1)
    with pytest.raises(ConfigError, match="admissible.colour: unknown field"):
        AdmissibleRule.from_dict({"colour": 1})
    assert AdmissibleRule.from_dict({"rms_max_mps": 0.2}).rms_max_mps == 0.2
    none = AdmissibleRule.from_dict({"rms_above_best_mps": "none"})
    table = pd.DataFrame({"status": ["ok", "ok"], "rms_speed_error_mps": [0.1, 5.0]})
    assert admissible_mask(table, none).tolist() == [True, True]
    assert admissible_mask(table, AdmissibleRule()).tolist() == [True, False]
    assert np.array_equal(admissible_mask(table.iloc[:0], AdmissibleRule()), np.zeros(0, bool))
