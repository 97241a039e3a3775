"""The run summary's one registry: what closed_loop_summary produces is exactly what it lists."""

from __future__ import annotations

import dataclasses

import pytest

from pareto_shev.control.interface import Decision
from pareto_shev.simulation.summary import RESULT_KPIS, SUMMARY_NAMES, unit_of
from pareto_shev.studies.results_dir import RESULT_COLUMNS

NON_SCALAR = {"cycle", "weights", "scenario", "status", "message", "wall_time_s", "versions"}


def test_summary_keys_are_the_registry(udds_segment_run):
    scalars = set(udds_segment_run.summary) - NON_SCALAR
    assert scalars == set(SUMMARY_NAMES)
    assert set(RESULT_KPIS) <= set(SUMMARY_NAMES)
    assert all(c in RESULT_COLUMNS for c in RESULT_KPIS)
    assert unit_of("fuel_g") == "g" and unit_of("not_a_field") == ""


def test_decision_is_frozen_and_keyword_only():
    with pytest.raises(TypeError):
        Decision(0.0, 0.0, 0.0, "optimal", 0.0, 1, False, None, None)  # type: ignore[misc]
    d = Decision(accel_mps2=0.0, battery_power_kw=0.0, engine_power_kw=0.0, status="optimal", solve_time_s=0.0,
                 iterations=1, fallback=False, plan_accel=None, plan_battery_kw=None)  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.accel_mps2 = 1.0  # type: ignore[misc]
