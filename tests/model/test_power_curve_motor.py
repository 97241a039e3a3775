"""The power-curve motor (FASTSim's electric machine): efficiency over the fraction of rated power."""

from __future__ import annotations

import numpy as np
import pytest

from pareto_shev.errors import ConfigError
from pareto_shev.model.components.power_curve_motor import PowerCurveMotor
from pareto_shev.model.components.tables import Table1D

CURVE = Table1D((0.0, 0.1, 0.4, 1.0), (0.85, 0.9, 0.94, 0.92))
MIRRORED = PowerCurveMotor(efficiency=CURVE, power_max_kw=50.0)
SIGNED = PowerCurveMotor(
    efficiency=Table1D((-1.0, 0.0, 0.1, 0.4, 1.0), (0.85, 0.85, 0.9, 0.94, 0.92)), power_max_kw=50.0
)


@pytest.mark.parametrize("mech", [0.0, 1.0, 5.0, 17.3, 20.0, 50.0, -3.0, -20.0, -50.0])
def test_electric_power_is_the_curve_and_the_inverse_inverts_it(mech):
    for motor in (MIRRORED, SIGNED):
        frac = mech / 50.0
        eta = float(np.interp(abs(frac) if motor is MIRRORED else frac, motor.efficiency.x, motor.efficiency.y))
        expected = mech / eta if mech >= 0 else mech * eta
        assert motor.electric_kw(mech) == pytest.approx(expected, rel=1e-14)
        assert motor.electric_kw(np.array([mech]))[0] == pytest.approx(expected, rel=1e-14)  # the array path
        assert motor.mechanical_kw(motor.electric_kw(mech)) == pytest.approx(mech, abs=1e-9)
    if mech < 0:  # generating: at |P| when mirrored, at the efficiency of zero power when the curve says so
        assert SIGNED.electric_kw(mech) == pytest.approx(0.85 * mech)


def test_the_tangent_lines_touch_the_curve_at_the_plan():
    wheel_w = np.array([12_000.0, -8_000.0])
    st, it, sr, ir = MIRRORED.plan_lines(0.97, 1.0, wheel_w, np.zeros(2))
    mech_t, mech_r = 12.0 / 0.97, -8.0 * 0.97
    assert st[0] * 12.0 + it[0] == pytest.approx(MIRRORED.electric_kw(mech_t), rel=1e-9)
    assert sr[1] * -8.0 + ir[1] == pytest.approx(MIRRORED.electric_kw(mech_r), rel=1e-9)
    h = 1e-4
    slope = (MIRRORED.electric_kw(mech_t + h) - MIRRORED.electric_kw(mech_t - h)) / (2 * h)
    assert st[0] == pytest.approx(slope / 0.97, rel=1e-6)


def test_casadi_branches_equal_the_numpy_curve():
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    for motor in (MIRRORED, SIGNED):
        up, down = motor.casadi_electric(ca, x, 0.0)
        f = ca.Function("f", [x], [up, down])
        for mech in (3.0, 22.0, -4.0, -30.0):
            a, b = (float(v) for v in f(mech))
            assert (a if mech >= 0 else b) == pytest.approx(motor.electric_kw(mech), rel=1e-12)


def test_its_limits_and_its_checks():
    assert MIRRORED.power_limit_kw(10.0) == 50.0
    assert MIRRORED.torque_limit_nm(100.0) == pytest.approx(500.0)
    with pytest.raises(ConfigError, match="power_fraction: must span 0"):
        PowerCurveMotor(efficiency=Table1D((0.1, 1.0), (0.9, 0.9)), power_max_kw=50.0)
    with pytest.raises(ConfigError, match=r"motor.efficiency: row 2: 1.1 is outside \(0, 1\]"):
        PowerCurveMotor(efficiency=Table1D((0.0, 1.0), (0.9, 1.1)), power_max_kw=50.0)
    with pytest.raises(ConfigError, match="motor.power_max_kw"):
        PowerCurveMotor(efficiency=CURVE, power_max_kw=0.0)
