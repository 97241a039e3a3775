"""The horizon problem's drivetrain lines are exact to first order at the plan: in the acceleration and in the speed,
on a mapped motor (whose P_el depends on the motor speed at a given power) as on constant efficiencies."""

from __future__ import annotations

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.horizon.step_layout import MOTORING_U, MOTORING_V
from pareto_shev.control.mompc import MompcController
from pareto_shev.model.components.vehicle import speed_factor, wheel_power_and_gradient
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.closed_loop import simulate
from pareto_shev.simulation.energy_value import with_energy_price
from tests.helpers import with_controller, with_energy_settings

STEP = 1e-4  # of the differences of the exact function [m/s^2, m/s]


def _scenario(powertrain: str, objectives: str):
    sc = default_scenario().replace(
        powertrain=powertrain, duration_s=75, soc_initial=0.6, weights=Weights(0.5, 0.5, 0.0)
    )
    sc = with_energy_settings(with_controller(sc, objectives=objectives, soc_ref=0.6), energy_price_g_per_soc=900.0)
    return with_energy_price(sc)


def _exact_electric_kw(pt, kappa, c0, u, v):
    """P_e + P_b the powertrain needs at acceleration u and speed v at a step's start (the plant's own function)."""
    power = wheel_power_and_gradient(pt.road_load, np.array([u]), np.array([v]), np.array([c0]), kappa)[0][0]
    return pt.electric_kw(power / 1000.0, v + kappa * u)


def _derivatives(f, x):
    """(central difference, whether the one-sided ones agree: no kink within the step)."""
    lo, mid, hi = f(x - STEP), f(x), f(x + STEP)
    left, right = (mid - lo) / STEP, (hi - mid) / STEP
    return (hi - lo) / (2 * STEP), abs(left - right) <= 1e-3 * max(1.0, abs(left))


@pytest.mark.parametrize("powertrain, objectives", [("ddp_shev", "energy"), ("ddp_shev", "paper"), ("paper", "energy")])
def test_the_traction_line_is_tangent_to_the_exact_power_in_acceleration_and_speed(powertrain, objectives):
    sc = _scenario(powertrain, objectives)
    ctrl = MompcController(sc)
    simulate(sc, controller=ctrl)  # a cruise at 75 s of UDDS: every step motoring
    values, bar = ctrl.last_problem()
    case = resolve_case(sc)
    pt, kappa = case.powertrain, speed_factor(sc.controller.wheel_power_speed, sc.controller.dt_s)
    c0 = pt.road_load.constant_n(np.zeros(ctrl.n))
    checked = 0
    for k in range(1, ctrl.n):  # k = 0: the speed is measured, its coefficient is not a decision's
        u, v = float(bar["u"][k]), float(bar["v"][k])
        power = wheel_power_and_gradient(pt.road_load, np.array([u]), np.array([v]), c0[k : k + 1], kappa)[0][0]
        if power < 500.0:
            continue
        du, smooth_u = _derivatives(lambda x, c=c0[k], v=v: _exact_electric_kw(pt, kappa, c, x, v), u)
        dv, smooth_v = _derivatives(lambda x, c=c0[k], u=u: _exact_electric_kw(pt, kappa, c, u, x), v)
        if not (smooth_u and smooth_v):
            continue  # on a grid line of the map: no derivative to match
        assert values[MOTORING_U][k] == pytest.approx(du, rel=2e-3), k
        assert values[MOTORING_V][k] == pytest.approx(dv, rel=2e-3), k
        checked += 1
    assert checked >= 4
