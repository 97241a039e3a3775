"""The energy objective set cannot be won by wasting energy: no reversals, no avoidable friction."""

from __future__ import annotations

from pathlib import Path

import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.horizon.horizon_problem import build_horizon_problem
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.evaluation import run as run_loop
from tests.helpers import assert_plant_limits, with_controller, with_energy_settings

ENERGY = with_controller(default_scenario().replace(duration_s=300), objectives="energy")


def test_energy_problem_is_dpp_and_needs_a_price():
    assert build_horizon_problem(ENERGY).problem.is_dpp()
    from pareto_shev.control.mompc import MompcController

    with pytest.raises(ConfigError, match="controller.energy.energy_price_g_per_soc"):
        MompcController(ENERGY)
    with pytest.raises(ConfigError, match="controller.objectives: must be one of paper, energy"):
        with_controller(ENERGY, objectives="fuel")


@pytest.mark.parametrize("weights", [(0.1, 0.0, 0.9), (0.05, 0.9, 0.05), (0.8, 0.2, 0.0)])
def test_energy_set_does_not_game_where_the_paper_set_does(weights):
    run = run_loop(ENERGY.replace(weights=Weights(*weights)))
    s = run.summary
    assert_plant_limits(run.trajectory, ENERGY)
    assert s["audit_flags"] == "" and s["friction_avoidable_kj"] < 1.0 and s["accel_reversals_per_km"] < 1.0
    assert s["dp_gap_pct"] < 1.0
    assert s["scenario"]["controller"]["energy"]["energy_price_g_per_soc"] > 0  # calibrated before the run, recorded


def test_fast_backend_matches_cvxpy_for_the_energy_set():
    sc = ENERGY.replace(duration_s=80, weights=Weights(0.5, 0.4, 0.1))
    sc = with_energy_settings(sc, energy_price_g_per_soc=1100.0)
    fast = run_loop(sc, energy_kpi=False).trajectory
    ref = run_loop(with_controller(sc, backend="cvxpy"), energy_kpi=False).trajectory
    assert fast.accel_mps2.iloc[:-1].to_numpy() == pytest.approx(ref.accel_mps2.iloc[:-1].to_numpy(), abs=1e-5)
    assert fast.battery_power_kw.iloc[:-1].to_numpy() == pytest.approx(
        ref.battery_power_kw.iloc[:-1].to_numpy(), abs=1e-4
    )


@pytest.mark.slow
def test_energy_udds_sweep_acceptance(tmp_path):
    from pareto_shev.studies.sweep import SweepRunner
    from pareto_shev.studies.sweep_definition import load_sweep

    root = Path(__file__).resolve().parents[2]
    t = SweepRunner(load_sweep(root / "sweeps" / "energy_udds.toml"), tmp_path, jobs=2).run().table
    driving = t[t.rms_speed_error_mps <= 0.5]
    assert (
        len(driving) >= 15 and (driving.friction_avoidable_kj < 1).all() and (driving.accel_reversals_per_km < 1).all()
    )
    pick = t[t.rms_speed_error_mps <= 0.10].sort_values("fuel_equivalent_g").iloc[0]
    assert pick.dp_gap_pct < 1.0
    assert 0.48 <= pick.soc_final <= 0.66
