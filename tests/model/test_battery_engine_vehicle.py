from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pareto_shev.config.parameters import Battery, Engine, Vehicle
from pareto_shev.model import battery as bat
from pareto_shev.model import engine as eng
from pareto_shev.model.vehicle import traction_force_n, wheel_power_and_gradient, wheel_power_w

B = Battery()
E = Engine()
V = Vehicle()


@given(st.floats(-90.0, 90.0))
def test_current_formula_inverts_terminal_power(current):
    p = bat.power_kw(B, current)
    assert bat.current_a(B, p) == pytest.approx(current, abs=1e-9)
    # the paper's form of the same root
    paper = (B.open_circuit_voltage_v - math.sqrt(B.open_circuit_voltage_v**2 - 4 * B.resistance_ohm * p * 1000)) / (
        2 * B.resistance_ohm
    )
    assert bat.current_a(B, p) == pytest.approx(paper, abs=1e-6)


def test_table1_power_limits():
    # P_b = V I - R I^2 at +-90 A
    assert B.power_max_kw == pytest.approx((220.64 * 90 - 0.3757 * 8100) / 1000)
    assert B.power_min_kw == pytest.approx((-220.64 * 90 - 0.3757 * 8100) / 1000)
    assert E.power_max_kw == pytest.approx(105 * 112 / 1000)


@given(st.floats(0.3, 0.8), st.floats(0.1, 5.0))
def test_power_bounds_keep_soc_and_current_in_box(soc, dt):
    lo, hi = bat.power_bounds_kw(B, soc, dt)
    for p in (lo, hi):
        i = bat.current_a(B, p)
        assert B.current_min_a - 1e-9 <= i <= B.current_max_a + 1e-9
        nxt = bat.next_soc(B, soc, i, dt)
        assert B.soc_min - 1e-12 <= nxt <= B.soc_max + 1e-12


def test_derivative_matches_finite_difference():
    p = np.linspace(-20, 15, 11)
    h = 1e-5
    fd = (bat.current_a_vec(B, p + h) - bat.current_a_vec(B, p - h)) / (2 * h)
    np.testing.assert_allclose(bat.current_derivative_a_per_kw(B, p), fd, rtol=1e-6)


@given(st.floats(0.0, 11.76))
def test_operating_line_gives_power_within_limits(p):
    w, tau = eng.operating_point(E, p)
    assert w * tau / 1000 == pytest.approx(p, abs=1e-9)
    assert E.speed_min_radps <= w <= E.speed_max_radps + 1e-9
    assert E.torque_min_nm <= tau <= E.torque_max_nm + 1e-9


def test_operating_line_table_and_bad_table():
    e = Engine(operating_line_power_kw=(0.0, 5.0, 10.0), operating_line_speed_radps=(50.0, 70.0, 100.0))
    w, tau = eng.operating_point(e, 5.0)
    assert (w, tau) == pytest.approx((70.0, 5000 / 70))
    with pytest.raises(ValueError, match="operating_line_power_kw"):
        Engine(operating_line_power_kw=(0.0, 11.0), operating_line_speed_radps=(50.0, 60.0))  # needs 183 N m


def test_fuel_map_is_linear_with_idle():
    assert eng.fuel_rate_gps(E, 0.0) == pytest.approx(0.0583)
    assert eng.fuel_rate_gps(E, 10.0) == pytest.approx(0.0614 * 10 + 0.0583)


@given(st.floats(-5, 5), st.floats(0, 35), st.floats(-0.1, 0.1))
def test_midpoint_wheel_power_closes_kinetic_energy_balance(u, v, grade):
    dt, kappa = 1.0, 0.5
    v_next = v + dt * u
    vp = 0.5 * (v + v_next)
    resist = V.drag_coeff_n_per_mps2 * vp**2 + V.mass_kg * V.gravity_mps2 * (
        V.rolling_coeff * math.cos(math.atan(grade)) + math.sin(math.atan(grade))
    )
    work = wheel_power_w(V, u, v, grade, kappa) * dt
    assert work == pytest.approx(0.5 * V.mass_kg * (v_next**2 - v**2) + resist * vp * dt, rel=1e-9, abs=1e-6)


def test_gradient_matches_finite_difference():
    u = np.array([-2.0, 0.3, 1.5])
    v = np.array([3.0, 10.0, 25.0])
    res = np.full(3, 140.0)
    p, dpu, dpv, f, dfu, dfv = wheel_power_and_gradient(V, u, v, res, 0.5)
    h = 1e-6
    pu = (wheel_power_and_gradient(V, u + h, v, res, 0.5)[0] - wheel_power_and_gradient(V, u - h, v, res, 0.5)[0]) / (
        2 * h
    )
    pv = (wheel_power_and_gradient(V, u, v + h, res, 0.5)[0] - wheel_power_and_gradient(V, u, v - h, res, 0.5)[0]) / (
        2 * h
    )
    np.testing.assert_allclose(dpu, pu, rtol=1e-6)
    np.testing.assert_allclose(dpv, pv, rtol=1e-6)
    assert f[1] == pytest.approx(traction_force_n(V, 0.3, 10.0, 0.0, 0.5) + 140.0 - V.mass_kg * V.gravity_mps2 * 0.01)
