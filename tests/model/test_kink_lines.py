"""The controller's line across a map's kink (``motor.with_kink_line``): where the plan is near a grid line of
the motor map across which P_el(P_m)'s slope rises, the tangent of the cell across it at the kink; exact at the
plan and at the kink, never above the map at the plan."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pareto_shev.model.components.motor import INACTIVE_MARGIN_KW, ConstantEfficiencyMotor, with_kink_line
from pareto_shev.model.files.powertrain_file import load_powertrain

MOTOR = load_powertrain("ddp_shev").motor
H = 1e-4


def lines_at(motor, mech_kw: float, speed: float):
    m, w = np.array([mech_kw]), np.array([speed])
    lines = motor.plan_lines(1.0, 1.0, m * 1000.0, w)  # driveline 1, all braking by the motor: P_w = P_m
    return [float(x[0]) for x in with_kink_line(lines, motor.electric_kw, motor.power_breaks_kw(w), 1.0, 1.0, m, w)]


def one_sided(motor, p: float, w: float) -> tuple[float, float]:
    e = motor.electric_kw(np.array([p - H, p, p + H]), np.full(3, w))
    return (e[1] - e[0]) / H, (e[2] - e[1]) / H


def test_below_a_convex_kink_the_line_is_the_next_cells_tangent_at_the_kink():
    w = 300.0  # rad/s: the 30 N m grid line is at 9 kW
    b = 30.0 * w / 1000.0
    s_lo, s_hi = one_sided(MOTOR, b, w)
    assert s_hi > s_lo * 1.05  # a convex kink of the shipped map
    st_, it, sr, ir, sk, ik = lines_at(MOTOR, 7.8, w)  # 26 N m: the cell below
    e_plan, e_kink = MOTOR.electric_kw(7.8, w), MOTOR.electric_kw(b, w)
    assert st_ * 7.8 + it == pytest.approx(e_plan, rel=1e-9)  # the plan's own tangent, unchanged
    assert sk * b + ik == pytest.approx(e_kink, rel=1e-9)
    assert sk == pytest.approx(s_hi, rel=1e-3)
    assert sk * 7.8 + ik <= e_plan  # the model is exact at the plan
    assert max(st_ * 9.6 + it, sk * 9.6 + ik) == pytest.approx(MOTOR.electric_kw(9.6, w), rel=2e-3)  # beyond
    assert st_ * 9.6 + it < MOTOR.electric_kw(9.6, w) - 0.05  # which the plan's tangent alone misses


def test_on_the_kink_the_plan_gets_both_one_sided_tangents():
    w = 300.0
    b = 30.0 * w / 1000.0
    s_lo, s_hi = one_sided(MOTOR, b, w)
    st_, it, _, _, sk, ik = lines_at(MOTOR, b, w)
    e = MOTOR.electric_kw(b, w)
    assert st_ == pytest.approx(s_lo, rel=1e-3) and sk == pytest.approx(s_hi, rel=1e-3)
    for d in (-0.3, -0.05, 0.05, 0.3):  # their maximum is the map to second order either side
        model = max(st_ * (b + d) + it, sk * (b + d) + ik)
        assert model == pytest.approx(MOTOR.electric_kw(b + d, w), abs=0.05 * d * d + 1e-9)
    assert max(st_ * b + it, sk * b + ik) == pytest.approx(e, rel=1e-9)


def test_generating_plans_see_the_kinks_below_zero():
    w = 300.0
    st_, it, sr, ir, sk, ik = lines_at(MOTOR, -7.8, w)
    b = -30.0 * w / 1000.0
    assert sk * b + ik == pytest.approx(MOTOR.electric_kw(b, w), rel=1e-9)
    assert sk * -7.8 + ik <= MOTOR.electric_kw(-7.8, w) + 1e-9


def test_a_motor_without_kinks_gets_a_line_its_tangent_implies():
    motor = ConstantEfficiencyMotor(efficiency=0.9)
    for p in (5.0, -5.0):
        st_, it, sr, ir, sk, ik = lines_at(motor, p, 100.0)
        s, i = (st_, it) if p > 0 else (sr, ir)
        assert sk == s and ik == i - INACTIVE_MARGIN_KW


@settings(max_examples=400, deadline=None)
@given(p=st.floats(-40.0, 60.0), w=st.floats(20.0, 800.0))
@example(p=0.5625, w=20.0)  # found by hypothesis: 28 N m at 20 rad/s, 0.0375 kW below the 30 N m kink
def test_the_model_is_exact_at_the_plan_on_either_branch(p, w):
    """The maximum of the lines (as the energy set's QP bounds P_e + P_b) equals P_el at the plan's point: the kink
    line never cuts it off (within 0.05 kW of a kink both lines pass through the kink: exact to second order)."""
    if abs(p) > MOTOR.power_limit_kw(w) or abs(p) < 0.2:
        return
    st_, it, sr, ir, sk, ik = lines_at(MOTOR, p, w)
    model = max(st_ * p + it, sr * p + ir, sk * p + ik)
    breaks = MOTOR.power_breaks_kw(np.array([w]))[0]
    b = float(breaks[np.argmin(np.abs(breaks - p))])
    second_order = 0.0
    if abs(p - b) <= 0.05:  # on a kink: both lines pass through the kink, not the plan: the curve's own bend
        e_b, e_mid, e_p = (MOTOR.electric_kw(x, w) for x in (b, 0.5 * (b + p), p))
        second_order = 3.0 * abs(e_p - 2.0 * e_mid + e_b)  # 1.5 x e" (p - b)^2 / 2 (the bend on the plan side)
    assert model == pytest.approx(MOTOR.electric_kw(p, w), rel=1e-6, abs=1e-9 + second_order)


def test_the_compiled_kink_lines_equal_their_numpy_reference_to_the_last_bit():
    rng = np.random.default_rng(0)
    eta_d, share = 0.95, 0.7
    for i in range(400):
        speed = rng.uniform(0.0, 700.0, 10)
        if i % 3 == 0:  # plans on and near the kinks
            torque = rng.choice(MOTOR.signed_torques_nm, 10) + rng.choice([0.0, 1e-4, -0.05, 2.0], 10)
            mech = torque * np.maximum(speed, 1e-3) / 1000.0
            wheel = 1000.0 * np.where(mech >= 0, mech * eta_d, mech / (share * eta_d))
        else:
            wheel = rng.uniform(-40e3, 60e3, 10)
        lines = MOTOR.plan_lines(eta_d, share, wheel, speed)
        compiled = MOTOR.plan_kink_lines(eta_d, share, wheel, speed, lines)
        reference = MOTOR.plan_kink_lines_numpy(eta_d, share, wheel, speed, lines)
        for a, b in zip(compiled, reference):
            np.testing.assert_array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-20e3, 40e3), st.floats(0.0, 600.0)), min_size=1, max_size=12), st.booleans())
def test_a_maps_line_speed_slopes_are_the_differences_of_its_lines_in_the_speed(points, kinked):
    """The compiled slopes are the numpy path's lines (``plan_lines``, ``plan_kink_lines_numpy``) at the speeds either
    side, each line's value at the plan's wheel power differenced (forward near standstill)."""
    from pareto_shev.model.components.motor import SPEED_STEP_RADPS

    eta_d, share = 0.95, 0.8
    p = np.array([x for x, _ in points])
    w = np.array([y for _, y in points])
    got = MOTOR.plan_line_speed_slopes(eta_d, share, p, w, kinked)
    lo = np.maximum(w - SPEED_STEP_RADPS, 0.0)
    hi = lo + 2 * SPEED_STEP_RADPS
    values = []
    for at in (hi, lo):
        lines = MOTOR.plan_lines(eta_d, share, p, at)
        if kinked:
            lines = MOTOR.plan_kink_lines_numpy(eta_d, share, p, at, lines)
        values.append([lines[i] * p / 1000.0 + lines[i + 1] for i in range(0, len(lines), 2)])
    assert len(got) == (3 if kinked else 2)
    for g, a, b in zip(got, *values):
        np.testing.assert_allclose(g, (a - b) / (hi - lo), rtol=1e-7, atol=1e-9)


def test_a_motor_that_does_not_depend_on_the_speed_has_no_line_speed_slopes():
    m = ConstantEfficiencyMotor(efficiency=0.9)
    for kinked in (False, True):
        slopes = m.plan_line_speed_slopes(0.95, 0.8, np.array([5e3, -3e3]), np.array([100.0, 50.0]), kinked)
        assert len(slopes) == (3 if kinked else 2) and all((s == 0).all() for s in slopes)
