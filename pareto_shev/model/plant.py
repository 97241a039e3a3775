"""The exact plant: drivetrain power flow and the low-level power manager.

Power flow for one step (all powers in kW, positive towards the wheels):

* requested power P_r = P_w / eta when P_w >= 0, P_w eta when braking;
* the motor delivers P_mot = P_r - P_fric, where friction P_fric <= 0 takes only the braking
  power that the electric side cannot absorb;
* electric power P_e + P_b = P_mot / eta_m in traction and P_mot eta_m when regenerating
  ("physical" balance), or P_mot / eta_m in both directions (the paper's literal
  P_r = eta_m (P_e + P_b), "paper" balance).

The power manager takes the controller's acceleration and battery power: the engine takes the
balance within its limits, the battery the rest within its current and SOC limits, friction the
braking surplus; if traction power is still short, the acceleration is reduced (and recorded).
No limit is ever violated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pareto_shev.config.scenario import Scenario
from pareto_shev.model import battery as bat
from pareto_shev.model import engine as eng
from pareto_shev.model.vehicle import resistance_scalar_n, speed_factor, traction_force_n, wheel_power_w


@dataclass(frozen=True, slots=True)
class PlantState:
    """Physical state x = [s, v] and SOC."""

    position_m: float
    speed_mps: float
    soc: float


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What the plant did over one step [t, t + dt)."""

    accel_mps2: float
    wheel_power_kw: float
    power_request_kw: float
    motor_power_kw: float
    engine_power_kw: float
    battery_power_kw: float
    brake_power_kw: float
    battery_current_a: float
    fuel_rate_gps: float
    engine_speed_radps: float
    engine_torque_nm: float
    accel_cut: bool


def electric_power_kw(request_kw: float, eta_m: float, balance: str) -> float:
    """P_e + P_b needed for a motor power ``request_kw`` (no friction)."""
    if request_kw >= 0 or balance == "paper":
        return request_kw / eta_m
    return request_kw * eta_m


def motor_power_from_electric_kw(electric_kw: float, eta_m: float, balance: str) -> float:
    """Inverse of :func:`electric_power_kw`."""
    if electric_kw >= 0 or balance == "paper":
        return electric_kw * eta_m
    return electric_kw / eta_m


def request_power_kw(wheel_kw: float, eta: float) -> float:
    """P_r = P_w / eta in traction, P_w eta when braking."""
    return wheel_kw / eta if wheel_kw >= 0 else wheel_kw * eta


def _largest_true(pred, lo: float, hi: float, iters: int = 60) -> float:
    """Largest x in [lo, hi] with pred(x), for pred true at lo and monotone (true then false)."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if pred(mid):
            lo = mid
        else:
            hi = mid
    return lo


class Plant:
    """The exact nonlinear SHEV used as the truth of every simulation.

    Parameters
    ----------
    scenario
        Vehicle, engine, battery, and the controller's ``dt_s``, ``power_balance`` and
        ``wheel_power_speed`` choices.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.vehicle = scenario.vehicle
        self.engine = scenario.engine
        self.battery = scenario.battery
        c = scenario.controller
        self.dt = c.dt_s
        self.balance = c.power_balance
        self.kappa = speed_factor(c.wheel_power_speed, c.dt_s)
        self.pe_max = self.engine.power_max_kw

    def electric_demand_kw(self, accel: float, speed: float, grade: float) -> float:
        """P_e + P_b needed for ``accel`` without friction [kW]."""
        wheel = wheel_power_w(self.vehicle, accel, speed, grade, self.kappa) / 1000.0
        req = request_power_kw(wheel, self.vehicle.driveline_efficiency)
        return electric_power_kw(req, self.vehicle.motor_efficiency, self.balance)

    def accel_bounds(self, speed: float, grade: float) -> tuple[float, float]:
        """Accelerations that keep 0 <= v+ <= v_max and the traction force inside its box."""
        veh = self.vehicle
        lo = -speed / self.dt
        hi = (veh.speed_max_mps - speed) / self.dt
        resistance = resistance_scalar_n(veh, grade)
        if traction_force_n(veh, lo, speed, grade, self.kappa) < veh.force_min_n:
            lo = self._accel_at_force(veh.force_min_n, speed, grade, resistance, inside=1.0)
        if traction_force_n(veh, hi, speed, grade, self.kappa) > veh.force_max_n:
            hi = self._accel_at_force(veh.force_max_n, speed, grade, resistance, inside=-1.0)
        return lo, hi

    def _accel_at_force(self, force_n: float, speed: float, grade: float, resistance: float, inside: float) -> float:
        """The acceleration whose traction force is ``force_n``, on the side ``inside`` of the box.

        F(a) = m a + C_A (v + kappa a)^2 + R is increasing in a on the physical branch, so the
        root is the larger one of the quadratic, in the form that stays accurate as kappa -> 0;
        it is then moved by a few ulps until F(a) is inside the box (``inside`` = +1 for the lower
        bound, -1 for the upper).
        """
        veh, k = self.vehicle, self.kappa
        quad = veh.drag_coeff_n_per_mps2 * k * k
        lin = veh.mass_kg + 2.0 * veh.drag_coeff_n_per_mps2 * speed * k
        const = veh.drag_coeff_n_per_mps2 * speed * speed + resistance - force_n
        accel = -2.0 * const / (lin + math.sqrt(max(lin * lin - 4.0 * quad * const, 0.0)))
        for _ in range(8):
            if inside * (traction_force_n(veh, accel, speed, grade, k) - force_n) >= 0.0:
                break
            accel = math.nextafter(accel, inside * math.inf)
        return accel

    def step(
        self, state: PlantState, accel_cmd: float, battery_cmd_kw: float, grade: float
    ) -> tuple[PlantState, StepRecord]:
        """Apply the controller's acceleration and battery power for one step.

        Returns the next state and the record of what was applied.
        """
        v = state.speed_mps
        lo, hi = self.accel_bounds(v, grade)
        accel = min(max(accel_cmd, lo), hi)
        pb_lo, pb_hi = bat.power_bounds_kw(self.battery, state.soc, self.dt)
        supply_max = self.pe_max + pb_hi
        demand = self.electric_demand_kw(accel, v, grade)
        cut = False
        if demand > supply_max:
            accel = _largest_true(lambda a: self.electric_demand_kw(a, v, grade) <= supply_max, lo, accel)
            demand = self.electric_demand_kw(accel, v, grade)
            cut = True
        pe = min(max(demand - battery_cmd_kw, 0.0), self.pe_max)
        pb = demand - pe
        if pb > pb_hi:
            pe = min(self.pe_max, demand - pb_hi)
            pb = demand - pe
        elif pb < pb_lo:
            pe = max(0.0, demand - pb_lo)
            pb = demand - pe
        wheel = wheel_power_w(self.vehicle, accel, v, grade, self.kappa) / 1000.0
        request = request_power_kw(wheel, self.vehicle.driveline_efficiency)
        eta_m = self.vehicle.motor_efficiency
        if pb < pb_lo:  # braking beyond what the battery can take: friction absorbs the rest
            pb = pb_lo
            motor = motor_power_from_electric_kw(pe + pb, eta_m, self.balance)
        else:
            motor = request
        pb = min(max(pb, pb_lo), pb_hi)
        brake = request - motor
        current = bat.current_a(self.battery, pb)
        w_e, tau_e = eng.operating_point(self.engine, pe)
        record = StepRecord(
            accel_mps2=accel,
            wheel_power_kw=wheel,
            power_request_kw=request,
            motor_power_kw=motor,
            engine_power_kw=pe,
            battery_power_kw=pb,
            brake_power_kw=min(brake, 0.0),
            battery_current_a=current,
            fuel_rate_gps=float(eng.fuel_rate_gps(self.engine, pe)),
            engine_speed_radps=w_e,
            engine_torque_nm=tau_e,
            accel_cut=cut,
        )
        nxt = PlantState(
            position_m=state.position_m + self.dt * v,
            speed_mps=max(0.0, v + self.dt * accel),
            soc=bat.next_soc(self.battery, state.soc, current, self.dt),
        )
        return nxt, record


def is_finite_record(record: StepRecord) -> bool:
    """True when every number in the record is finite (a sanity guard for the loop)."""
    return all(math.isfinite(getattr(record, f)) for f in record.__slots__ if f != "accel_cut")
