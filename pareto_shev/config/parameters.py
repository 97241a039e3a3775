"""Parameters of the vehicle, engine, battery and controller (the scenario bundles them: ``config.scenario``).

All parameter sets are frozen, keyword-only dataclasses with SI units in their field names.
The vehicle's, engine's and battery's defaults are the paper's Table 1 and Section 4, read from the shipped
powertrain file ``paper.toml`` (``config.paper_numbers``: its one source; README, "Model and deviations").
Each class validates itself in ``__post_init__`` and raises :class:`ConfigError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from pareto_shev.config.checks import check_non_negative, check_number, check_positive, check_seed
from pareto_shev.config.objective_settings import SET_SETTINGS, normal_set_settings
from pareto_shev.config.paper_numbers import paper_number
from pareto_shev.errors import ConfigError

POWER_BALANCES = ("physical", "paper")
WHEEL_POWER_SPEEDS = ("midpoint", "start")
SOLVER_BACKENDS = ("dense", "fast", "cvxpy")
ENGINE_ONOFF = ("auto", "miqp", "dp-plan")
PREVIEWS = ("exact", "constant", "decay", "noisy")
"""What the controller knows of the reference over its horizon (``control.preview``)."""
OBJECTIVE_SETS = ["paper", "energy"]
"""The names ``controller.objectives`` accepts: the shipped sets, and any registered through
``pareto_shev.control.objective_sets.register_objective_set`` (which appends here)."""


def _positive(obj: object, *names: str) -> None:
    for name in names:
        check_positive(_prefix(obj) + name, getattr(obj, name))


def _non_negative(obj: object, *names: str) -> None:
    for name in names:
        check_non_negative(_prefix(obj) + name, getattr(obj, name))


def check_finite(obj: object, *names: str) -> None:
    """Each of ``names`` a finite number (``config.checks.check_number``, the field named with its table)."""
    for name in names:
        check_number(_prefix(obj) + name, getattr(obj, name))


def _fraction(obj: object, name: str, *, open_low: bool = True) -> None:
    check_number(_prefix(obj) + name, getattr(obj, name), low=0.0, high=1.0, open_low=open_low)


def _prefix(obj: object) -> str:
    return {
        "Vehicle": "vehicle.",
        "Engine": "engine.",
        "Battery": "battery.",
        "ControllerSettings": "controller.",
        "Scenario": "",
    }.get(type(obj).__name__, "")


@dataclass(frozen=True, kw_only=True)
class Vehicle:
    """Longitudinal vehicle and electric drive.

    Attributes
    ----------
    mass_kg : vehicle mass m [kg].
    driveline_efficiency : eta, wheel to motor shaft, applied in both directions [-].
    wheel_radius_m : tyre radius R_w [m] (used only to report wheel torque).
    drag_coeff_n_per_mps2 : lumped aerodynamic coefficient C_A, drag = C_A v^2 [N/(m/s)^2].
    rolling_coeff : rolling resistance coefficient f [-].
    gravity_mps2 : g [m/s^2].
    motor_efficiency : eta_m, electric machine and inverter [-].
    speed_max_mps : v_max [m/s] (the paper gives no value).
    adhesion_coeff : tyre-road friction coefficient mu; the traction force box is
        |F_t| <= mu m g (the paper's F_min <= F_d <= F_max, Table 1 gives no values) [-].
    """

    mass_kg: float = paper_number("road_load", "mass_kg")
    driveline_efficiency: float = paper_number("vehicle", "driveline_efficiency")
    wheel_radius_m: float = paper_number("vehicle", "wheel_radius_m")
    drag_coeff_n_per_mps2: float = paper_number("road_load", "drag_coeff_n_per_mps2")
    rolling_coeff: float = paper_number("road_load", "rolling_coeff")
    gravity_mps2: float = paper_number("road_load", "gravity_mps2")
    motor_efficiency: float = paper_number("motor", "efficiency")
    speed_max_mps: float = paper_number("vehicle", "speed_max_mps")
    adhesion_coeff: float = paper_number("vehicle", "adhesion_coeff")

    def __post_init__(self) -> None:
        _positive(self, "mass_kg", "wheel_radius_m", "gravity_mps2", "speed_max_mps", "adhesion_coeff")
        _fraction(self, "driveline_efficiency")
        _fraction(self, "motor_efficiency")
        _non_negative(self, "drag_coeff_n_per_mps2", "rolling_coeff")

    @property
    def force_max_n(self) -> float:
        """Largest traction force at the wheels, mu m g [N]."""
        return self.adhesion_coeff * self.mass_kg * self.gravity_mps2

    @property
    def force_min_n(self) -> float:
        """Largest braking force at the wheels (negative), -mu m g [N]."""
        return -self.force_max_n


@dataclass(frozen=True, kw_only=True)
class Engine:
    """Engine-generator set with a linear fuel map.

    Attributes
    ----------
    fuel_alpha_gps_per_kw : alpha in dm_f/dt = alpha P_e + beta [g/s per kW].
    fuel_beta_gps : beta, idle fuel rate, burned at every instant as in the paper [g/s].
    speed_min_radps, speed_max_radps : engine speed box [rad/s].
    torque_min_nm, torque_max_nm : engine torque box [N m].
    operating_line_power_kw, operating_line_speed_radps : optional table of the efficient
        operating line (engine power -> engine speed), both increasing, starting at 0 kW.
        Empty (default): the line w = w_max sqrt(P/P_max), tau = tau_max sqrt(P/P_max),
        which satisfies w tau = P and both limits at every power.
    """

    fuel_alpha_gps_per_kw: float = paper_number("genset", "alpha_gps_per_kw")
    fuel_beta_gps: float = paper_number("genset", "beta_gps")
    speed_min_radps: float = 0.0
    speed_max_radps: float = paper_number("genset", "speed_max_radps")
    torque_min_nm: float = 0.0
    torque_max_nm: float = paper_number("genset", "torque_max_nm")
    operating_line_power_kw: tuple[float, ...] = ()
    operating_line_speed_radps: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _non_negative(self, "fuel_alpha_gps_per_kw", "fuel_beta_gps")
        check_finite(self, "speed_min_radps", "torque_min_nm")
        _positive(self, "speed_max_radps", "torque_max_nm")
        if not 0 <= self.speed_min_radps < self.speed_max_radps:
            raise ConfigError(
                "engine.speed_min_radps: must satisfy 0 <= speed_min_radps < speed_max_radps, "
                f"got {self.speed_min_radps!r} (max {self.speed_max_radps!r})"
            )
        if not 0 <= self.torque_min_nm < self.torque_max_nm:
            raise ConfigError(
                "engine.torque_min_nm: must satisfy 0 <= torque_min_nm < torque_max_nm, "
                f"got {self.torque_min_nm!r} (max {self.torque_max_nm!r})"
            )
        p, w = self.operating_line_power_kw, self.operating_line_speed_radps
        if len(p) != len(w):
            raise ConfigError(
                "engine.operating_line_speed_radps: needs one speed per power in "
                f"operating_line_power_kw, got {len(w)} speeds for {len(p)} powers"
            )
        if p:
            self._check_operating_line(p, w)

    def _check_operating_line(self, p: tuple[float, ...], w: tuple[float, ...]) -> None:
        if len(p) < 2 or p[0] != 0:
            raise ConfigError(f"engine.operating_line_power_kw: needs >= 2 points starting at 0, got {p!r}")
        for i in range(1, len(p)):
            if not p[i] > p[i - 1]:
                raise ConfigError(f"engine.operating_line_power_kw: must increase, row {i} has {p[i]!r}")
            if not w[i] >= w[i - 1]:
                raise ConfigError(f"engine.operating_line_speed_radps: must not decrease, row {i} has {w[i]!r}")
        for i, (pi, wi) in enumerate(zip(p, w)):
            if not self.speed_min_radps <= wi <= self.speed_max_radps:
                raise ConfigError(
                    f"engine.operating_line_speed_radps: row {i} value {wi!r} is outside the speed limits"
                )
            if pi > 0:
                tau = pi * 1000.0 / wi if wi > 0 else math.inf
                if not self.torque_min_nm <= tau <= self.torque_max_nm * (1 + 1e-9):
                    raise ConfigError(
                        f"engine.operating_line_power_kw: row {i} ({pi!r} kW at {wi!r} rad/s) needs torque "
                        f"{tau:.1f} N m, outside the torque limits"
                    )

    @property
    def power_max_kw(self) -> float:
        """Largest engine power on the operating line [kW]."""
        if self.operating_line_power_kw:
            return float(self.operating_line_power_kw[-1])
        return self.speed_max_radps * self.torque_max_nm / 1000.0


@dataclass(frozen=True, kw_only=True)
class Battery:
    """Battery as an open-circuit voltage behind an internal resistance.

    Attributes
    ----------
    open_circuit_voltage_v : V_oc [V].
    resistance_ohm : R_b [ohm].
    capacity_ah : Q_b [A h].
    soc_min, soc_max : state-of-charge box [-].
    current_min_a, current_max_a : battery current box [A]; negative current charges.
    """

    open_circuit_voltage_v: float = paper_number("battery", "open_circuit_voltage_v")
    resistance_ohm: float = paper_number("battery", "resistance_ohm")
    capacity_ah: float = paper_number("battery", "capacity_ah")
    soc_min: float = paper_number("battery", "soc_min")
    soc_max: float = paper_number("battery", "soc_max")
    current_min_a: float = paper_number("battery", "current_min_a")
    current_max_a: float = paper_number("battery", "current_max_a")

    def __post_init__(self) -> None:
        _positive(self, "open_circuit_voltage_v", "resistance_ohm", "capacity_ah")
        check_finite(self, "soc_min", "soc_max", "current_min_a", "current_max_a")
        if not 0 <= self.soc_min < self.soc_max <= 1:
            raise ConfigError(
                f"battery.soc_min: must satisfy 0 <= soc_min < soc_max <= 1, got soc_min={self.soc_min!r}, "
                f"soc_max={self.soc_max!r}"
            )
        if not self.current_min_a < 0 < self.current_max_a:
            raise ConfigError(
                "battery.current_min_a: must satisfy current_min_a < 0 < current_max_a, got "
                f"current_min_a={self.current_min_a!r}, current_max_a={self.current_max_a!r}"
            )
        if self.current_max_a > self.open_circuit_voltage_v / (2 * self.resistance_ohm):
            raise ConfigError(
                f"battery.current_max_a: {self.current_max_a!r} A exceeds the maximum-power current "
                f"V_oc/(2 R_b) = {self.open_circuit_voltage_v / (2 * self.resistance_ohm):.1f} A"
            )

    @property
    def capacity_c(self) -> float:
        """Capacity in coulomb [A s]."""
        return self.capacity_ah * 3600.0

    def power_at_current_kw(self, current_a: float) -> float:
        """Terminal power P_b = V_oc I - R_b I^2 delivered at current I [kW]."""
        return (self.open_circuit_voltage_v * current_a - self.resistance_ohm * current_a**2) / 1000.0

    @property
    def power_max_kw(self) -> float:
        """Largest discharge power, at ``current_max_a`` [kW]."""
        return self.power_at_current_kw(self.current_max_a)

    @property
    def power_min_kw(self) -> float:
        """Largest charge power (negative), at ``current_min_a`` [kW]."""
        return self.power_at_current_kw(self.current_min_a)


@dataclass(frozen=True, kw_only=True)
class ControllerSettings:
    """The MOMPC problem P2 and how it is solved.

    Attributes
    ----------
    dt_s : sampling period delta t [s].
    horizon_steps : prediction horizon N [steps].
    q_position_per_m2, q_speed_per_mps2 : diagonal of Q on the distance and speed errors.
    s_accel : S, weight of the input effort u^2 [(m/s^2)^-2].
    r_fuel_per_g2 : R, weight of (fuel per step)^2 [g^-2].
    p_soc : P, weight of (SOC - SOC_r)^2 [-].
    soc_ref : SOC_r [-].
    regularisation : added to every weight alpha_i inside the solver so that corner weights
        (a zero alpha) keep the problem strictly convex; the reported objectives are unweighted.
    sqp_iterations : most sequential-convex iterations per step (re-linearise and re-solve
        while the plan moves by more than ``sqp_tolerance``).
    sqp_tolerance_mps2 : stop iterating when no acceleration of the plan moved more [m/s^2].
    power_balance : "physical" (P_e+P_b = P_mot/eta_m in traction, P_mot eta_m when regenerating)
        or "paper" (P_r = eta_m (P_e + P_b) in both directions: 108 % efficient regeneration).
    wheel_power_speed : speed at which wheel power is evaluated over a step: "midpoint"
        ((v(t)+v(t+1))/2, exact kinetic energy balance) or "start" (v(t), the paper's P = F v).
    backend : "dense" (the QP condensed onto accelerations and battery powers from the same
        compiled data, solved by DAQP's active-set method warm-started step to step; the default),
        "fast" (one affine map from parameters to solver data, one persistent Clarabel solver
        updated in place) or "cvxpy" (``problem.solve`` every step; the reference).
    objectives : the controller's objective set: "paper" (P2: a1 J_m + a2 J_f + a3 J_b) or "energy"
        (a1 tracking + max(a1, effort_weight_min) effort + a2 equivalent fuel + a3 charge floor; README).
    objective_settings : the objective sets' own settings where they differ from the set's defaults, by the
        set's name (``config.objective_settings``; a scenario file's ``[controller.energy]``): read with
        :meth:`set_settings`, changed with :meth:`with_set_settings`.
    engine_onoff : on a powertrain whose engine may stop, who decides its on/off over the horizon: "miqp" (one
        binary per step in the horizon QP, solved exactly by DAQP's branch and bound, with the start-stop DP's
        value of the engine's state at the horizon's end), "dp-plan" (the start-stop DP's plan on the reference
        cycle) or "auto" (the MIQP where the objective set's cost prices the on/off: both shipped sets).
    preview : what the controller knows of the reference over its horizon (``control.preview``): "exact" (the
        cycle's, the paper's assumption), "constant" (the reference speed now, held), "decay" (the reference
        acceleration of the last step, decaying with ``preview_decay_s``) or "noisy" (the cycle's plus a seeded
        random walk of ``preview_noise_mps`` one second ahead). With any but "exact" nothing the controller uses
        comes from the cycle beyond its horizon (the energy set's price is the powertrain's J1711 price, the
        start-stop MIQP values the engine's state at the horizon's end at half a start).
    preview_decay_s : the decay time of the "decay" preview [s].
    preview_noise_mps : the "noisy" preview's error one second ahead (it grows with the square root of the lead
        time) [m/s].
    preview_seed : the seed of the "noisy" preview's error.
    """

    dt_s: float = 1.0
    horizon_steps: int = 10
    q_position_per_m2: float = 1.0
    q_speed_per_mps2: float = 1.0
    s_accel: float = 1.0
    r_fuel_per_g2: float = 5.0
    p_soc: float = 300.0
    soc_ref: float = 0.5
    regularisation: float = 1e-4
    sqp_iterations: int = 3
    sqp_tolerance_mps2: float = 0.5
    power_balance: str = "physical"
    wheel_power_speed: str = "midpoint"
    backend: str = "dense"
    objectives: str = "paper"
    engine_onoff: str = "auto"
    preview: str = "exact"
    preview_decay_s: float = 10.0
    preview_noise_mps: float = 0.5
    preview_seed: int = 0
    objective_settings: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        _positive(self, "dt_s", "regularisation", "sqp_tolerance_mps2")
        object.__setattr__(self, "objective_settings", normal_set_settings(self.objective_settings))
        _non_negative(self, "q_position_per_m2", "q_speed_per_mps2", "r_fuel_per_g2", "p_soc")
        for name in ("horizon_steps", "sqp_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"controller.{name}: must be an integer >= 1, got {value!r}")
        _positive(self, "s_accel", "preview_decay_s")
        _non_negative(self, "preview_noise_mps")
        check_seed("controller.preview_seed", self.preview_seed)
        if not 0 < self.soc_ref < 1:
            raise ConfigError(f"controller.soc_ref: must lie in (0, 1), got {self.soc_ref!r}")
        for name, allowed in (
            ("power_balance", POWER_BALANCES),
            ("wheel_power_speed", WHEEL_POWER_SPEEDS),
            ("backend", SOLVER_BACKENDS),
            ("objectives", OBJECTIVE_SETS),
            ("engine_onoff", ENGINE_ONOFF),
            ("preview", PREVIEWS),
        ):
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"controller.{name}: must be one of {', '.join(allowed)}, got {getattr(self, name)!r}"
                )

    def set_settings(self, name: str) -> Any:
        """The settings of objective set ``name`` (its registered default where these settings predate it), or
        None for a set without settings."""
        return dict(self.objective_settings).get(name, SET_SETTINGS.get(name))

    def with_set_settings(self, name: str, settings: Any) -> ControllerSettings:
        """A copy whose objective set ``name`` has ``settings``."""
        pairs = dict(self.objective_settings) | {name: settings}
        return replace(self, objective_settings=tuple(pairs.items()))
