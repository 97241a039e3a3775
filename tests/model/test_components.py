"""The powertrain's components against their formulas, brute force and each other (numpy and casadi alike)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.config.parameters import Battery, Engine, Vehicle
from pareto_shev.config.scenario import default_scenario
from pareto_shev.model.components.battery import ConstantBattery, next_soc
from pareto_shev.model.components.genset import PolynomialGenset, genset_from_engine_map
from pareto_shev.model.components.road_load import CoastDownRoadLoad, PhysicalRoadLoad
from pareto_shev.model.components.tables import Table1D, Table2D
from pareto_shev.model.components.vehicle import traction_force_n, wheel_power_and_gradient
from pareto_shev.model.files.powertrain_file import load_powertrain, shipped_path
from pareto_shev.model.powertrain import paper_powertrain
from pareto_shev.model.scenario_powertrain import powertrain_of

B = Battery()
CB = ConstantBattery(params=B)
E = Engine()
V = Vehicle()
PAPER = paper_powertrain(V, E, B)
RL = PAPER.road_load
DDP = load_powertrain("ddp_shev")


@given(st.floats(-90.0, 90.0))
def test_current_formula_inverts_terminal_power(current):
    p = CB.power_at_current_kw(current)
    assert CB.current_a(p) == pytest.approx(current, abs=1e-9)
    # the paper's form of the same root
    paper = (B.open_circuit_voltage_v - math.sqrt(B.open_circuit_voltage_v**2 - 4 * B.resistance_ohm * p * 1000)) / (
        2 * B.resistance_ohm
    )
    assert CB.current_a(p) == pytest.approx(paper, abs=1e-6)


def test_table1_power_limits():
    # P_b = V I - R I^2 at +-90 A
    assert B.power_max_kw == pytest.approx((220.64 * 90 - 0.3757 * 8100) / 1000)
    assert B.power_min_kw == pytest.approx((-220.64 * 90 - 0.3757 * 8100) / 1000)
    assert E.power_max_kw == pytest.approx(105 * 112 / 1000)


@pytest.mark.parametrize("battery", [CB, DDP.battery], ids=["paper", "ddp_shev"])
@settings(max_examples=60, deadline=None)
@given(soc=st.floats(0.0, 1.0), dt=st.floats(0.1, 5.0))
def test_power_bounds_keep_soc_and_current_in_box(battery, soc, dt):
    soc = battery.soc_min + soc * (battery.soc_max - battery.soc_min)
    lo, hi = battery.power_bounds_kw(soc, dt)
    for p in (lo, hi):
        i = battery.current_a(p, soc)
        assert battery.current_min_a - 1e-9 <= i <= battery.current_max_a + 1e-9
        nxt = next_soc(battery, soc, i, dt)
        assert battery.soc_min - 1e-12 <= nxt <= battery.soc_max + 1e-12


@pytest.mark.parametrize("battery", [CB, DDP.battery], ids=["paper", "ddp_shev"])
def test_current_derivatives_match_finite_differences(battery):
    p = np.linspace(-20, 15, 11)
    soc = np.full_like(p, 0.6)
    h = 1e-5
    fd = (battery.current_a(p + h, soc) - battery.current_a(p - h, soc)) / (2 * h)
    np.testing.assert_allclose(battery.current_derivative_a_per_kw(p, soc), fd, rtol=1e-6)
    away = p[np.abs(p) > 0.5]  # the curvature jumps at 0 where the charge and discharge resistances differ
    s = np.full_like(away, 0.6)
    i = battery.current_a
    fd2 = (i(away + 1e-3, s) - 2 * i(away, s) + i(away - 1e-3, s)) / 1e-6
    np.testing.assert_allclose(battery.current_curvature_a_per_kw2(away, s), fd2 / 2, rtol=1e-4)


def test_the_currents_soc_slope_is_the_chain_rule_through_the_tables():
    # I = (V - sqrt(V^2 - 4 R P)) / (2 R): dI/dSOC = dI/dV V'(SOC) + dI/dR R'(SOC), the tables' cell slopes
    b = DDP.battery
    p = np.array([-20.0, -8.0, -1.0, 0.5, 6.0, 15.0])
    soc = np.array([0.41, 0.52, 0.6113, 0.645, 0.6987, 0.58])  # inside cells, not on grid points

    def cell_slope(table, x):
        xs, ys = np.asarray(table.x), np.asarray(table.y)
        i = np.searchsorted(xs, x) - 1
        return (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])

    v = b.ocv_v(soc)
    r = np.where(p >= 0, b.resistance_discharge(soc), b.resistance_charge(soc))
    r_slope = np.where(p >= 0, cell_slope(b.resistance_discharge, soc), cell_slope(b.resistance_charge, soc))
    root = np.sqrt(v * v - 4.0 * r * p * 1000.0)
    current = (v - root) / (2.0 * r)
    expected = (1.0 - v / root) / (2.0 * r) * cell_slope(b.ocv, soc) + (p * 1000.0 / (r * root) - current / r) * r_slope
    np.testing.assert_allclose(b.current_terms(p, soc)[3], expected, rtol=1e-5)
    assert np.all(CB.current_terms(p, soc)[3] == 0.0)  # the paper's battery: constant OCV and resistance


def test_ddp_battery_is_the_source_pack():
    b = DDP.battery
    assert b.ocv_v(0.6) == pytest.approx(51 * 3.35957734516711)
    assert b.ocv_v(0.625) == pytest.approx(51 * (3.35957734516711 + 3.36684827133382) / 2)  # linear interpolation
    assert b.resistance_ohm(0.6, 1.0) == pytest.approx(0.003 * 51 / 2 * 1.046)
    assert b.capacity_ah == 21.6 and (b.current_min_a, b.current_max_a) == (-216.0, 216.0)
    assert (b.soc_min, b.soc_max) == (0.4, 0.8)
    # the energy drawn is the integral of V_oc(SOC) I, not Q V_oc(SOC(0)) times the SOC change
    soc = np.array([0.7, 0.6, 0.5])
    current = np.array([10.0, 10.0])
    assert b.chemical_energy_kj(soc, current, 1.0) == pytest.approx((b.ocv_v(0.7) + b.ocv_v(0.6)) * 10 / 1000)


@given(st.floats(0.0, 11.76))
def test_operating_line_gives_power_within_limits(p):
    w, tau = PAPER.genset.operating_point(p)
    assert w * tau / 1000 == pytest.approx(p, abs=1e-9)
    assert E.speed_min_radps <= w <= E.speed_max_radps + 1e-9
    assert E.torque_min_nm <= tau <= E.torque_max_nm + 1e-9


def test_operating_line_table_and_bad_table():
    e = Engine(operating_line_power_kw=(0.0, 5.0, 10.0), operating_line_speed_radps=(50.0, 70.0, 100.0))
    w, tau = paper_powertrain(V, e, B).genset.operating_point(5.0)
    assert (w, tau) == pytest.approx((70.0, 5000 / 70))
    with pytest.raises(ValueError, match="operating_line_power_kw"):
        Engine(operating_line_power_kw=(0.0, 11.0), operating_line_speed_radps=(50.0, 60.0))  # needs 183 N m


def test_fuel_maps():
    assert PAPER.genset.fuel_gps(0.0) == pytest.approx(0.0583)
    assert PAPER.genset.fuel_gps(10.0) == pytest.approx(0.0614 * 10 + 0.0583)
    g = DDP.genset
    x = 27.0 / 54.74358974358974
    assert g.fuel_gps(27.0) == pytest.approx(3.17499209 * x**2 + 1.685491 * x + 0.17999602)
    d1, d2 = g.derivatives(np.array([27.0]))
    h = 1e-4
    assert d1[0] == pytest.approx((g.fuel_gps(27.0 + h) - g.fuel_gps(27.0 - h)) / (2 * h), rel=1e-7)
    assert d2[0] == pytest.approx(2 * 3.17499209 / 54.74358974358974**2)
    # the marginal fuel rises several-fold from low to full power (the source's convex genset)
    assert g.derivatives(np.array([54.7]))[0][0] / g.derivatives(np.array([0.0]))[0][0] > 4


def test_a_fuel_curve_the_controller_cannot_use_is_refused():
    with pytest.raises(ValueError, match="not convex"):
        PolynomialGenset(coefficients_gps=(0.2, 2.0, -1.0), power_scale_kw=50.0, power_max_kw=50.0)


def test_optimal_operating_line_of_a_known_engine_map():
    """fuel = 0.1 + 0.08 P + 1e-5 w^2 (P the shaft power): at every power the least fuel is at the lowest speed
    that reaches it (torque capped at 200 N m), so the line is w = max(w_idle, 1000 P / 200)."""
    speeds = tuple(np.linspace(50.0, 600.0, 56))
    torques = tuple(np.linspace(0.0, 250.0, 51))
    fuel = tuple(tuple(0.1 + 0.08 * w * t / 1000 + 1e-5 * w * w for t in torques) for w in speeds)
    genset = genset_from_engine_map(
        Table2D(speeds, torques, fuel),
        0.95,
        Table1D((50.0, 600.0), (200.0, 200.0)),
        speed_idle_radps=80.0,
        points=21,
        speed_samples=2000,
    )
    p_el = np.asarray(genset.fuel.x)
    assert p_el[-1] == pytest.approx(0.95 * 600 * 200 / 1000, rel=1e-3)
    shaft = p_el / 0.95
    w_best = np.maximum(80.0, 1000 * shaft / 200)
    np.testing.assert_allclose(genset.speed_radps, w_best, rtol=2e-3, atol=0.3)
    np.testing.assert_allclose(genset.fuel.y, 0.1 + 0.08 * shaft + 1e-5 * w_best**2, rtol=2e-3)


def test_motor_map_interpolation_is_bilinear_and_mirrored():
    m = DDP.motor
    w_max = 8000 * math.pi / 30
    # a grid point, and the middle of a cell: the mean of its corners (bilinear)
    assert m.eta(w_max * 9 / 13, 60.0) == pytest.approx(0.91)
    mid = m.eta(w_max * 9.5 / 13, 45.0)
    assert mid == pytest.approx((0.86 + 0.91 + 0.86 + 0.91) / 4)
    assert m.eta(w_max * 9.5 / 13, -45.0) == mid
    # motoring draws P/eta, generating returns P eta
    assert m.electric_kw(30.0, 300.0) == pytest.approx(30.0 / m.eta(300.0, 100.0))
    assert m.electric_kw(-30.0, 300.0) == pytest.approx(-30.0 * m.eta(300.0, -100.0))
    assert m.mechanical_kw(m.electric_kw(-30.0, 300.0), 300.0) == pytest.approx(-30.0, abs=1e-9)
    assert m.torque_limit_nm(100.0) == 300.0 and m.torque_limit_nm(500.0) == pytest.approx(85000 / 500)


def test_casadi_and_numpy_evaluate_the_same_maps():
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(3)
    m, b = DDP.motor, DDP.battery
    for _ in range(200):
        w, p = rng.uniform(1.0, 900.0), rng.uniform(-60.0, 60.0)
        t_branch, r_branch = m.casadi_electric(ca, p, w)
        exact = m.electric_kw(p, w)
        assert float(max(t_branch, r_branch)) == pytest.approx(exact, rel=1e-12, abs=1e-12)
        soc, pb = rng.uniform(0.35, 0.85), rng.uniform(-35.0, 30.0)
        assert float(b.casadi_current(ca, pb, soc)) == pytest.approx(b.current_a(pb, soc), rel=1e-12)
        assert float(DDP.genset.casadi_fuel(ca, pb + 40)) == pytest.approx(DDP.genset.fuel_gps(pb + 40), rel=1e-12)


@given(st.floats(-5, 5), st.floats(0, 35), st.floats(-0.1, 0.1))
def test_midpoint_wheel_power_closes_kinetic_energy_balance(u, v, grade):
    dt, kappa = 1.0, 0.5
    v_next = v + dt * u
    vp = 0.5 * (v + v_next)
    for rl in (RL, DDP.road_load):
        resist = rl.quadratic_n_per_mps2 * vp**2 + rl.linear_n_per_mps * vp + rl.constant_n(grade)
        work = traction_force_n(rl, u, v, grade, kappa) * vp * dt
        assert work == pytest.approx(0.5 * rl.mass_kg * (v_next**2 - v**2) + resist * vp * dt, rel=1e-9, abs=1e-6)


def test_road_loads_against_their_formulas():
    assert RL.constant_n(0.0) == pytest.approx(1405 * 9.81 * 0.01)
    cd = CoastDownRoadLoad(mass_kg=1200, f0_n=76.11, f1_n_per_mps=2.957, f2_n_per_mps2=0.3664)
    assert traction_force_n(cd, 0.0, 20.0, 0.0, 0.0) == pytest.approx(76.11 + 2.957 * 20 + 0.3664 * 400)
    assert traction_force_n(cd, 0.0, 10.0, 0.05, 0.0) == pytest.approx(
        76.11 + 29.57 + 36.64 + 1200 * 9.81 * math.sin(math.atan(0.05))
    )
    with pytest.raises(ValueError, match="road_load.mass_kg"):
        PhysicalRoadLoad(mass_kg=-1.0, drag_coeff_n_per_mps2=0.5, rolling_coeff=0.01)


@pytest.mark.parametrize("rl", [RL, DDP.road_load], ids=["physical", "coast_down"])
def test_gradient_matches_finite_difference(rl):
    u = np.array([-2.0, 0.3, 1.5])
    v = np.array([3.0, 10.0, 25.0])
    c0 = np.full(3, 140.0)
    p, dpu, dpv, f, dfu, dfv = wheel_power_and_gradient(rl, u, v, c0, 0.5)
    h = 1e-6
    pu = (wheel_power_and_gradient(rl, u + h, v, c0, 0.5)[0] - wheel_power_and_gradient(rl, u - h, v, c0, 0.5)[0]) / (
        2 * h
    )
    pv = (wheel_power_and_gradient(rl, u, v + h, c0, 0.5)[0] - wheel_power_and_gradient(rl, u, v - h, c0, 0.5)[0]) / (
        2 * h
    )
    np.testing.assert_allclose(dpu, pu, rtol=1e-6)
    np.testing.assert_allclose(dpv, pv, rtol=1e-6)
    assert f[1] == pytest.approx(traction_force_n(rl, 0.3, 10.0, 0.0, 0.5) + 140.0 - rl.constant_n(0.0))


def test_the_paper_file_is_the_paper_tables():
    assert load_powertrain(str(shipped_path("paper"))) == powertrain_of(default_scenario())


def test_a_scenario_table_is_an_edit_of_the_paper_file():
    """The tables' defaults are read from ``paper.toml`` (its one source); an edited field changes that field only."""
    import dataclasses

    from pareto_shev.config.scenario import scenario_from_dict

    edited = powertrain_of(scenario_from_dict({"vehicle": {"mass_kg": 1500.0}, "battery": {"capacity_ah": 30.0}}))
    file = load_powertrain(str(shipped_path("paper")))
    expected = dataclasses.replace(
        file,
        road_load=dataclasses.replace(file.road_load, mass_kg=1500.0),
        battery=dataclasses.replace(file.battery, params=dataclasses.replace(file.battery.params, capacity_ah=30.0)),
    )
    assert edited == expected and edited != file


def test_compiled_motor_lines_equal_numpy_to_the_bit():
    from pareto_shev.model.files.powertrain_file import load_powertrain

    motor = load_powertrain("ddp_shev").motor
    rng = np.random.default_rng(3)
    mech = np.concatenate([rng.uniform(-90, 90, 200), [0.0, 0.05, -0.05, 0.1, -0.1, 85.0, -85.0]])
    speed = np.concatenate([rng.uniform(0, 900, 200), [0.0, 1e-4, 50.0, 400.0, 838.0, 2000.0, 10.0]])
    compiled = motor.lines(0.95, 0.7, mech, speed)
    reference = motor.lines_numpy(0.95, 0.7, mech, speed)
    for a, b in zip(compiled, reference):
        assert np.array_equal(a, b)


_GRID_SOC = tuple(float(x) for x in DDP.battery.ocv.x)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.floats(-30.0, 20.0), st.sampled_from([0.0, -0.0, 1e-300, -1e-300])),
            st.one_of(st.floats(0.0, 1.0), st.sampled_from(_GRID_SOC)),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_the_compiled_current_terms_are_the_numpy_ones_to_the_last_bit(points):
    # the controller's linearisation of a tabulated battery, every solve: compiled, it must not move a run
    p = np.array([a for a, _ in points])
    soc = np.array([b for _, b in points])
    fast, ref = DDP.battery.current_terms(p, soc), DDP.battery.current_terms_numpy(p, soc)
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_array_equal(a, b)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=8), st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=12))
def test_the_gensets_horner_is_numpys_polyval_to_the_last_bit(coefficients, x):
    from pareto_shev.model.components.genset import _horner

    c, xs = np.array(coefficients), np.array(x)
    np.testing.assert_array_equal(_horner(xs, c), np.polynomial.polynomial.polyval(xs, c))
