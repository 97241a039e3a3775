"""The answer's sentences on hand-made tables: the numbers they state are the table's."""

from __future__ import annotations

import pandas as pd

from pareto_shev.report.answer import _tracking_sentence


def _run(run_id, a1, rms, fuel_eq, dp_cs):
    return {"run_id": run_id, "alpha1_nominal": a1, "alpha2_nominal": 1 - a1, "alpha3_nominal": 0.0,
            "rms_speed_error_mps": rms, "fuel_equivalent_g": fuel_eq, "dp_fuel_charge_sustaining_g": dp_cs}  # fmt: skip


def test_tracking_cost_is_split_into_trace_and_energy_management():
    # the best tracker drives a trace whose DP optimum is 1.0 g dearer and loses 7.0 g more in its energy management
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 301.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    text = _tracking_sentence(pool, pool.iloc[1])
    assert "at RMS 0.060 m/s, uses 8.0 g (2.65 %) more" in text
    assert "1.0 g for its closer driving" in text and "7.0 g more energy-management loss" in text


def test_tracking_cost_when_the_pick_tracks_best():
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 300.0, 299.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    assert "tracking closer costs nothing here" in _tracking_sentence(pool, pool.iloc[0])


def test_answer_says_when_the_pick_pulses_and_glides():
    from types import SimpleNamespace

    from pareto_shev.report.answer import answer_sentences

    rows = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 301.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    rows["soc_final"], rows["audit_flags"] = 0.5, None
    rows["glide_reversals_per_km"] = [0.0, 4.2]
    g = SimpleNamespace(ok=rows, front=rows, knee=rows.iloc[0], objectives=("J1", "fuel_equivalent_g"))
    text = answer_sentences(g)
    assert text.startswith("Pick (0.05, 0.95, 0.00):") and "pulses and glides at cruise (4.2 times per km" in text
    rows["glide_reversals_per_km"] = [0.0, 0.5]
    assert "glides" not in answer_sentences(g)
