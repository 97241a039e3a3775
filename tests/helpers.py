"""Helpers shared by the tests (fixtures are in conftest.py)."""

from __future__ import annotations

import dataclasses


def with_controller(scenario, **changes):
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, **changes))


def assert_plant_limits(traj, sc):
    b, e, v = sc.battery, sc.engine, sc.vehicle
    inp = traj.iloc[:-1]
    assert inp.battery_current_a.between(b.current_min_a - 1e-7, b.current_max_a + 1e-7).all()
    assert traj.soc.between(b.soc_min - 1e-9, b.soc_max + 1e-9).all()
    assert inp.engine_power_kw.between(-1e-9, e.power_max_kw + 1e-9).all()
    assert inp.engine_speed_radps.between(e.speed_min_radps, e.speed_max_radps + 1e-9).all()
    assert inp.engine_torque_nm.between(e.torque_min_nm, e.torque_max_nm + 1e-9).all()
    assert traj.speed_mps.between(0, v.speed_max_mps + 1e-9).all()
    assert (inp.brake_power_kw <= 0).all()
