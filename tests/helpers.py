"""Helpers shared by the tests (fixtures are in conftest.py)."""

from __future__ import annotations

import dataclasses


def with_controller(scenario, **changes):
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, **changes))


def with_energy_settings(scenario, **changes):
    """``scenario`` with the energy objective set's settings (``[controller.energy]``) changed."""
    c = scenario.controller
    own = dataclasses.replace(c.set_settings("energy"), **changes)
    return dataclasses.replace(scenario, controller=c.with_set_settings("energy", own))


def assert_plant_limits(traj, sc):
    """Every limit of the run's own powertrain holds on its trajectory (the paper's tables for "paper", the file's
    numbers for a powertrain file)."""
    import math

    from pareto_shev.model.scenario_powertrain import powertrain_of

    pt = powertrain_of(sc)
    b, g = pt.battery, pt.genset
    inp = traj.iloc[:-1]
    assert inp.battery_current_a.between(b.current_min_a - 1e-7, b.current_max_a + 1e-7).all()
    assert traj.soc.between(b.soc_min - 1e-9, b.soc_max + 1e-9).all()
    assert inp.engine_power_kw.between(-1e-9, g.power_max_kw + 1e-9).all()
    for column, low, high in (
        ("engine_speed_radps", "speed_min_radps", "speed_max_radps"),
        ("engine_torque_nm", "torque_min_nm", "torque_max_nm"),
    ):
        lo, hi = getattr(g, low, 0.0), getattr(g, high, math.nan)  # a genset without that box states none
        if column in inp and math.isfinite(hi):
            assert inp[column].between(lo - 1e-9, hi + 1e-9).all(), column
    assert traj.speed_mps.between(0, pt.speed_limit_mps + 1e-9).all()
    assert (inp.brake_power_kw <= 0).all()
