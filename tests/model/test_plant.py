from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.config.scenario import default_scenario
from pareto_shev.model.plant import Plant, PlantState
from tests.helpers import with_controller

SC = default_scenario()
DDP = default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6)


def check_limits(plant: Plant, state: PlantState, nxt: PlantState, rec, grade: float) -> None:
    pt = plant.pt
    b, g = pt.battery, pt.genset
    assert b.current_min_a - 1e-9 <= rec.battery_current_a <= b.current_max_a + 1e-9
    assert b.soc_min - 1e-12 <= nxt.soc <= b.soc_max + 1e-12
    assert -1e-12 <= rec.engine_power_kw <= g.power_max_kw + 1e-12
    if pt.name == "paper":  # the paper's engine has an operating line; ddp_shev's genset gives none
        e = plant.scenario.engine
        assert e.speed_min_radps <= rec.engine_speed_radps <= e.speed_max_radps + 1e-9
        assert e.torque_min_nm <= rec.engine_torque_nm <= e.torque_max_nm + 1e-9
    assert 0.0 <= nxt.speed_mps <= pt.speed_limit_mps + 1e-12
    assert rec.brake_power_kw <= 0.0
    force = rec.wheel_power_kw * 1000 / max(state.speed_mps + 0.5 * rec.accel_mps2, 1e-9)
    if state.speed_mps + 0.5 * rec.accel_mps2 > 0.1:
        assert force <= pt.traction_force_limit_n(state.speed_mps) * (1 + 1e-9) + 1e-6


def check_balance(plant: Plant, state: PlantState, rec) -> None:
    pt = plant.pt
    assert rec.power_request_kw == pytest.approx(pt.shaft_request_kw(rec.wheel_power_kw), abs=1e-9)
    assert rec.power_request_kw == pytest.approx(rec.motor_power_kw + rec.brake_power_kw, abs=1e-9)
    w = pt.motor_speed_radps(state.speed_mps + plant.kappa * rec.accel_mps2)
    elec = pt.motor.electric_kw(rec.motor_power_kw, w)
    assert rec.engine_power_kw + rec.battery_power_kw == pytest.approx(elec, abs=1e-7)


@settings(max_examples=300, deadline=None)
@given(
    speed=st.floats(0.0, 1.0),
    soc=st.floats(0.0, 1.0),
    accel=st.floats(-12.0, 12.0),
    pb=st.floats(-60.0, 60.0),
    grade=st.floats(-0.08, 0.08),
    case=st.sampled_from(["paper", "paper balance", "ddp_shev"]),
)
def test_plant_never_violates_a_limit_and_balances_power(speed, soc, accel, pb, grade, case):
    sc = {"paper": SC, "paper balance": with_controller(SC, power_balance="paper"), "ddp_shev": DDP}[case]
    plant = Plant(sc)
    b = plant.battery
    soc = b.soc_min + soc * (b.soc_max - b.soc_min)
    speed *= 40.0
    state = PlantState(0.0, speed, soc)
    nxt, rec = plant.step(state, accel, pb, grade)
    check_limits(plant, state, nxt, rec, grade)
    check_balance(plant, state, rec)
    # recursions
    assert nxt.soc == pytest.approx(soc - rec.battery_current_a * 1.0 / b.capacity_c, abs=1e-15)
    assert rec.battery_current_a == pytest.approx(b.current_a(rec.battery_power_kw, soc))
    assert nxt.position_m == pytest.approx(speed)
    assert nxt.speed_mps == pytest.approx(max(0.0, speed + rec.accel_mps2), abs=1e-12)
    blending = plant.pt.motor_brake_share < 1 and rec.wheel_power_kw < 0
    # friction only where the battery is saturated and the engine off, or for the blending's share
    if rec.brake_power_kw < -1e-9 and not blending:
        lo, _ = b.power_bounds_kw(soc, 1.0)
        assert rec.battery_power_kw == pytest.approx(lo)
        assert rec.engine_power_kw == pytest.approx(0.0)
    if blending:
        share = plant.pt.motor_brake_share
        assert rec.brake_power_kw <= (1 - share) * rec.power_request_kw + 1e-9
    # the applied acceleration is cut only when the command asked for more than the powertrain has
    if rec.accel_cut:
        assert rec.accel_mps2 < accel
        _, hi = b.power_bounds_kw(soc, 1.0)
        assert rec.engine_power_kw + rec.battery_power_kw == pytest.approx(plant.genset.power_max_kw + hi, rel=1e-6)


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


def test_a_command_at_the_supply_edge_is_not_reported_as_a_cut():
    """A plan exactly at engine + battery maximum overshoots it by rounding: the plant trims it by ulps
    without calling it a cut; a command well beyond is cut and reported."""
    plant = Plant(SC)
    state = PlantState(0.0, 15.0, 0.6)
    _, hi = plant.battery.power_bounds_kw(0.6, 1.0)
    supply = plant.pe_max + hi
    lo_a, hi_a = plant.accel_bounds(15.0, 0.0)
    for _ in range(200):  # bisection for the acceleration that asks exactly the supply
        mid = (lo_a + hi_a) / 2
        lo_a, hi_a = (mid, hi_a) if plant.electric_demand_kw(mid, 15.0, 0.0) <= supply else (lo_a, mid)
    edge = math.nextafter(lo_a, math.inf)  # one ulp beyond: asks more than the supply by rounding only
    assert plant.electric_demand_kw(edge, 15.0, 0.0) > supply
    _, rec = plant.step(state, edge, hi, 0.0)
    assert not rec.accel_cut and rec.accel_mps2 == pytest.approx(edge, abs=1e-12)
    _, rec = plant.step(state, edge + 0.5, hi, 0.0)
    assert rec.accel_cut and rec.accel_mps2 < edge + 0.5 - 0.4


def test_hard_braking_beyond_the_motors_envelope_goes_to_friction():
    """ddp_shev's motor generates at most min(300 N m, 85 kW) at its speed; with a battery that could take far more,
    braking at 8 m/s^2 from 20 m/s asks 0.7 x 192 kW of it: the envelope's 84 kW regenerate, friction the rest."""
    import dataclasses

    from pareto_shev.model.scenario_powertrain import Case, resolve_case

    sc = with_controller(default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6), soc_ref=0.6)
    pt = resolve_case(sc).powertrain
    big = dataclasses.replace(pt, battery=dataclasses.replace(pt.battery, current_min_a=-1000.0))
    plant = Plant(Case(sc, big))
    state = PlantState(0.0, 20.0, 0.6)
    _, rec = plant.step(state, -8.0, -200.0, 0.0)
    speed = big.motor_speed_radps(20.0 + plant.kappa * rec.accel_mps2)
    limit = big.motor.power_limit_kw(speed)
    assert 60.0 < limit < 85.0
    assert rec.motor_power_kw == pytest.approx(-limit, rel=1e-12)  # the envelope, not 0.7 of the request
    assert big.motor_brake_share * rec.power_request_kw < -limit - 20.0  # the blending alone would ask more
    assert rec.brake_power_kw == pytest.approx(rec.power_request_kw - rec.motor_power_kw, rel=1e-12)
    assert rec.battery_power_kw > big.battery.power_bounds_kw(0.6, 1.0)[0] + 1.0  # the battery was not the limit
