from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.horizon.horizon_problem import build_horizon_problem
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.solvers import compile_map
from pareto_shev.model.components.battery import ConstantBattery
from pareto_shev.model.cycles import load_cycle
from pareto_shev.simulation.evaluation import run as run_loop
from pareto_shev.simulation.objectives import objectives
from pareto_shev.simulation.recording import TRAJECTORY_COLUMNS
from tests.helpers import assert_plant_limits, with_controller, with_energy_settings

REQUIRED = (
    "time_s, ref_position_m, ref_speed_mps, position_m, speed_mps, accel_mps2, power_request_kw, "
    "engine_power_kw, battery_power_kw, brake_power_kw, battery_current_a, soc, fuel_rate_gps, "
    "engine_speed_radps, engine_torque_nm, alpha1, alpha2, alpha3, solve_time_s, solver_status"
).split(", ")


def assert_recursions(traj, sc):
    dt = sc.controller.dt_s
    inp = traj.iloc[:-1]
    soc_next = traj.soc.to_numpy()[:-1] - inp.battery_current_a.to_numpy() * dt / sc.battery.capacity_c
    np.testing.assert_allclose(traj.soc.to_numpy()[1:], soc_next, atol=1e-13)
    np.testing.assert_allclose(np.diff(traj.position_m), traj.speed_mps.to_numpy()[:-1] * dt, atol=1e-9)
    np.testing.assert_allclose(np.diff(traj.speed_mps), inp.accel_mps2 * dt, atol=1e-9)
    cur = [2000 * p / (220.64 + np.sqrt(220.64**2 - 4000 * 0.3757 * p)) for p in inp.battery_power_kw]
    np.testing.assert_allclose(inp.battery_current_a, cur, atol=1e-9)
    np.testing.assert_allclose(inp.fuel_rate_gps, 0.0614 * inp.engine_power_kw + 0.0583, atol=1e-12)
    elec = [m / 0.96 if m >= 0 else m * 0.96 for m in inp.motor_power_kw]
    np.testing.assert_allclose(inp.engine_power_kw + inp.battery_power_kw, elec, atol=1e-9)


def test_energy_balance_over_the_run(udds_segment_run):
    """Wheel work = kinetic energy gained + aero, rolling and grade work (midpoint rule, exact)."""
    sc = default_scenario()
    traj = udds_segment_run.trajectory
    v = traj.speed_mps.to_numpy()
    vp = 0.5 * (v[:-1] + v[1:])
    resist = (sc.vehicle.drag_coeff_n_per_mps2 * vp**2 + sc.vehicle.mass_kg * 9.81 * 0.01) * vp
    work = traj.wheel_power_kw.to_numpy()[:-1].sum() * 1000.0
    expected = 0.5 * sc.vehicle.mass_kg * (v[-1] ** 2 - v[0] ** 2) + resist.sum()
    assert work == pytest.approx(expected, rel=1e-9)
    # battery energy: the charge drawn equals the SOC drop
    drawn_c = traj.battery_current_a.to_numpy()[:-1].sum() * sc.controller.dt_s
    assert drawn_c / sc.battery.capacity_c == pytest.approx(traj.soc.iloc[0] - traj.soc.iloc[-1], rel=1e-9)


def test_trajectory_table_shape_and_columns(udds_segment_run):
    traj = udds_segment_run.trajectory
    assert len(traj) == 301
    assert list(traj.columns[: len(REQUIRED)]) == REQUIRED
    assert set(TRAJECTORY_COLUMNS) == set(traj.columns)
    last = traj.iloc[-1]
    assert np.isnan(last.accel_mps2) and np.isnan(last.battery_current_a) and np.isnan(last.alpha1)
    assert (traj.solver_status.iloc[:-1] == "optimal").all()


def test_udds_segment_quality(udds_segment_run):
    sc = default_scenario()
    traj, s = udds_segment_run.trajectory, udds_segment_run.summary
    assert_plant_limits(traj, sc)
    assert_recursions(traj, sc)
    assert s["rms_speed_error_mps"] < 0.2
    assert s["steps_at_current_limit"] > 5  # the current limit binds on the hard accelerations
    assert s["fallbacks"] == 0
    assert s["friction_steps"] == 0  # UDDS's braking fits in the battery's charge limit
    obj = objectives(traj, sc)
    assert obj["J1"] == pytest.approx(s["J_m"]) and obj["J2"] == pytest.approx(s["J_f"] + s["J_b"])


def test_us06_limits_final_position_and_friction(us06_run):
    sc = default_scenario().replace(cycle="us06")
    traj, s = us06_run.trajectory, us06_run.summary
    assert_plant_limits(traj, sc)
    assert_recursions(traj, sc)
    assert abs(s["final_position_error_m"]) < 3.0
    assert s["friction_steps"] > 0
    inp = traj.iloc[:-1]
    fric = inp[inp.brake_power_kw < -1e-9]
    # friction only where regeneration is saturated: battery at its charge limit
    lo = np.array([ConstantBattery(params=sc.battery).power_bounds_kw(soc, 1.0)[0] for soc in fric.soc])
    np.testing.assert_allclose(fric.battery_power_kw, lo, atol=1e-9)
    assert s["steps_at_current_limit"] > 50


def test_problem_is_dpp():
    hp = build_horizon_problem(default_scenario())
    assert hp.problem.is_dpp()


def test_fast_backend_equals_cvxpy_solve():
    sc = default_scenario().replace(duration_s=80, cycle="us06")
    fast = run_loop(with_controller(sc, backend="fast")).trajectory
    ref = run_loop(with_controller(sc, backend="cvxpy")).trajectory
    for col in ("accel_mps2", "battery_power_kw", "engine_power_kw", "soc", "position_m"):
        np.testing.assert_allclose(fast[col].iloc[:-1], ref[col].iloc[:-1], atol=1e-5, rtol=1e-6)


@pytest.mark.parametrize("powertrain", ["paper", "ddp_shev"])
def test_compiled_map_reproduces_problem_data_at_random_parameters(powertrain):
    """The compiled map theta -> (P, q, A, b) against cvxpy's own problem data at parameter points it was not
    built or checked at (both objective sets' shapes: the paper set on the paper powertrain, the energy set with
    a mapped motor and a curved genset)."""
    from pareto_shev.control.solvers.solvers import _data_at, _param_layout

    sc = (
        default_scenario()
        if powertrain == "paper"
        else with_energy_settings(
            with_controller(
                default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6), objectives="energy", soc_ref=0.6
            ),
            energy_price_g_per_soc=500.0,
        )
    )
    hp = build_horizon_problem(sc)
    cmap = compile_map(hp, seed=7)
    layout = _param_layout(hp)
    n_theta = layout[-1][1] + layout[-1][2]
    rng = np.random.default_rng(2024)
    for _ in range(3):
        theta = np.concatenate([rng.uniform(0.05, 2.0, n_theta), [1.0]])
        P, q, A, b, _ = _data_at(hp, layout, theta)
        rebuilt = {
            name: sp.csc_matrix((T @ theta, pat.indices, pat.indptr), shape=pat.shape).toarray()
            for name, T, pat in (("A", cmap.A, cmap.A_pattern), ("P", cmap.P, cmap.P_pattern))
        }
        np.testing.assert_allclose(rebuilt["A"], A, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(rebuilt["P"], P, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cmap.q @ theta, q, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cmap.b @ theta, b, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("w", [(1, 0, 0), (0, 1, 0), (0, 0, 1)])
def test_corner_weights_solve(w):
    sc = default_scenario().replace(duration_s=120, weights=Weights(*w))
    res = run_loop(sc)
    assert res.summary["fallbacks"] == 0
    assert_plant_limits(res.trajectory, sc)


def test_weights_change_without_rebuilding(monkeypatch):
    from pareto_shev.control.solvers import condensed_qp

    sc = default_scenario().replace(duration_s=30)
    other = sc.replace(weights=Weights(0.8, 0.1, 0.1))
    fresh = run_loop(other, controller=MompcController(other), energy_kpi=False)
    ctrl = MompcController(sc)
    run_loop(sc, controller=ctrl, energy_kpi=False)

    def no_compiling(*args, **kwargs):
        raise AssertionError("a change of weights compiled the problem again")

    monkeypatch.setattr(condensed_qp, "_compile_structure", no_compiling)
    reused = run_loop(other, controller=ctrl, energy_kpi=False)
    cols = [c for c in reused.trajectory.columns if c != "solve_time_s"]
    assert reused.trajectory[cols].equals(fresh.trajectory[cols])  # the same as a controller built for them


def test_user_cycle_with_grade(tmp_path):
    p = tmp_path / "hill.csv"
    t = np.arange(61)
    v = np.minimum(t, 10) * 1.0
    pd_text = "time_s,speed_mps,grade\n" + "".join(f"{ti},{vi},0.05\n" for ti, vi in zip(t, v))
    p.write_text(pd_text)
    sc = default_scenario().replace(cycle=str(p))
    res = run_loop(sc)
    assert_plant_limits(res.trajectory, sc)
    assert res.summary["cycle"] == "hill"
    assert load_cycle(p).grade[5] == 0.05


def test_whole_udds_default_quality():
    """The paper's default scenario over all of UDDS: every limit on the plant, tracking, current limit binding."""
    sc = default_scenario()
    res = run_loop(sc)
    assert_plant_limits(res.trajectory, sc)
    s = res.summary
    assert s["rms_speed_error_mps"] < 0.5 and s["fallbacks"] == 0 and s["accel_cut_steps"] == 0
    assert s["steps_at_current_limit"] >= 20


def test_paper_setting_is_reachable_and_physical_limits_still_hold():
    """The paper's literal balance and P = F v(t): the loop runs, limits hold, regeneration gains energy."""
    sc = with_controller(default_scenario().replace(duration_s=150), power_balance="paper", wheel_power_speed="start")
    res = run_loop(sc)
    assert res.summary["fallbacks"] == 0
    assert_plant_limits(res.trajectory, sc)
    inp = res.trajectory.iloc[:-1]
    regen = inp[inp.motor_power_kw < -1.0]
    assert len(regen) > 5
    np.testing.assert_allclose(regen.engine_power_kw + regen.battery_power_kw, regen.motor_power_kw / 0.96, rtol=1e-9)
    physical = run_loop(default_scenario().replace(duration_s=150)).summary
    assert res.summary["soc_final"] > physical["soc_final"]  # 108 % regeneration recovers more charge


def test_schedule_run_summary_names_the_policy():
    from pareto_shev.control.weight_policies import LogisticSchedule

    res = run_loop(default_scenario().replace(duration_s=20), policy=LogisticSchedule.shen(1.0))
    assert res.summary["weights"] is None and res.summary["weight_policy"]["steepness"] == 1.0
    assert res.summary["weights_mean"]["alpha1"] >= 0.5
