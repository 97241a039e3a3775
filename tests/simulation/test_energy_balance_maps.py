"""Energy balance on the exact plant with component maps (ddp_shev: coast-down road load, mapped motor with
brake blending, convex genset, OCV(SOC) battery), each loss computed from its own component, whole cycles:

    motor loss + battery loss + friction + driveline loss + wheel work = engine electric + battery chemical
"""

from __future__ import annotations

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.model.scenario_powertrain import powertrain_of
from pareto_shev.simulation.evaluation import run as run_loop
from tests.helpers import assert_plant_limits, with_controller


@pytest.mark.parametrize("cycle", ["udds", pytest.param("wltc3b", marks=pytest.mark.slow)])
def test_the_plant_with_maps_conserves_energy(cycle):
    sc = with_controller(
        default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6, cycle=cycle, weights=Weights(0.5, 0.5, 0.0)),
        objectives="energy",
        soc_ref=0.6,
    )
    result = run_loop(sc, energy_kpi=False)
    assert result.ok and result.summary["fallbacks"] == 0
    assert_plant_limits(result.trajectory, sc)  # ddp_shev's own limits (216 A, SOC 0.4 .. 0.8, 54.7 kW)
    traj, pt, dt = result.trajectory, powertrain_of(sc), sc.controller.dt_s
    inp = traj.iloc[:-1]
    v = traj.speed_mps.to_numpy()
    w = pt.motor_speed_radps(0.5 * (v[:-1] + v[1:]))  # the motor at the step's mean speed
    pw, motor = inp.wheel_power_kw.to_numpy(), inp.motor_power_kw.to_numpy()
    eta_d = pt.driveline_efficiency
    driveline = np.where(pw >= 0, pw / eta_d - pw, pw * eta_d - pw)
    motor_loss = pt.motor.electric_kw(motor, w) - motor  # from the efficiency map, not from the balance
    soc, current = traj.soc.to_numpy()[:-1], inp.battery_current_a.to_numpy()
    battery_loss = pt.battery.loss_kj(current, soc, dt)
    chemical = pt.battery.chemical_energy_kj(traj.soc.to_numpy(), current, dt)
    friction = -np.sum(inp.brake_power_kw.to_numpy()) * dt
    engine = np.sum(inp.engine_power_kw.to_numpy()) * dt
    used = np.sum(pw) * dt + np.sum(driveline) * dt + np.sum(motor_loss) * dt + battery_loss + friction
    assert min(np.sum(motor_loss), battery_loss, friction) > 0  # every loss is there
    assert abs(engine + chemical - used) <= 1e-6 * (engine + abs(chemical))
    # and the motor's share of braking is what the blending allows
    braking = pw < 0
    assert np.all(motor[braking] >= pt.motor_brake_share * pw[braking] * eta_d - 1e-9)


def test_an_imported_fastsim_hybrid_conserves_energy_with_its_aux_load_and_rotating_wheels(tmp_path):
    """A FASTSim-layout hybrid (tests/data; a power-curve motor, a non-convex fuel table, start-stop, a 700 W
    auxiliary load, the wheels' inertia): the wheel work is the kinetic energy of the inertial mass plus drag and
    rolling, and the electric side balances with the auxiliary energy counted apart (to 1e-6)."""
    from pathlib import Path

    from pareto_shev.model.files.fastsim_writer import import_fastsim

    path, _ = import_fastsim(Path(__file__).parents[1] / "data" / "fastsim_small_hybrid.yaml", tmp_path / "h.toml")
    sc = with_controller(
        default_scenario().replace(
            powertrain=str(path), soc_initial=0.6, duration_s=400.0, weights=Weights(0.5, 0.5, 0.0)
        ),
        objectives="energy",
        soc_ref=0.6,
    )
    result = run_loop(sc, energy_kpi=False)
    assert result.ok and result.summary["fallbacks"] == 0
    assert_plant_limits(result.trajectory, sc)
    traj, pt, dt = result.trajectory, powertrain_of(sc), sc.controller.dt_s
    inp, rl = traj.iloc[:-1], pt.road_load
    v = traj.speed_mps.to_numpy()
    vp = 0.5 * (v[:-1] + v[1:])
    kinetic = 0.5 * rl.inertial_mass_kg * (v[-1] ** 2 - v[0] ** 2) / 1000.0
    resist = np.sum((rl.quadratic_n_per_mps2 * vp**2 + rl.constant_n(0.0)) * vp) * dt / 1000.0
    wheel = np.sum(inp.wheel_power_kw.to_numpy()) * dt
    assert wheel == pytest.approx(kinetic + resist, rel=1e-9)
    assert rl.rotating_mass_kg > 20
    s = result.summary
    aux = pt.aux_load_w / 1000.0 * dt * len(inp)
    assert s["aux_energy_kj"] == pytest.approx(aux) and aux > 0
    pw, motor = inp.wheel_power_kw.to_numpy(), inp.motor_power_kw.to_numpy()
    eta_d = pt.driveline_efficiency
    driveline = np.where(pw >= 0, pw / eta_d - pw, pw * eta_d - pw)
    motor_loss = pt.motor.electric_kw(motor) - motor
    soc, current = traj.soc.to_numpy()[:-1], inp.battery_current_a.to_numpy()
    chemical = pt.battery.chemical_energy_kj(traj.soc.to_numpy(), current, dt)
    friction = -np.sum(inp.brake_power_kw.to_numpy()) * dt
    engine = np.sum(inp.engine_power_kw.to_numpy()) * dt
    used = (
        wheel + np.sum(driveline) * dt + np.sum(motor_loss) * dt + pt.battery.loss_kj(current, soc, dt) + friction + aux
    )
    assert abs(engine + chemical - used) <= 1e-6 * (engine + abs(chemical))
    assert s["engine_starts"] >= 1  # the engine switched (start-stop from FASTSim's minimum on-time)
