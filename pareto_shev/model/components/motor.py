"""The traction motor (with its inverter): electric power from mechanical power and speed.

Two forms behind one interface (``electric_kw``, ``lines``, ``casadi_electric``, the torque envelope):

* :class:`ConstantEfficiencyMotor` (the paper): P_el = P_m / eta when motoring, P_m eta when
  generating ("physical" balance), or P_m / eta in both directions (the paper's literal
  P_r = eta_m (P_e + P_b), "paper" balance: 108 % efficient regeneration);
* :class:`MappedMotor`: eta(speed, torque) by bilinear interpolation of a table over speed and
  torque (a table of non-negative torques is mirrored for generating), with its torque envelope
  |T| <= min(T_max, P_max / w) and its speed limit; P_el = P_m / eta when motoring, P_m eta when
  generating.

The controller's convex model of a motor is :meth:`lines`: the tangents of P_el(P_m) on the motoring
and the generating branch at the plan's operating point (the paper's two lines through the origin
for a constant efficiency, exact). Their maximum is the exact map near the plan; SQP re-linearises
along the plan. A mapped motor's P_el(P_m) need not be convex (eta rises steeply at low torque), so
far from the plan the lines are only first order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.model.components.tables import INTERPOLANTS, CasadiTables, Table2D, mirrored_grid

TANGENT_STEP_KW = 0.05
"""Half step of the central differences that give a mapped motor's tangent slopes [kW]."""
MIN_SPEED_RADPS = 1e-3
"""Below this motor speed a mapped motor's torque is taken at this speed (no division by zero)."""


@dataclass(frozen=True, kw_only=True)
class ConstantEfficiencyMotor:
    """One efficiency in both directions (see module docstring).

    Attributes
    ----------
    efficiency : eta_m, machine and inverter [-].
    paper_balance : True: P_el = P_m / eta_m also when generating (the paper's literal balance).
    """

    efficiency: float
    paper_balance: bool = False

    def __post_init__(self) -> None:
        check_number("motor.efficiency", self.efficiency, low=0.0, high=1.0, open_low=True)

    speed_max_radps: float = field(default=math.inf, init=False)

    def electric_kw(self, mech_kw: Any, speed_radps: Any = None) -> Any:
        """Electric power for mechanical power ``mech_kw`` [kW] (the speed does not matter)."""
        eta = self.efficiency
        if isinstance(mech_kw, float) or np.ndim(mech_kw) == 0:
            if mech_kw >= 0 or self.paper_balance:
                return mech_kw / eta
            return mech_kw * eta
        m = np.asarray(mech_kw, dtype=float)
        return np.where((m >= 0) | self.paper_balance, m / eta, m * eta)

    def with_loss_factor(self, factor: float) -> ConstantEfficiencyMotor:
        """This motor with its losses scaled: 1 - eta times ``factor`` at every point (``config.deviations``)."""
        return replace(self, efficiency=scaled_efficiency(self.efficiency, factor))

    def mechanical_kw(self, electric_kw: float, speed_radps: float = 0.0) -> float:
        """The inverse of :meth:`electric_kw` (scalar)."""
        if electric_kw >= 0 or self.paper_balance:
            return electric_kw * self.efficiency
        return electric_kw / self.efficiency

    def torque_limit_nm(self, speed_radps: float) -> float:
        """No torque envelope: the adhesion limit of the tyres is the only force bound [N m]."""
        return math.inf

    def power_limit_kw(self, speed_radps: float) -> float:
        """No power envelope: any mechanical power, motoring or generating [kW]."""
        return math.inf

    def lines(
        self, driveline_efficiency: float, brake_share: float, mech_bar_kw: Any = None, speed_radps: Any = None
    ) -> tuple[Any, Any, Any, Any]:
        """(traction slope, intercept, regeneration slope, intercept) of P_el against wheel power P_w [kW/kW, kW].

        Exact: P_el = P_w / (eta_d eta_m) motoring, P_w eta_d eta_m generating (eta_d / eta_m for the paper's
        balance), both through the origin.
        """
        eta, eta_d = self.efficiency, driveline_efficiency
        regen = eta_d / eta if self.paper_balance else eta_d * eta
        return 1.0 / (eta_d * eta), 0.0, brake_share * regen, 0.0

    def plan_lines(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]:
        """:meth:`lines` for the plan's wheel power [W] and motor speed: constant, whatever the plan."""
        return self.lines(driveline_efficiency, brake_share)

    def power_breaks_kw(self, speed_radps: Any) -> np.ndarray:
        """No kinks of P_el(P_m) but at 0: an empty (steps, 0) array."""
        return np.zeros((np.size(speed_radps), 0))

    def plan_kink_lines(
        self,
        driveline_efficiency: float,
        brake_share: float,
        wheel_power_w: Any,
        speed_radps: Any,
        lines: tuple[Any, Any, Any, Any],
    ) -> tuple[Any, ...]:
        """``lines`` and a kink line (:func:`with_kink_line`): none here, the plan's branch tangent lowered."""
        st, it, sr, ir = lines
        motoring = np.asarray(wheel_power_w) >= 0
        return st, it, sr, ir, np.where(motoring, st, sr), np.where(motoring, it, ir) - INACTIVE_MARGIN_KW

    def plan_line_speed_slopes(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any, kinked: bool
    ) -> tuple[Any, ...]:
        """Constant efficiencies do not depend on the speed: zeros, one array per line."""
        return speed_independent_slopes(wheel_power_w, kinked)

    def casadi_electric(
        self, ca: Any, mech_kw: Any, speed_radps: Any, tables: CasadiTables = INTERPOLANTS
    ) -> tuple[Any, Any]:
        """(motoring, generating) branch expressions of P_el: each the exact map on its own side and below it on
        the other, so that their maximum is the map (no table: ``tables`` is not read)."""
        eta = self.efficiency
        return mech_kw / eta, (mech_kw / eta if self.paper_balance else mech_kw * eta)


@dataclass(frozen=True, kw_only=True)
class MappedMotor:
    """Efficiency map over speed and torque with a torque envelope (see module docstring).

    Attributes
    ----------
    efficiency : eta(speed [rad/s], torque [N m]) in (0, 1]; a table whose torques are all >= 0 is
        mirrored for negative torque.
    torque_max_nm : largest torque [N m].
    power_max_kw : largest mechanical power [kW] (the envelope above the knee speed P_max / T_max).
    speed_max_radps : largest speed [rad/s].
    """

    efficiency: Table2D
    torque_max_nm: float
    power_max_kw: float
    speed_max_radps: float

    def __post_init__(self) -> None:
        for name in ("torque_max_nm", "power_max_kw", "speed_max_radps"):
            check_number(f"motor.{name}", getattr(self, name), low=0.0, open_low=True)
        for i, row in enumerate(self.efficiency.z):
            for j, e in enumerate(row):
                check_number(
                    f"motor.efficiency: row {i + 1}, column {j + 1}", float(e), low=0.0, high=1.0, open_low=True
                )
        t = self.efficiency
        torques = np.asarray(mirrored_grid(t).y if t.y[0] >= 0 else t.y, dtype=float)
        object.__setattr__(self, "_torques", np.ascontiguousarray(torques[torques != 0.0]))  # not a field
        # the compiled kernels' view of the map, read once (not fields)
        object.__setattr__(self, "_kernel_map", (t._xa, t._ya, t._za, bool(t.y[0] >= 0)))  # type: ignore[attr-defined]

    def with_loss_factor(self, factor: float) -> MappedMotor:
        """This motor with its losses scaled: 1 - eta times ``factor`` at every point (``config.deviations``)."""
        t = self.efficiency
        z = tuple(tuple(scaled_efficiency(e, factor) for e in row) for row in t.z)
        return replace(self, efficiency=Table2D(t.x, t.y, z))

    def eta(self, speed_radps: Any, torque_nm: Any) -> Any:
        t = self.efficiency
        return t(speed_radps, np.abs(torque_nm) if t.y[0] >= 0 else torque_nm)

    def electric_kw(self, mech_kw: Any, speed_radps: Any) -> Any:
        """P_m / eta (motoring) or P_m eta (generating) at the torque P_m / w [kW]."""
        if isinstance(mech_kw, float) and isinstance(speed_radps, float):  # the plant's every step: plain Python
            w = max(speed_radps, MIN_SPEED_RADPS)
            torque = mech_kw * 1000.0 / w
            eta = self.efficiency(w, abs(torque) if self.efficiency.y[0] >= 0 else torque)
            return mech_kw / eta if mech_kw >= 0 else mech_kw * eta
        w = np.maximum(np.asarray(speed_radps, dtype=float), MIN_SPEED_RADPS)
        m = np.asarray(mech_kw, dtype=float)
        eta = self.eta(w, m * 1000.0 / w)
        out = np.where(m >= 0, m / eta, m * eta)
        return float(out) if np.ndim(out) == 0 else out

    def mechanical_kw(self, electric_kw: float, speed_radps: float) -> float:
        """The inverse of :meth:`electric_kw` (bisection: P_el is increasing in P_m)."""
        return mechanical_by_bisection(self.electric_kw, electric_kw, speed_radps)

    def torque_limit_nm(self, speed_radps: float) -> float:
        """The envelope min(T_max, P_max / w) [N m]."""
        w = max(speed_radps, MIN_SPEED_RADPS)
        return min(self.torque_max_nm, self.power_max_kw * 1000.0 / w)

    def power_limit_kw(self, speed_radps: float) -> float:
        """The largest mechanical power at this speed, motoring or generating: the envelope's torque times w [kW]."""
        return self.torque_limit_nm(speed_radps) * max(speed_radps, 0.0) / 1000.0

    def lines(
        self, driveline_efficiency: float, brake_share: float, mech_bar_kw: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]:
        """Tangents of P_el against wheel power at the plan's point, on each branch (see module docstring);
        compiled (``model.components.motor_kernels``), equal to :meth:`lines_numpy` to the last bit."""
        from pareto_shev.model.components import motor_kernels  # numba: imported when a mapped motor is linearised

        m = _flat(mech_bar_kw)
        return motor_kernels.lines(
            *self._kernel_map,  # type: ignore[attr-defined]
            m,
            _along(speed_radps, m),
            TANGENT_STEP_KW,
            driveline_efficiency,
            brake_share,
            MIN_SPEED_RADPS,
        )

    def plan_lines(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]:
        """:meth:`lines` at the plan: the motor's mechanical power from the wheel power [W] (through the driveline
        motoring, the blending's share of it generating: ``plan_mech_kw``, compiled) and its speed."""
        from pareto_shev.model.components import motor_kernels

        mech = motor_kernels.plan_mech(_flat(wheel_power_w), driveline_efficiency, brake_share)
        return self.lines(driveline_efficiency, brake_share, mech, speed_radps)

    def lines_numpy(
        self, driveline_efficiency: float, brake_share: float, mech_bar_kw: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]:
        """:meth:`lines` in numpy (the reference of the compiled path)."""
        return tangent_lines(self.electric_kw, driveline_efficiency, brake_share, mech_bar_kw, speed_radps)

    @property
    def signed_torques_nm(self) -> np.ndarray:
        """The map's torque grid lines over both signs (mirrored where the table starts at 0), 0 aside [N m]."""
        return self._torques  # type: ignore[attr-defined]

    def power_breaks_kw(self, speed_radps: Any) -> np.ndarray:
        """The mechanical powers where P_el(P_m) has a kink at each speed: the map's torque grid lines (both signs
        for a mirrored map, torque 0 aside) times the speed [kW], one row per speed."""
        w = np.maximum(np.asarray(speed_radps, dtype=float).reshape(-1), MIN_SPEED_RADPS)
        return w[:, None] * self.signed_torques_nm[None, :] / 1000.0

    def plan_kink_lines(
        self,
        driveline_efficiency: float,
        brake_share: float,
        wheel_power_w: Any,
        speed_radps: Any,
        lines: tuple[Any, Any, Any, Any],
    ) -> tuple[Any, ...]:
        """``lines`` and the line across the map's kink nearest the plan (:func:`with_kink_line`), compiled
        (``model.components.motor_kernels.kink_lines``; :meth:`plan_kink_lines_numpy` is its reference)."""
        from pareto_shev.model.components import motor_kernels

        mech = motor_kernels.plan_mech(_flat(wheel_power_w), driveline_efficiency, brake_share)
        st, it, sr, ir = (np.array(x, dtype=float).reshape(-1) for x in lines)  # copies: the kernel overwrites them
        return motor_kernels.kink_lines(
            *self._kernel_map,  # type: ignore[attr-defined]
            self.signed_torques_nm,
            mech,
            _along(speed_radps, mech),
            st,
            it,
            sr,
            ir,
            KINK_STEP_KW,
            TANGENT_STEP_KW,
            INACTIVE_MARGIN_KW,
            driveline_efficiency,
            brake_share,
            MIN_SPEED_RADPS,
        )

    def plan_kink_lines_numpy(
        self,
        driveline_efficiency: float,
        brake_share: float,
        wheel_power_w: Any,
        speed_radps: Any,
        lines: tuple[Any, Any, Any, Any],
    ) -> tuple[Any, ...]:
        """:meth:`plan_kink_lines` in numpy (:func:`with_kink_line`)."""
        return kink_lines_of(self, driveline_efficiency, brake_share, wheel_power_w, speed_radps, lines)

    def plan_line_speed_slopes(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any, kinked: bool
    ) -> tuple[Any, ...]:
        """How the value of each of :meth:`plan_lines` (and, ``kinked``, :meth:`plan_kink_lines`) at the plan's wheel
        power changes with the motor speed [kW per rad/s]: the map's P_el depends on the speed at a given power.
        Central differences of half step :data:`SPEED_STEP_RADPS` (forward ones near standstill), compiled
        (``model.components.motor_kernels.line_speed_slopes``)."""
        from pareto_shev.model.components import motor_kernels

        p = _flat(wheel_power_w)
        w = _along(speed_radps, p)
        return tuple(
            motor_kernels.line_speed_slopes(
                *self._kernel_map,  # type: ignore[attr-defined]
                self.signed_torques_nm,
                p,
                w,
                SPEED_STEP_RADPS,
                kinked,
                KINK_STEP_KW,
                TANGENT_STEP_KW,
                INACTIVE_MARGIN_KW,
                driveline_efficiency,
                brake_share,
                MIN_SPEED_RADPS,
            )
        )

    def casadi_electric(
        self, ca: Any, mech_kw: Any, speed_radps: Any, tables: CasadiTables = INTERPOLANTS
    ) -> tuple[Any, Any]:
        """(motoring, generating) branch expressions of P_el at the map's efficiency (read through ``tables``)."""
        eta = tables.grid(ca, self.efficiency, "motor_eta", mirrored=self.efficiency.y[0] >= 0)
        w = ca.fmax(speed_radps, MIN_SPEED_RADPS)
        e = eta(w, mech_kw * 1000.0 / w)
        return mech_kw / e, mech_kw * e


def scaled_efficiency(efficiency: float, loss_factor: float) -> float:
    """1 - ``loss_factor`` (1 - eta): an efficiency whose inefficiency is scaled."""
    return 1.0 - loss_factor * (1.0 - float(efficiency))


def _flat(values: Any) -> np.ndarray:
    """``values`` as a contiguous 1-D float array, without a copy where it is one already (the compiled kernels'
    input)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64 and values.ndim == 1 and values.flags.c_contiguous:
        return values
    return np.ascontiguousarray(values, dtype=float).reshape(-1)


def _along(speed_radps: Any, points: np.ndarray) -> np.ndarray:
    """The speed at each of ``points`` (a scalar broadcast), contiguous float."""
    w = _flat(speed_radps)
    return w if w.shape == points.shape else np.ascontiguousarray(np.broadcast_to(w, points.shape))


SPEED_STEP_RADPS = 0.05
"""Half step of the central differences in the motor speed that give a map's line speed slopes [rad/s]."""


def speed_independent_slopes(wheel_power_w: Any, kinked: bool) -> tuple[np.ndarray, ...]:
    """The line speed slopes of a motor whose P_el does not depend on the speed: zeros, one array per line."""
    zero = np.zeros(np.size(wheel_power_w))
    return (zero, zero, zero) if kinked else (zero, zero)


def plan_mech_kw(driveline_efficiency: float, brake_share: float, wheel_power_w: Any) -> Any:
    """The motor's mechanical power along the plan [kW] from its wheel power [W]: through the driveline motoring,
    the blending's share of it generating (the controller's linearisation point)."""
    return np.where(
        wheel_power_w >= 0,
        wheel_power_w / 1000.0 / driveline_efficiency,
        brake_share * driveline_efficiency * wheel_power_w / 1000.0,
    )


def tangent_lines(
    electric_kw: Any, driveline_efficiency: float, brake_share: float, mech_bar_kw: Any, speed_radps: Any
) -> tuple[Any, Any, Any, Any]:
    """Tangents of ``electric_kw(P_m, w)`` at the plan's mechanical power on each branch (central differences of
    half step ``TANGENT_STEP_KW``, the motoring point at least 2 steps above 0 and the generating one below),
    as (traction slope, intercept, regeneration slope, intercept) against wheel power [kW/kW, kW]."""
    eta_d, h = driveline_efficiency, TANGENT_STEP_KW
    m = np.asarray(mech_bar_kw, dtype=float)
    w = np.asarray(speed_radps, dtype=float)
    on_t = np.maximum(m, 2 * h)
    on_r = np.minimum(m, -2 * h)
    points = np.concatenate([on_t + h, on_t - h, on_t, on_r + h, on_r - h, on_r])  # one evaluation of the map
    e = electric_kw(points, np.tile(w, 6)).reshape(6, -1)
    slope_t = (e[0] - e[1]) / (2 * h)
    slope_r = (e[3] - e[4]) / (2 * h)
    icpt_t = e[2] - slope_t * on_t
    icpt_r = e[5] - slope_r * on_r
    # in wheel power: motoring P_m = P_w / eta_d, generating P_m = share eta_d P_w
    return slope_t / eta_d, icpt_t, slope_r * brake_share * eta_d, icpt_r


KINK_STEP_KW = 1e-3
"""Step of the one-sided differences that give the slopes either side of a kink [kW]."""
INACTIVE_MARGIN_KW = 1.0
"""A step without a kink line gets its own branch's tangent lowered by this [kW]: a row the tangent's own row
implies, never active, and scaled like the others (a far-away constant troubles an interior-point solver)."""


def with_kink_line(
    lines: tuple[Any, Any, Any, Any],
    electric_kw: Any,
    breaks_kw: np.ndarray,
    driveline_efficiency: float,
    brake_share: float,
    mech_bar_kw: Any,
    speed_radps: Any,
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """``lines`` (the plan's tangents on each branch) and a line across the kink of P_el(P_m) nearest the plan on
    its branch, all against wheel power: (traction slope, intercept, regeneration slope, intercept, kink slope,
    kink intercept).

    A map's P_el(P_m) has a kink at every grid line; where its slope rises across the kink nearest the plan's
    mechanical power (a convex kink: an optimum may sit on it), the tangent of the cell across it, at the kink,
    joins the plan's own tangent, so that their maximum sees the kink; where the plan is on the kink itself
    (within the tangents' step ``TANGENT_STEP_KW``: exact there to second order) the plan's tangent becomes the
    one from the cell below (more negative) and the kink line the one from above. A kink line is kept only
    where it lies below P_el at the plan (the model stays exact there); elsewhere it is the plan's branch
    tangent lowered by ``INACTIVE_MARGIN_KW``.
    """
    st, it, sr, ir = (np.array(x, dtype=float).reshape(-1) for x in lines)
    m = np.asarray(mech_bar_kw, dtype=float).reshape(-1)
    w = np.broadcast_to(np.asarray(speed_radps, dtype=float).reshape(-1), m.shape)
    sk, ik = np.where(m >= 0, st, sr), np.where(m >= 0, it, ir) - INACTIVE_MARGIN_KW
    if breaks_kw.shape[1] == 0:
        return st, it, sr, ir, sk, ik
    same_side = np.where(m[:, None] >= 0, breaks_kw > 0, breaks_kw < 0)
    dist = np.where(same_side, np.abs(breaks_kw - m[:, None]), np.inf)
    rows, j = np.arange(m.size), np.argmin(dist, axis=1)
    b = breaks_kw[rows, j]
    gaps = np.abs(breaks_kw - b[:, None])
    width = np.min(np.where(gaps > 0, gaps, np.inf), axis=1)
    h = np.minimum(KINK_STEP_KW, 0.25 * np.minimum(width, np.abs(b)))
    e = electric_kw(np.concatenate([b - h, b, b + h, m]), np.tile(w, 4)).reshape(4, -1)
    s_lo, s_hi = (e[1] - e[0]) / h, (e[2] - e[1]) / h
    convex = np.isfinite(dist[rows, j]) & (s_hi > s_lo + 1e-9 * np.abs(s_lo) + 1e-12)
    at_kink = convex & (np.abs(m - b) <= TANGENT_STEP_KW)
    s = np.where(at_kink | (m < b), s_hi, s_lo)
    keep = convex & (at_kink | (e[1] + s * (m - b) <= e[3] + 1e-9))
    per_wheel = np.where(m >= 0, 1.0 / driveline_efficiency, brake_share * driveline_efficiency)
    sk = np.where(keep, s * per_wheel, sk)
    ik = np.where(keep, e[1] - s * b, ik)
    motoring = at_kink & (m >= 0)  # on the kink: the plan's own tangent is the one from below
    generating = at_kink & (m < 0)
    st, it = np.where(motoring, s_lo * per_wheel, st), np.where(motoring, e[1] - s_lo * b, it)
    sr, ir = np.where(generating, s_lo * per_wheel, sr), np.where(generating, e[1] - s_lo * b, ir)
    return st, it, sr, ir, sk, ik


def kink_lines_of(
    motor: Any,
    driveline_efficiency: float,
    brake_share: float,
    wheel_power_w: Any,
    speed_radps: Any,
    lines: tuple[Any, Any, Any, Any],
) -> tuple[Any, ...]:
    """:func:`with_kink_line` of a motor's own curve and kinks (``electric_kw``, ``power_breaks_kw``) at the plan's
    wheel power [W] and motor speed."""
    mech = plan_mech_kw(driveline_efficiency, brake_share, np.asarray(wheel_power_w, dtype=float))
    return with_kink_line(
        lines,
        motor.electric_kw,
        motor.power_breaks_kw(speed_radps),
        driveline_efficiency,
        brake_share,
        mech,
        speed_radps,
    )


def mechanical_by_bisection(electric_kw: Any, target_kw: float, speed_radps: float) -> float:
    """The P_m with ``electric_kw(P_m, w)`` = ``target_kw`` (bisection: P_el is increasing in P_m)."""
    if target_kw == 0:
        return 0.0
    lo, hi = (0.0, target_kw) if target_kw > 0 else (target_kw, 0.0)
    if target_kw < 0:
        lo = target_kw * 2.0  # generating: |P_m| > |P_el|
        while electric_kw(lo, speed_radps) > target_kw:
            lo *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if electric_kw(mid, speed_radps) < target_kw:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class Motor(Protocol):
    """What every motor answers (the plant, the DP, the exact problem and the QP ask only this)."""

    speed_max_radps: float

    def electric_kw(self, mech_kw: Any, speed_radps: Any = None) -> Any: ...
    def mechanical_kw(self, electric_kw: float, speed_radps: float = 0.0) -> float: ...
    def torque_limit_nm(self, speed_radps: float) -> float: ...
    def power_limit_kw(self, speed_radps: float) -> float: ...
    def with_loss_factor(self, factor: float) -> Motor: ...
    def plan_lines(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any
    ) -> tuple[Any, Any, Any, Any]: ...
    def power_breaks_kw(self, speed_radps: Any) -> np.ndarray: ...
    def plan_kink_lines(
        self,
        driveline_efficiency: float,
        brake_share: float,
        wheel_power_w: Any,
        speed_radps: Any,
        lines: tuple[Any, Any, Any, Any],
    ) -> tuple[Any, ...]: ...
    def plan_line_speed_slopes(
        self, driveline_efficiency: float, brake_share: float, wheel_power_w: Any, speed_radps: Any, kinked: bool
    ) -> tuple[Any, ...]:
        """d(value of each plan line at the plan's wheel power)/d(motor speed) [kW per rad/s]: the horizon problem
        adds it times its speed's change, so that its model of P_el is exact to first order in the speed too."""
        ...

    def casadi_electric(
        self, ca: Any, mech_kw: Any, speed_radps: Any, tables: CasadiTables = INTERPOLANTS
    ) -> tuple[Any, Any]: ...
