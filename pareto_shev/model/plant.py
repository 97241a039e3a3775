"""The exact plant: the powertrain's power flow (``model.powertrain``) and the low-level power manager.

The power manager takes the controller's acceleration and battery power: the engine takes the
balance within its limits, the battery the rest within its current and SOC limits, friction the
braking surplus (the brake blending's share always, and whatever the battery cannot absorb). The
engine delivers at most what its response allows after the last step's power
(``model.components.genset_response``). If traction power is still short, or the motor's torque
envelope or the tyres are exceeded, the acceleration is reduced (and recorded). No limit is ever
violated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pareto_shev.config.scenario import Scenario
from pareto_shev.model.components.battery import next_soc
from pareto_shev.model.components.vehicle import speed_factor, traction_force_n
from pareto_shev.model.scenario_powertrain import Case, resolve_case

ACCEL_CUT_REPORTED_MPS2 = 1e-9
"""A reduction of the commanded acceleration counts as ``accel_cut`` above this [m/s^2]."""

STEPS_FREE = 10**9
"""Steps in the engine's state before t = 0: no minimum time holds it (e_0 is free)."""


@dataclass(frozen=True, slots=True)
class PlantState:
    """Physical state x = [s, v], SOC, and the engine's state with the steps it has held it."""

    position_m: float
    speed_mps: float
    soc: float
    engine_on: bool = True
    engine_steps: int = STEPS_FREE
    engine_power_kw: float = 0.0
    """The genset's electric power over the last step (0 before the first and while off) [kW]: where a genset
    that takes time to answer (``model.components.genset_response``) starts from."""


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
    engine_on: bool = True
    engine_start: bool = False
    engine_forced_start: bool = False
    start_fuel_g: float = 0.0
    engine_available_kw: float = 0.0
    """The most the genset could deliver over the step (its maximum, its response's P_avail, 0 while off) [kW]."""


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
    subject
        A case (``model.scenario_powertrain``), or a scenario resolved here: its powertrain, and the controller's
        ``dt_s`` and ``wheel_power_speed``.
    """

    def __init__(self, subject: Scenario | Case) -> None:
        self.case = case = resolve_case(subject)
        self.scenario = scenario = case.scenario
        self.pt = case.powertrain
        self.battery = self.pt.battery
        self.genset = self.pt.genset
        c = scenario.controller
        self.dt = c.dt_s
        self.kappa = speed_factor(c.wheel_power_speed, c.dt_s)
        self.pe_max = self.genset.power_max_kw
        self.response = self.pt.genset_response

    def wheel_power_kw(self, accel: float, speed: float, grade: float) -> float:
        """P_w = F_t v_p over the step [kW]."""
        vp = speed + self.kappa * accel
        return traction_force_n(self.pt.road_load, accel, speed, grade, self.kappa) * vp / 1000.0

    def electric_demand_kw(self, accel: float, speed: float, grade: float) -> float:
        """P_e + P_b needed for ``accel`` without battery-limited friction [kW]."""
        vp = speed + self.kappa * accel
        return self.pt.electric_kw(self.wheel_power_kw(accel, speed, grade), vp)

    def accel_bounds(self, speed: float, grade: float) -> tuple[float, float]:
        """Accelerations that keep 0 <= v+ <= v_max and the traction force inside its box."""
        pt = self.pt
        lo = -speed / self.dt
        hi = (pt.speed_limit_mps - speed) / self.dt
        f_min, f_max = pt.force_min_n, pt.traction_force_limit_n(speed)
        if traction_force_n(pt.road_load, lo, speed, grade, self.kappa) < f_min:
            lo = self._accel_at_force(f_min, speed, grade, inside=1.0)
        if traction_force_n(pt.road_load, hi, speed, grade, self.kappa) > f_max:
            hi = self._accel_at_force(f_max, speed, grade, inside=-1.0)
        return lo, hi

    def _accel_at_force(self, force_n: float, speed: float, grade: float, inside: float) -> float:
        """The acceleration whose traction force is ``force_n``, on the side ``inside`` of the box.

        F(a) = m a + c2 (v + kappa a)^2 + c1 (v + kappa a) + c0 is increasing in a on the physical branch,
        so the root is the larger one of the quadratic, in the form that stays accurate as kappa -> 0;
        it is then moved by a few ulps until F(a) is inside the box (``inside`` = +1 for the lower
        bound, -1 for the upper).
        """
        rl, k = self.pt.road_load, self.kappa
        c2, c1, c0 = rl.quadratic_n_per_mps2, rl.linear_n_per_mps, rl.constant_n(grade)
        quad = c2 * k * k
        lin = rl.inertial_mass_kg + 2.0 * c2 * speed * k + c1 * k
        const = c2 * speed * speed + c1 * speed + c0 - force_n
        accel = -2.0 * const / (lin + math.sqrt(max(lin * lin - 4.0 * quad * const, 0.0)))
        for _ in range(8):
            if inside * (traction_force_n(rl, accel, speed, grade, k) - force_n) >= 0.0:
                break
            accel = math.nextafter(accel, inside * math.inf)
        return accel

    def initial_state(self, scenario: Scenario) -> PlantState:
        """The scenario's initial state; the engine as it was before t = 0 (on for an always-on engine)."""
        before_on = scenario.engine_on_initial or self.pt.engine.decide(False, STEPS_FREE, False, False, self.dt)[0]
        return PlantState(scenario.position_initial_m, scenario.speed_initial_mps, scenario.soc_initial, before_on)

    def _split(
        self, demand: float, battery_cmd_kw: float, pe_max: float, pb_lo: float, pb_hi: float
    ) -> tuple[float, float]:
        """(P_e, P_b) for the electric demand: the engine takes the balance of the battery command within its limits
        (0 .. ``pe_max``, at least the rule's least power while on), the battery the rest within its own."""
        pe_min = min(self.pt.engine.power_min_kw, pe_max)  # 0 when off
        pe = min(max(demand - battery_cmd_kw, pe_min), pe_max)
        pb = demand - pe
        if pb > pb_hi:
            pe = min(pe_max, demand - pb_hi)
            pb = demand - pe
        elif pb < pb_lo:
            pe = max(0.0, demand - pb_lo)  # the least power while on yields where the battery cannot take it
            pb = demand - pe
        return pe, pb

    def step(
        self, state: PlantState, accel_cmd: float, battery_cmd_kw: float, grade: float, engine_on_cmd: bool = True
    ) -> tuple[PlantState, StepRecord]:
        """Apply the controller's acceleration and battery power for one step.

        Returns the next state and the record of what was applied.
        """
        v, pt = state.speed_mps, self.pt
        lo, hi = self.accel_bounds(v, grade)
        accel = min(max(accel_cmd, lo), hi)
        pb_lo, pb_hi = self.battery.power_bounds_kw(state.soc, self.dt)
        demand = self.electric_demand_kw(accel, v, grade)
        on, started, forced = pt.engine.decide(
            state.engine_on, state.engine_steps, engine_on_cmd, demand > pb_hi, self.dt
        )
        pe_max = self.response.available_kw(state.engine_power_kw, self.dt, self.pe_max) if on else 0.0
        supply_max = pe_max + pb_hi
        cut = False
        if demand > supply_max:
            asked = accel
            accel = _largest_true(lambda a: self.electric_demand_kw(a, v, grade) <= supply_max, lo, accel)
            demand = self.electric_demand_kw(accel, v, grade)
            # a plan at the supply's edge overshoots it by rounding: that is not a cut the controller sees
            cut = asked - accel > ACCEL_CUT_REPORTED_MPS2
        pe, pb = self._split(demand, battery_cmd_kw, pe_max, pb_lo, pb_hi)
        wheel = self.wheel_power_kw(accel, v, grade)
        request = pt.shaft_request_kw(wheel)
        # the brake blending's friction share and what the motor's envelope cannot take are already off
        motor = pt.motor_mechanical_kw(wheel, v + self.kappa * accel)
        if pb < pb_lo:  # braking beyond what the battery can take: friction absorbs the rest
            pb = pb_lo
            motor = pt.motor_for_electric_kw(pe + pb, v + self.kappa * accel)
        pb = min(max(pb, pb_lo), pb_hi)
        brake = request - motor
        current = self.battery.current_a(pb, state.soc)
        w_e, tau_e = self.genset.operating_point(pe)
        record = StepRecord(
            accel_mps2=accel,
            wheel_power_kw=wheel,
            power_request_kw=request,
            motor_power_kw=motor,
            engine_power_kw=pe,
            battery_power_kw=pb,
            brake_power_kw=min(brake, 0.0),
            battery_current_a=current,
            fuel_rate_gps=float(self.genset.fuel_gps(pe)) if on else 0.0,
            engine_speed_radps=w_e if on else 0.0,
            engine_torque_nm=tau_e if on else 0.0,
            accel_cut=cut,
            engine_on=on,
            engine_start=started,
            engine_forced_start=forced,
            start_fuel_g=pt.engine.start_fuel_g if started else 0.0,
            engine_available_kw=pe_max,
        )
        return self._next(state, accel, current, on, pe), record

    def _next(self, state: PlantState, accel: float, current: float, on: bool, pe: float) -> PlantState:
        """The state after one step (Euler kinematics, the exact SOC update, the engine's state and its age)."""
        v = state.speed_mps
        return PlantState(
            position_m=state.position_m + self.dt * v,
            speed_mps=max(0.0, v + self.dt * accel),
            soc=next_soc(self.battery, state.soc, current, self.dt),
            engine_on=on,
            engine_steps=state.engine_steps + 1 if on == state.engine_on else 1,
            engine_power_kw=pe,
        )
