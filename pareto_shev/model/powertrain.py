"""A series HEV's powertrain as one object of components: road load, driveline with brake blending, motor,
genset and battery (``model.components.road_load``, ``model.components.motor``, ``model.components.genset``,
``model.components.battery``).

The plant, the controller's horizon problem, the exact (IPOPT) problem, the DP and the audit all read
the same :class:`Powertrain`, so they cannot drift. The power flow of one step (powers in kW):

* wheel power P_w = F_t v_p, F_t = m u + road load(v_p);
* motoring: the motor gives P_m = P_w / eta_d; braking: it may take P_m = s eta_d P_w of it (``s`` the
  share of the braking wheel torque the motor takes, ``motor_brake_share``; the rest is friction, and
  so is whatever the battery cannot absorb);
* electric power P_e + P_b = P_el(P_m, w) (``model.components.motor``), w the motor speed at v_p.

Friction is counted on the driveline's motor side (s eta_d P_w against eta_d P_w), as the paper's
plant counts the saturated-regeneration friction.

``Scenario.powertrain`` names it: "paper" is built from the scenario's ``vehicle``, ``engine`` and
``battery`` tables (the paper's Table 1, every number as before); any other name or path is a powertrain
file (``model.files.powertrain_file``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from pareto_shev.cache import canonical
from pareto_shev.config.checks import check_number
from pareto_shev.config.paper_numbers import paper_number
from pareto_shev.config.parameters import Battery, Engine, Vehicle
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery import BatteryModel, ConstantBattery
from pareto_shev.model.components.battery_ageing import BlastAgeing
from pareto_shev.model.components.battery_life import BatteryLife, SeverityLife
from pareto_shev.model.components.engine_rules import AlwaysOn, EngineRule
from pareto_shev.model.components.genset import AffineGenset, Genset
from pareto_shev.model.components.genset_response import GensetResponse, InstantResponse
from pareto_shev.model.components.motor import ConstantEfficiencyMotor, Motor
from pareto_shev.model.components.road_load import PhysicalRoadLoad, RoadLoad


@dataclass(frozen=True, kw_only=True)
class Powertrain:
    """Every component of one series HEV (see module docstring).

    Attributes
    ----------
    name : its name (a shipped powertrain's, or the file's stem).
    road_load : ``model.components.road_load``.
    wheel_radius_m, final_drive_ratio : motor speed w = v g / R_w [m, -].
    driveline_efficiency : eta_d, wheel to motor shaft, both directions [-].
    motor_brake_share : s, the share of the braking wheel torque the motor may take [-].
    motor, genset, battery : the components.
    speed_max_mps : the vehicle's top speed (the motor's speed limit lowers it) [m/s].
    adhesion_coeff : mu: |F_t| <= mu m g [-].
    aux_load_w : a constant auxiliary electrical load (lights, pumps, HVAC fans) drawn from the genset or the
        battery at every step, whether the vehicle moves or not [W].
    battery_life : the pack's life model.
    battery_ageing : the pack's ageing model over years (BLAST-Lite).
    """

    name: str
    road_load: RoadLoad
    wheel_radius_m: float
    final_drive_ratio: float
    driveline_efficiency: float
    motor_brake_share: float
    motor: Motor
    genset: Genset
    battery: BatteryModel
    speed_max_mps: float
    adhesion_coeff: float
    engine: EngineRule = AlwaysOn()
    """Whether the engine may switch off (``model.components.engine_rules``): always on unless the file says
    otherwise."""
    aux_load_w: float = 0.0
    battery_life: BatteryLife = SeverityLife()
    """How much of the pack's life a run uses (``model.components.battery_life``): Wang et al.'s LFP law unless the
    file says otherwise (an assumption for a pack of unknown chemistry)."""
    battery_ageing: BlastAgeing = BlastAgeing()
    """The pack's ageing over years of a daily duty (``model.components.battery_ageing``, BLAST-Lite): read only
    on request (``pareto-shev life --blast``), never by a run."""
    genset_response: GensetResponse = InstantResponse()
    """How fast the genset's power can rise (``model.components.genset_response``): at once unless the file has a
    ``[genset.response]``."""
    fields_changed: tuple[tuple[str, Any], ...] = ()
    """The file's fields a scenario changed (``Scenario.powertrain_fields``), with the other side of a sign-symmetric
    limit it implied (``model.files.powertrain_file.with_fields``): (dotted field, value) pairs."""

    def __post_init__(self) -> None:
        check_number("aux_load_w", self.aux_load_w, low=0.0)
        for name in ("wheel_radius_m", "final_drive_ratio", "speed_max_mps", "adhesion_coeff"):
            check_number(name, getattr(self, name), low=0.0, open_low=True)
        for name in ("driveline_efficiency", "motor_brake_share"):
            check_number(name, getattr(self, name), low=0.0, high=1.0, open_low=True)
        if self.engine.power_min_kw > self.genset.power_max_kw:
            raise ConfigError(
                f"genset.start_stop.power_min_kw: {self.engine.power_min_kw!r} kW is above the genset's "
                f"power_max_kw {self.genset.power_max_kw!r} kW"
            )

    def describe(self) -> dict[str, Any]:
        """What a run's ``summary.json`` records of the powertrain it ran: its name, a SHA-256 of its whole
        content (every number and table, as the cache keys see it) and its numbers, each component with the
        model it is."""
        doc: dict[str, Any] = {"name": self.name}
        doc["content_sha256"] = hashlib.sha256(json.dumps(canonical(self), sort_keys=True).encode()).hexdigest()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value):
                doc[f.name] = {"model": type(value).__name__, **dataclasses.asdict(value)}
            elif f.name != "name":
                doc[f.name] = value
        return doc

    @property
    def speed_limit_mps(self) -> float:
        """The top speed: the vehicle's, or the motor's speed limit if lower [m/s]."""
        return min(self.speed_max_mps, self.motor.speed_max_radps * self.wheel_radius_m / self.final_drive_ratio)

    # --- the vehicle ------------------------------------------------------------------------
    @property
    def mass_kg(self) -> float:
        return self.road_load.mass_kg

    @property
    def force_max_n(self) -> float:
        """Largest traction force the tyres take, mu m g [N]."""
        return self.adhesion_coeff * self.road_load.mass_kg * self.road_load.gravity_mps2

    @property
    def force_min_n(self) -> float:
        """Largest braking force (negative), -mu m g [N]."""
        return -self.force_max_n

    def motor_speed_radps(self, speed_mps: Any) -> Any:
        """w = v g / R_w [rad/s]."""
        if isinstance(speed_mps, float):
            return speed_mps * self.final_drive_ratio / self.wheel_radius_m
        return np.asarray(speed_mps) * self.final_drive_ratio / self.wheel_radius_m

    def traction_force_limit_n(self, speed_mps: float) -> float:
        """The largest traction force: adhesion, and the motor's torque envelope at this speed [N]."""
        torque = self.motor.torque_limit_nm(self.motor_speed_radps(speed_mps))
        return min(self.force_max_n, torque * self.final_drive_ratio * self.driveline_efficiency / self.wheel_radius_m)

    @property
    def qp_force_max_n(self) -> float:
        """The controller's constant traction force bound: adhesion and the motor's low-speed torque [N]."""
        return self.traction_force_limit_n(0.0)

    # --- power flow -------------------------------------------------------------------------
    def shaft_request_kw(self, wheel_kw: float) -> float:
        """The power at the motor's side of the driveline with no friction: P_w / eta_d, or P_w eta_d braking."""
        eta = self.driveline_efficiency
        return wheel_kw / eta if wheel_kw >= 0 else wheel_kw * eta

    def motor_mechanical_kw(self, wheel_kw: float, speed_mps: float) -> float:
        """What the motor gives (> 0) or takes (< 0) by the brake blending and, generating, within its envelope at
        this speed (friction takes the rest), before any battery limit [kW]."""
        request = self.shaft_request_kw(wheel_kw)
        if request >= 0:
            return request
        return max(self.motor_brake_share * request, -self.motor.power_limit_kw(self.motor_speed_radps(speed_mps)))

    @property
    def aux_load_kw(self) -> float:
        """The auxiliary electrical load [kW]."""
        return self.aux_load_w / 1000.0

    def electric_kw(self, wheel_kw: float, speed_mps: float) -> float:
        """P_e + P_b for wheel power ``wheel_kw`` at speed ``speed_mps`` (brake blending and the motor's envelope
        generating, no battery limit; the auxiliary load included) [kW]."""
        mech = self.motor_mechanical_kw(wheel_kw, speed_mps)
        return self.motor.electric_kw(mech, self.motor_speed_radps(speed_mps)) + self.aux_load_kw

    def motor_for_electric_kw(self, electric_kw: float, speed_mps: float) -> float:
        """The motor's mechanical power when P_e + P_b = ``electric_kw`` (the auxiliary load served first) [kW]."""
        return self.motor.mechanical_kw(electric_kw - self.aux_load_kw, self.motor_speed_radps(speed_mps))

    def plan_lines(self, wheel_power_w: Any, speed_radps: Any) -> PlanLines:
        """The motor's lines of P_el against wheel power at the plan, their intercepts raised by the auxiliary
        load: the controller's convex model of P_e + P_b (:class:`PlanLines`)."""
        return PlanLines(self, np.asarray(wheel_power_w, dtype=float), speed_radps)

    def marginal_fuel_g_per_kj(self) -> float:
        """The genset's marginal fuel at its most efficient power [g/kJ]: alpha for the paper's affine map."""
        return float(self.genset.derivatives(self.genset.most_efficient_kw())[0])

    def j1711_price_g_per_soc(self, soc: float) -> float:
        """A unit of SOC at :meth:`marginal_fuel_g_per_kj` and the open-circuit voltage at ``soc`` [g] (SAE J1711's
        constant valuation of charge)."""
        return self.marginal_fuel_g_per_kj() * self.battery.capacity_c * float(self.battery.ocv_v(soc)) / 1000.0

    @property
    def electric_max_kw(self) -> float:
        """Engine plus battery at the qp box's battery maximum [kW]."""
        return self.genset.power_max_kw + self.battery.qp_power_box_kw()[1]


class PlanLines:
    """The motor's lines at a plan, intercepts raised by the auxiliary load.

    ``tangents``: the plan's tangents on each branch (traction slope, intercept, regeneration slope, intercept:
    ``Motor.plan_lines``); ``kinked`` (computed when first asked: an objective set whose drivetrain is one
    equality never pays for it): the same with the line across the map's kink nearest the plan
    (``Motor.plan_kink_lines``: six numbers per step, the plan's tangent replaced by the one from below where the
    plan is on the kink).
    """

    def __init__(self, powertrain: Powertrain, wheel_power_w: np.ndarray, speed_radps: Any) -> None:
        self._pt, self._wheel, self._speed = powertrain, wheel_power_w, speed_radps
        self._speed_slopes: dict[bool, tuple[np.ndarray, ...]] = {}
        pt, aux = powertrain, powertrain.aux_load_kw
        self._raw = pt.motor.plan_lines(pt.driveline_efficiency, pt.motor_brake_share, wheel_power_w, speed_radps)
        st, it, sr, ir = self._raw
        self.tangents = (st, it + aux, sr, ir + aux)
        self._kinked: tuple[Any, ...] | None = None

    @property
    def kinked(self) -> tuple[Any, ...]:
        if self._kinked is None:
            pt, aux = self._pt, self._pt.aux_load_kw
            kt, ki, kr, kri, sk, ik = pt.motor.plan_kink_lines(
                pt.driveline_efficiency, pt.motor_brake_share, self._wheel, self._speed, self._raw
            )
            self._kinked = (kt, ki + aux, kr, kri + aux, sk, ik + aux)
        return self._kinked

    def speed_slopes(self, kinked: bool) -> tuple[np.ndarray, ...]:
        """How each line's value at the plan's wheel power changes with the motor speed [kW per rad/s]: one per line
        of ``tangents`` (traction, regeneration) or of ``kinked`` (and the kink line); ``Motor.plan_line_speed_slopes``.

        A mapped motor's lines are tangents in the wheel power at the plan's speed, but its P_el also depends on the
        speed at a given power; the horizon problem adds these slopes times its speed's change, so that its model
        is exact to first order in the acceleration and the speed (0 for a motor that does not depend on the speed).
        """
        if kinked not in self._speed_slopes:
            pt = self._pt
            self._speed_slopes[kinked] = pt.motor.plan_line_speed_slopes(
                pt.driveline_efficiency, pt.motor_brake_share, self._wheel, self._speed, kinked
            )
        return self._speed_slopes[kinked]


def paper_powertrain(vehicle: Vehicle, engine: Engine, battery: Battery, power_balance: str = "physical") -> Powertrain:
    """The paper's Table 1 (a physical road load, constant efficiencies, an affine genset, a constant battery),
    from the scenario's ``vehicle``, ``engine`` and ``battery`` tables (whose defaults are the shipped ``paper.toml``,
    ``config.paper_numbers``; the two fields no table has, the final drive and the motor's brake share, from it)."""
    return Powertrain(
        name="paper",
        road_load=PhysicalRoadLoad(
            mass_kg=vehicle.mass_kg,
            drag_coeff_n_per_mps2=vehicle.drag_coeff_n_per_mps2,
            rolling_coeff=vehicle.rolling_coeff,
            gravity_mps2=vehicle.gravity_mps2,
        ),
        wheel_radius_m=vehicle.wheel_radius_m,
        final_drive_ratio=paper_number("vehicle", "final_drive_ratio"),
        driveline_efficiency=vehicle.driveline_efficiency,
        motor_brake_share=paper_number("vehicle", "motor_brake_share"),
        motor=ConstantEfficiencyMotor(efficiency=vehicle.motor_efficiency, paper_balance=power_balance == "paper"),
        genset=AffineGenset(
            alpha_gps_per_kw=engine.fuel_alpha_gps_per_kw,
            beta_gps=engine.fuel_beta_gps,
            power_max_kw=engine.power_max_kw,
            speed_min_radps=engine.speed_min_radps,
            speed_max_radps=engine.speed_max_radps,
            torque_min_nm=engine.torque_min_nm,
            torque_max_nm=engine.torque_max_nm,
            line_power_kw=engine.operating_line_power_kw,
            line_speed_radps=engine.operating_line_speed_radps,
        ),
        battery=ConstantBattery(params=battery),
        speed_max_mps=vehicle.speed_max_mps,
        adhesion_coeff=vehicle.adhesion_coeff,
    )
