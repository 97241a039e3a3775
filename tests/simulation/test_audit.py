"""The behaviour audit: an exact energy balance, and flags on the run that games P2 (t = 236..262 s)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.simulation.audit import reversals
from pareto_shev.simulation.closed_loop import simulate

SEGMENT = default_scenario().replace(duration_s=300)  # holds t = 236..262 s of UDDS


@pytest.fixture(scope="module")
def knee_and_tracking():
    knee = simulate(SEGMENT.replace(weights=Weights(0.1, 0.0, 0.9)), energy_kpi=False)
    tracking = simulate(SEGMENT.replace(weights=Weights(0.9, 0.0, 0.1)), energy_kpi=False)
    return knee, tracking


def test_energy_balances(knee_and_tracking):
    for run in knee_and_tracking:
        s = run.summary
        supplied = s["engine_energy_kj"] + s["battery_energy_used_kj"]
        used = s["wheel_work_kj"] + s["drivetrain_loss_kj"] + s["friction_energy_kj"] + s["battery_loss_kj"]
        assert supplied == pytest.approx(used, rel=1e-6, abs=1e-6)
        assert s["battery_throughput_kj"] >= abs(s["battery_energy_used_kj"]) - s["battery_loss_kj"]


def test_knee_is_flagged_and_tracking_run_is_not(knee_and_tracking):
    knee, tracking = (r.summary for r in knee_and_tracking)
    assert set(knee["audit_flags"].split(",")) == {"reversals", "avoidable_friction"}
    assert knee["accel_reversals_per_km"] >= 1 and knee["friction_avoidable_kj"] >= 1
    assert tracking["audit_flags"] == ""
    assert tracking["accel_reversals_per_km"] < 1 and tracking["friction_avoidable_kj"] < 1


def test_reversal_count_brute_force():
    dev = np.array([0.5, 0.1, -0.4, -0.5, 0.2, 0.6, -0.31])
    active = np.ones(7, bool)
    assert reversals(dev, active) == 3  # + . - - . + -
    active[5] = False
    assert reversals(dev, active) == 1


@given(st.lists(st.floats(-3, 3), min_size=0, max_size=40))
def test_reversals_match_a_naive_count(values):
    dev = np.array(values, dtype=float)
    active = np.ones(len(dev), bool)
    signs = [np.sign(x) for x in dev if abs(x) > 0.3]
    naive = sum(1 for a, b in zip(signs, signs[1:]) if a != b)
    assert reversals(dev, active) == naive
