from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.config.scenario import default_scenario
from pareto_shev.model import battery as bat
from pareto_shev.model.plant import Plant, PlantState, electric_power_kw, request_power_kw
from tests.helpers import with_controller

SC = default_scenario()


def check_limits(plant: Plant, state: PlantState, nxt: PlantState, rec, grade: float) -> None:
    sc = plant.scenario
    b, e, v = sc.battery, sc.engine, sc.vehicle
    assert b.current_min_a - 1e-9 <= rec.battery_current_a <= b.current_max_a + 1e-9
    assert b.soc_min - 1e-12 <= nxt.soc <= b.soc_max + 1e-12
    assert -1e-12 <= rec.engine_power_kw <= e.power_max_kw + 1e-12
    assert e.speed_min_radps <= rec.engine_speed_radps <= e.speed_max_radps + 1e-9
    assert e.torque_min_nm <= rec.engine_torque_nm <= e.torque_max_nm + 1e-9
    assert 0.0 <= nxt.speed_mps <= v.speed_max_mps + 1e-12
    assert rec.brake_power_kw <= 0.0


def check_balance(plant: Plant, rec, balance: str) -> None:
    eta, eta_m = plant.vehicle.driveline_efficiency, plant.vehicle.motor_efficiency
    assert rec.power_request_kw == pytest.approx(request_power_kw(rec.wheel_power_kw, eta), abs=1e-9)
    assert rec.power_request_kw == pytest.approx(rec.motor_power_kw + rec.brake_power_kw, abs=1e-9)
    elec = electric_power_kw(rec.motor_power_kw, eta_m, balance)
    assert rec.engine_power_kw + rec.battery_power_kw == pytest.approx(elec, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    speed=st.floats(0.0, 40.0),
    soc=st.floats(0.3, 0.8),
    accel=st.floats(-12.0, 12.0),
    pb=st.floats(-60.0, 60.0),
    grade=st.floats(-0.08, 0.08),
    balance=st.sampled_from(["physical", "paper"]),
)
def test_plant_never_violates_a_limit_and_balances_power(speed, soc, accel, pb, grade, balance):
    plant = Plant(with_controller(SC, power_balance=balance))
    state = PlantState(0.0, speed, soc)
    nxt, rec = plant.step(state, accel, pb, grade)
    check_limits(plant, state, nxt, rec, grade)
    check_balance(plant, rec, balance)
    # recursions
    assert nxt.soc == pytest.approx(soc - rec.battery_current_a * 1.0 / SC.battery.capacity_c, abs=1e-15)
    assert rec.battery_current_a == pytest.approx(bat.current_a(SC.battery, rec.battery_power_kw))
    assert nxt.position_m == pytest.approx(speed)
    assert nxt.speed_mps == pytest.approx(max(0.0, speed + rec.accel_mps2), abs=1e-12)
    # friction only where the battery is saturated and the engine off
    if rec.brake_power_kw < -1e-9:
        lo, _ = bat.power_bounds_kw(SC.battery, soc, 1.0)
        assert rec.battery_power_kw == pytest.approx(lo)
        assert rec.engine_power_kw == pytest.approx(0.0)
    # the applied acceleration is cut only when the command asked for more than the powertrain has
    if rec.accel_cut:
        assert rec.accel_mps2 < accel
        _, hi = bat.power_bounds_kw(SC.battery, soc, 1.0)
        assert rec.engine_power_kw + rec.battery_power_kw == pytest.approx(SC.engine.power_max_kw + hi, rel=1e-6)


def test_engine_takes_the_balance_battery_the_rest():
    plant = Plant(SC)
    state = PlantState(0.0, 10.0, 0.6)
    _, rec = plant.step(state, 0.5, 5.0, 0.0)
    demand = plant.electric_demand_kw(0.5, 10.0, 0.0)
    assert rec.engine_power_kw == pytest.approx(demand - 5.0)
    assert rec.battery_power_kw == pytest.approx(5.0)


def test_hard_braking_uses_friction_beyond_regeneration():
    plant = Plant(SC)
    _, rec = plant.step(PlantState(0.0, 30.0, 0.6), -4.0, -100.0, 0.0)
    assert rec.brake_power_kw < -10.0
    assert rec.battery_current_a == pytest.approx(SC.battery.current_min_a)
    assert rec.accel_mps2 == pytest.approx(-4.0)


def test_paper_balance_regenerates_above_unity():
    plant = Plant(with_controller(SC, power_balance="paper"))
    _, rec = plant.step(PlantState(0.0, 10.0, 0.6), -0.5, -100.0, 0.0)
    assert rec.brake_power_kw == 0.0
    assert rec.engine_power_kw + rec.battery_power_kw == pytest.approx(rec.motor_power_kw / 0.96)
