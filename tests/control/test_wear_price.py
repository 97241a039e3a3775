"""The battery's wear as a price in the energy set (``controller.energy.wear_price_g_per_ppm``): the QP's model
against the law it stands for, the exact problem's term against numpy, and the life rising with the price."""

from __future__ import annotations

import numpy as np
import pytest

import pareto_shev as ps
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.control.objective_sets import WEAR_CURRENT_FLOOR_C, wear_terms
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery_life import CASADI_ABS_SMOOTHING_A, SeverityLife
from pareto_shev.model.files.powertrain_file import load_powertrain


def test_the_wear_slope_is_the_derivative_of_the_wear_away_from_bs_points():
    life = SeverityLife()
    amps = np.array([-200.0, -60.0, -3.0, 0.5, 5.0, 30.0, 90.0, 150.0, 250.0])  # none at a point of B (Q_b c_j)
    h = 1e-5
    numeric = (life.step_wear(amps + h, 1.0, 21.6) - life.step_wear(amps - h, 1.0, 21.6)) / (2 * h)
    assert np.allclose(np.sign(amps) * numeric, life.step_wear_slope(amps, 1.0, 21.6), rtol=1e-6)


def test_the_exact_problems_wear_is_the_law():
    import casadi as ca

    life = SeverityLife()
    x = ca.SX.sym("i")
    f = ca.Function("wear", [x], [life.casadi_step_wear(ca, x, 1.0, 21.6)])
    for amps in (-250.0, -43.2, -5.0, 1.0, 10.8, 50.0, 129.6, 216.0, 300.0):
        exact = float(life.step_wear(np.array([amps]), 1.0, 21.6)[0])
        near = np.array([abs(amps), abs(amps) - CASADI_ABS_SMOOTHING_A])  # either side of a point of B
        bound = CASADI_ABS_SMOOTHING_A * float(np.max(life.step_wear_slope(near, 1.0, 21.6))) * 1.01
        assert abs(float(f(amps)) - exact) <= bound, amps  # |I| smoothed by 0.01 A, nothing else differs
        assert float(f(amps)) < exact  # the smoothed |I| is below |I|


@pytest.mark.parametrize("name", ["paper", "ddp_shev"])
def test_the_qp_model_has_the_wears_slope_at_the_plan_and_is_convex(name):
    """d/dP (wq P^2 + ql P) at the plan = psi'(|I|) sign(I) dI/dP: the exact problem's first-order term."""
    pt = load_powertrain(name)
    pb_bar = np.array([-25.0, -8.0, -0.01, 0.02, 3.0, 12.0, 30.0])
    current, i1, _, _ = pt.battery.current_terms(pb_bar, np.full(pb_bar.size, 0.6))
    wq, ql = wear_terms(pt, current, i1, pb_bar, 1.0)
    assert np.all(wq > 0)
    capacity_ah = pt.battery.capacity_c / 3600.0
    slope = pt.battery_life.step_wear_slope(current, 1.0, capacity_ah) * np.sign(current) * i1
    away = np.abs(current) >= WEAR_CURRENT_FLOOR_C * capacity_ah
    assert away.sum() >= 5
    assert np.allclose((2 * wq * pb_bar + ql)[away], slope[away], rtol=1e-12)


def test_a_negative_wear_price_is_refused_naming_the_field():
    with pytest.raises(ConfigError, match=r"controller.energy.wear_price_g_per_ppm: -1.0 is outside \[0"):
        scenario_from_dict({"controller": {"objectives": "energy", "energy": {"wear_price_g_per_ppm": -1.0}}})


def test_a_wear_price_buys_battery_life_at_a_fuel_cost():
    """On 200 s of UDDS (ddp_shev, energy set) the life rises with the price and the equivalent fuel with it."""
    lives, fuels = [], []
    for price in (0.0, 1.0, 5.0):
        sc = scenario_from_dict(
            {
                "powertrain": "ddp_shev",
                "duration_s": 200,
                "weights": [0.3, 0.6, 0.1],
                "controller": {"objectives": "energy", "energy": {"wear_price_g_per_ppm": price}},
            }
        )
        s = ps.run(sc).summary
        assert s["fallbacks"] == 0
        lives.append(s["battery_life_km"])
        fuels.append(s["fuel_equivalent_g"])
    assert lives[0] < lives[1] < lives[2], lives
    assert fuels[0] < fuels[2], fuels
