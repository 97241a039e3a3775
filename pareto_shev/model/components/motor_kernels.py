"""A mapped motor's tangent lines along the horizon, compiled (numba): :meth:`MappedMotor.lines` without
numpy's per-call overhead (some 20 array calls for 10 points), the same operations in the same order as
its array path (``MappedMotor.lines_numpy``, which a test holds equal to the last bit).

Imported when a mapped motor is linearised, not at start-up.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _bilinear(xa: np.ndarray, ya: np.ndarray, za: np.ndarray, x: float, y: float) -> float:
    """``Table2D.__call__`` at one point: clamped to the grid, bilinear (the array path's arithmetic)."""
    x = min(max(x, xa[0]), xa[-1])
    y = min(max(y, ya[0]), ya[-1])
    i = min(max(np.searchsorted(xa, x, side="right") - 1, 0), xa.size - 2)
    j = min(max(np.searchsorted(ya, y, side="right") - 1, 0), ya.size - 2)
    tx = (x - xa[i]) / (xa[i + 1] - xa[i])
    ty = (y - ya[j]) / (ya[j + 1] - ya[j])
    return (
        za[i, j] * (1 - tx) * (1 - ty)
        + za[i + 1, j] * tx * (1 - ty)
        + za[i, j + 1] * (1 - tx) * ty
        + za[i + 1, j + 1] * tx * ty
    )


@njit(cache=True, inline="always")
def _electric(xa, ya, za, mirrored: bool, m: float, w: float, min_speed: float) -> float:
    w = max(w, min_speed)
    torque = m * 1000.0 / w
    eta = _bilinear(xa, ya, za, w, abs(torque) if mirrored else torque)
    return m / eta if m >= 0 else m * eta


@njit(cache=True)
def plan_mech(wheel_w: np.ndarray, eta_d: float, share: float) -> np.ndarray:
    """``motor.plan_mech_kw``: the plan's mechanical power [kW] from its wheel power [W], the same arithmetic."""
    m = np.empty(wheel_w.size)
    for k in range(wheel_w.size):
        p = wheel_w[k]
        m[k] = p / 1000.0 / eta_d if p >= 0 else share * eta_d * p / 1000.0
    return m


@njit(cache=True)
def lines(
    xa: np.ndarray,
    ya: np.ndarray,
    za: np.ndarray,
    mirrored: bool,
    mech_bar: np.ndarray,
    speed: np.ndarray,
    h: float,
    eta_d: float,
    share: float,
    min_speed: float,
) -> tuple:
    """(motoring slope, intercept, generating slope, intercept) per horizon point, in wheel power."""
    n = mech_bar.size
    st, it, sr, ir = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        w = speed[k]
        on_t = max(mech_bar[k], 2 * h)
        on_r = min(mech_bar[k], -2 * h)
        e0 = _electric(xa, ya, za, mirrored, on_t + h, w, min_speed)
        e1 = _electric(xa, ya, za, mirrored, on_t - h, w, min_speed)
        e2 = _electric(xa, ya, za, mirrored, on_t, w, min_speed)
        e3 = _electric(xa, ya, za, mirrored, on_r + h, w, min_speed)
        e4 = _electric(xa, ya, za, mirrored, on_r - h, w, min_speed)
        e5 = _electric(xa, ya, za, mirrored, on_r, w, min_speed)
        slope_t = (e0 - e1) / (2 * h)
        slope_r = (e3 - e4) / (2 * h)
        st[k] = slope_t / eta_d
        it[k] = e2 - slope_t * on_t
        sr[k] = slope_r * share * eta_d
        ir[k] = e5 - slope_r * on_r
    return st, it, sr, ir


@njit(cache=True, inline="always")
def _nearest_kink(torques: np.ndarray, m: float, w: float) -> tuple:
    """(index, mechanical power [kW], width to its neighbours or 0 [kW]) of the grid torque line nearest the
    plan's power ``m`` on its own side at speed ``w``; index -1 when there is none."""
    nb = torques.size
    best, j = np.inf, -1
    for i in range(nb):
        b = torques[i] * w / 1000.0
        if (m >= 0 and b > 0) or (m < 0 and b < 0):
            d = abs(b - m)
            if d < best:
                best, j = d, i
    if j < 0:
        return j, 0.0, 0.0
    b = torques[j] * w / 1000.0
    width = abs(b)
    if j > 0:
        width = min(width, b - torques[j - 1] * w / 1000.0)
    if j < nb - 1:
        width = min(width, torques[j + 1] * w / 1000.0 - b)
    return j, b, width


@njit(cache=True)
def kink_lines(
    xa: np.ndarray,
    ya: np.ndarray,
    za: np.ndarray,
    mirrored: bool,
    torques: np.ndarray,
    mech_bar: np.ndarray,
    speed: np.ndarray,
    st: np.ndarray,
    it: np.ndarray,
    sr: np.ndarray,
    ir: np.ndarray,
    h_kink: float,
    h_tangent: float,
    margin: float,
    eta_d: float,
    share: float,
    min_speed: float,
) -> tuple:
    """``motor.with_kink_line`` for a map (``torques``: its signed grid torques, 0 aside, increasing), the same
    steps per horizon point; ``st``, ``it``, ``sr``, ``ir`` are overwritten where the plan is on a kink."""
    n = mech_bar.size
    sk, ik = np.empty(n), np.empty(n)
    for k in range(n):
        m = mech_bar[k]
        w = max(speed[k], min_speed)
        per_wheel = 1.0 / eta_d if m >= 0 else share * eta_d
        sk[k] = st[k] if m >= 0 else sr[k]
        ik[k] = (it[k] if m >= 0 else ir[k]) - margin
        j, b, width = _nearest_kink(torques, m, w)
        if j < 0:
            continue
        h = min(h_kink, 0.25 * width)
        e0 = _electric(xa, ya, za, mirrored, b - h, w, min_speed)
        e1 = _electric(xa, ya, za, mirrored, b, w, min_speed)
        e2 = _electric(xa, ya, za, mirrored, b + h, w, min_speed)
        e3 = _electric(xa, ya, za, mirrored, m, w, min_speed)
        s_lo, s_hi = (e1 - e0) / h, (e2 - e1) / h
        if not s_hi > s_lo + 1e-9 * abs(s_lo) + 1e-12:
            continue
        at_kink = abs(m - b) <= h_tangent
        s = s_hi if (at_kink or m < b) else s_lo
        if not (at_kink or e1 + s * (m - b) <= e3 + 1e-9):
            continue
        sk[k] = s * per_wheel
        ik[k] = e1 - s * b
        if at_kink and m >= 0:
            st[k], it[k] = s_lo * per_wheel, e1 - s_lo * b
        elif at_kink:
            sr[k], ir[k] = s_lo * per_wheel, e1 - s_lo * b
    return st, it, sr, ir, sk, ik


@njit(cache=True)
def line_speed_slopes(
    xa: np.ndarray,
    ya: np.ndarray,
    za: np.ndarray,
    mirrored: bool,
    torques: np.ndarray,
    wheel_w: np.ndarray,
    speed: np.ndarray,
    step: float,
    kinked: bool,
    h_kink: float,
    h_tangent: float,
    margin: float,
    eta_d: float,
    share: float,
    min_speed: float,
) -> np.ndarray:
    """``MappedMotor.plan_line_speed_slopes``: rows traction, regeneration (and kink line), one column per horizon
    point [kW per rad/s]: :func:`lines` (and :func:`kink_lines`) at the speeds either side, in one pass."""
    n = wheel_w.size
    m, w = np.empty(2 * n), np.empty(2 * n)
    mech = plan_mech(wheel_w, eta_d, share)
    for k in range(n):
        m[k] = m[k + n] = mech[k]
        lo = max(speed[k] - step, 0.0)
        w[k], w[k + n] = lo + 2.0 * step, lo
    st, it, sr, ir = lines(xa, ya, za, mirrored, m, w, h_tangent, eta_d, share, min_speed)
    rows = 3 if kinked else 2
    if kinked:
        st, it, sr, ir, sk, ik = kink_lines(
            xa, ya, za, mirrored, torques, m, w, st, it, sr, ir, h_kink, h_tangent, margin, eta_d, share, min_speed
        )
    out = np.empty((rows, n))
    for k in range(n):
        p, width = wheel_w[k] / 1000.0, w[k] - w[k + n]
        out[0, k] = ((st[k] * p + it[k]) - (st[k + n] * p + it[k + n])) / width
        out[1, k] = ((sr[k] * p + ir[k]) - (sr[k + n] * p + ir[k + n])) / width
        if kinked:
            out[2, k] = ((sk[k] * p + ik[k]) - (sk[k + n] * p + ik[k + n])) / width
    return out
