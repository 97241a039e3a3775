"""The behaviour audit: an exact energy balance, and flags on the run that games P2 (t = 236..262 s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.simulation.audit import reversals
from pareto_shev.simulation.evaluation import run as run_loop

SEGMENT = default_scenario().replace(duration_s=300)  # holds t = 236..262 s of UDDS


@pytest.fixture(scope="module")
def knee_and_tracking():
    knee = run_loop(SEGMENT.replace(weights=Weights(0.1, 0.0, 0.9)), energy_kpi=False)
    tracking = run_loop(SEGMENT.replace(weights=Weights(0.9, 0.0, 0.1)), energy_kpi=False)
    return knee, tracking


def independent_losses_kj(traj, sc) -> dict[str, float]:
    """Each loss computed from its own physics, step by step (not as the residual of a balance)."""
    veh, bat, dt = sc.vehicle, sc.battery, sc.controller.dt_s
    inp = traj.iloc[:-1]
    pw, motor = inp.wheel_power_kw.to_numpy(), inp.motor_power_kw.to_numpy()
    eta, eta_m = veh.driveline_efficiency, veh.motor_efficiency
    driveline = np.where(pw >= 0, pw / eta - pw, pw * eta - pw)  # power in minus power out, >= 0 either way
    motor_loss = np.where(motor >= 0, motor / eta_m - motor, motor * eta_m - motor)
    current = inp.battery_current_a.to_numpy()
    return {
        "driveline": float(np.sum(driveline) * dt),
        "motor": float(np.sum(motor_loss) * dt),
        "battery": float(np.sum(bat.resistance_ohm * current**2) * dt / 1000.0),
        "friction": float(-np.sum(inp.brake_power_kw.to_numpy()) * dt),
        "chemical": float(np.sum(bat.open_circuit_voltage_v * current) * dt / 1000.0),
        "engine": float(np.sum(inp.engine_power_kw.to_numpy()) * dt),
        "wheel": float(np.sum(pw) * dt),
    }


def test_energy_balances_with_losses_computed_separately(knee_and_tracking):
    for run in knee_and_tracking:
        s, loss = run.summary, independent_losses_kj(run.trajectory, SEGMENT)
        assert min(loss["driveline"], loss["motor"], loss["battery"]) > 0 and loss["friction"] >= 0
        supplied = loss["engine"] + loss["chemical"]
        used = loss["wheel"] + loss["driveline"] + loss["motor"] + loss["battery"] + loss["friction"]
        assert supplied == pytest.approx(used, rel=1e-6)  # the plant conserves energy
        # the summary's figures are these
        assert s["battery_energy_used_kj"] == pytest.approx(loss["chemical"], rel=1e-9)
        assert s["drivetrain_loss_kj"] == pytest.approx(loss["driveline"] + loss["motor"], rel=1e-6)
        assert s["battery_loss_kj"] == pytest.approx(loss["battery"], rel=1e-9)
        assert s["friction_energy_kj"] == pytest.approx(loss["friction"], rel=1e-9)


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


def test_recovery_window_opens_at_saturation_behind_and_closes_when_back():
    from pareto_shev.simulation.audit import recovery_window

    err = np.array([0.0, -0.5, -2.0, -3.0, -2.5, -0.5, 0.8, 1.5, 0.5, -2.0, -3.0])
    sat = np.array([False, False, True, False, False, False, False, False, False, False, False])
    #              behind but not saturated at the end: a lag the controller chose is not excused
    assert recovery_window(err, sat).tolist() == [
        False,
        False,
        True,
        True,
        True,
        False,
        False,
        False,
        False,
        False,
        False,
    ]
    # saturated while not (yet) behind opens nothing; overshoot after catching up keeps it open until back
    err2 = np.array([-0.2, -1.5, -2.0, 1.6, 1.2, 0.3])
    sat2 = np.array([True, True, False, False, False, False])
    assert recovery_window(err2, sat2).tolist() == [False, True, True, True, True, False]


@given(st.lists(st.tuples(st.floats(-3, 3), st.booleans()), min_size=0, max_size=40))
def test_reversals_with_braking_match_a_naive_count(values):
    """Below the reference only braking steps count: traction then coasting is not a reversal."""
    dev = np.array([v for v, _ in values], dtype=float)
    brakes = np.array([b for _, b in values], dtype=bool)
    active = np.ones(len(dev), bool)
    signs = [np.sign(x) for x, b in values if abs(x) > 0.3 and (x > 0 or b)]
    naive = sum(1 for a, b in zip(signs, signs[1:]) if a != b)
    assert reversals(dev, active, brakes=brakes) == naive


def test_pulse_and_glide_is_not_flagged():
    """Traction then coasting (+ glide + glide ...) counts no reversal; the same with braking counts them all."""
    dev = np.array([0.5, -0.4, 0.6, -0.5, 0.4, -0.4])
    active = np.ones(6, bool)
    assert reversals(dev, active, brakes=np.zeros(6, bool)) == 0
    assert reversals(dev, active, brakes=np.ones(6, bool)) == 5


def test_the_avoidable_friction_flag_scales_with_the_runs_braking_energy():
    from pareto_shev.simulation.audit import (
        FLAG_AVOIDABLE_FRICTION_FLOOR_KJ,
        FLAG_AVOIDABLE_FRICTION_SHARE,
        avoidable_friction_threshold_kj,
    )

    assert avoidable_friction_threshold_kj(2000.0) == pytest.approx(FLAG_AVOIDABLE_FRICTION_SHARE * 2000.0)
    assert avoidable_friction_threshold_kj(2000.0) > 2.1  # US06's most efficient runs avoid 1.2 and 2.1 kJ
    assert avoidable_friction_threshold_kj(10.0) == FLAG_AVOIDABLE_FRICTION_FLOOR_KJ  # a short segment


@pytest.mark.slow
def test_on_us06_no_run_near_the_dp_is_flagged_for_friction_and_real_waste_stays_flagged(tmp_path):
    """The issue's acceptance: the default sweep on US06 with budget 16 (paper powertrain)."""
    from pareto_shev.studies.sweep import SweepRunner
    from pareto_shev.studies.sweep_definition import load_sweep, sweep_from_dict

    base = dict(load_sweep(Path(__file__).parents[2] / "sweeps" / "default.toml").source)
    d = sweep_from_dict({**base, "cycles": ["us06"], "weights": {**base["weights"], "budget": 16}})
    t = SweepRunner(d, tmp_path / "us06", jobs=2).run().table
    friction = t.audit_flags.fillna("").str.contains("avoidable_friction")
    assert not (friction & (t.dp_gap_pct < 0.1)).any()
    waste = (t.objective_set == "paper") & (t.alpha3 >= 0.85)
    assert waste.sum() >= 4 and (t.audit_flags.fillna("")[waste] != "").all()
