"""Rule-based energy management on the same exact plant: ADVISOR's series thermostat and ECMS."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pareto_shev.baselines.drive import SpeedTrace, drive
from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.engine_rules import EngineRule
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.simulation.closed_loop import RunResult


# --- thermostat ---------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Thermostat:
    """ADVISOR-style series thermostat: the engine runs at ``engine_power_kw`` from when SOC falls
    below ``soc_low`` until it rises above ``soc_high``, and idles otherwise.

    The default engine power is the genset's most efficient point (least fuel per kJ): the maximum
    for a linear fuel map (efficiency P / (alpha P + beta) rises with P).
    """

    soc_low: float = 0.45
    soc_high: float = 0.55
    engine_power_kw: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.soc_low < self.soc_high <= 1:
            raise ConfigError(f"thermostat.soc_low: must satisfy 0 <= soc_low < soc_high <= 1, got {self.soc_low!r}")

    def run(self, subject: Scenario | Case, trace: SpeedTrace) -> RunResult:
        case = resolve_case(subject)
        genset = case.powertrain.genset
        p_on = genset.most_efficient_kw() if self.engine_power_kw is None else self.engine_power_kw
        state = {"on": case.scenario.soc_initial < self.soc_low}

        def decide(t: int, soc: float, demand: float, was_on: bool) -> tuple[float, bool]:
            if soc < self.soc_low:
                state["on"] = True
            elif soc > self.soc_high:
                state["on"] = False
            # off: the engine gives nothing (it idles where it cannot stop, and stops where it can)
            return demand - (p_on if state["on"] else 0.0), state["on"]

        return drive(case, trace, decide, "thermostat")


# --- ECMS ---------------------------------------------------------------------------------------
def ecms_battery_power_kw(subject: Scenario | Case, s: float, demand: float, soc: float) -> float:
    """Instantaneous ECMS split: minimise fuel(P_e) + s m V_oc I_b(P_b) / 1000 with P_e + P_b = demand, m the
    genset's marginal fuel at its most efficient power (alpha for a linear map).

    The battery's chemical power V_oc I_b(P_b) is convex, and so is the fuel curve: the optimum within the engine
    and battery limits is found by golden section on P_b, for every genset alike (for a linear map it is the
    closed form P_b* = V_oc^2 (1 - s^2) / (4000 R_b) kW, clipped, where the chemical power's slope
    V_oc / sqrt(V_oc^2 - 4000 R_b P_b) equals 1 / s: a test). s < 1 values battery energy below engine energy
    (discharge), s > 1 above it (charge from the engine).
    """
    case = resolve_case(subject)
    pt = case.powertrain
    b, genset = pt.battery, pt.genset
    lo, hi = b.power_bounds_kw(soc, case.scenario.controller.dt_s)
    if demand <= 0:  # braking: regenerate as much as the battery takes; the engine idles
        return max(demand, lo)
    left, right = max(demand - genset.power_max_kw, lo), min(hi, demand)
    if left >= right:  # the demand beyond both sources: the battery at its limit, never a command beyond it
        return right
    m = pt.marginal_fuel_g_per_kj()
    v = float(b.ocv_v(soc))

    def cost(pb: float) -> float:
        return float(genset.fuel_gps(demand - pb)) + s * m * v * b.current_a(pb, soc) / 1000.0

    golden = (math.sqrt(5.0) - 1.0) / 2.0
    a, c = left, right
    for _ in range(60):
        x1, x2 = c - golden * (c - a), a + golden * (c - a)
        if cost(x1) <= cost(x2):
            c = x2
        else:
            a = x1
    return 0.5 * (a + c)


def ecms_decision(subject: Scenario | Case, s: float, demand: float, soc: float, was_on: bool) -> tuple[float, bool]:
    """(battery power [kW], engine on) of the instantaneous ECMS: where the engine can stop, off when the
    battery alone supplies the step at a lower equivalent cost than running (a start costs its fuel spread over
    the step: start_fuel_g / dt); an engine that cannot stop runs (:func:`ecms_battery_power_kw`)."""
    case = resolve_case(subject)
    pb_on = ecms_battery_power_kw(case, s, demand, soc)
    return case.powertrain.engine.choose(_EcmsChoice(case, s, demand, soc, was_on, pb_on))


@dataclass(frozen=True)
class _EcmsChoice:
    """The ECMS's step for each way the engine may behave (``engine_rules.RuleCases``)."""

    case: Case
    s: float
    demand: float
    soc: float
    was_on: bool
    pb_on: float

    def always_on(self) -> tuple[float, bool]:
        return self.pb_on, True

    def may_stop(self, rule: EngineRule) -> tuple[float, bool]:
        pt, s, demand, soc, pb_on = self.case.powertrain, self.s, self.demand, self.soc, self.pb_on
        b, dt = pt.battery, self.case.scenario.controller.dt_s
        lo, hi = b.power_bounds_kw(soc, dt)
        if demand > hi:  # the battery alone cannot supply the step
            return pb_on, True
        m, v = pt.marginal_fuel_g_per_kj(), float(b.ocv_v(soc))

        def charge(pb: float) -> float:
            return s * m * v * float(b.current_a(pb, soc)) / 1000.0

        start = 0.0 if self.was_on else rule.start_fuel_g / dt
        cost_on = float(pt.genset.fuel_gps(max(demand - pb_on, 0.0))) + charge(pb_on) + start
        pb_off = max(demand, lo)
        return (pb_off, False) if charge(pb_off) <= cost_on else (pb_on, True)


@dataclass(frozen=True, kw_only=True)
class Ecms:
    """ECMS with a constant equivalence factor, tuned for charge-sustaining operation.

    ``equivalence_factor`` None: bisection on s in [s_min, s_max] so that the final SOC equals
    the target (default the initial SOC), to ``soc_tolerance``.
    """

    equivalence_factor: float | None = None
    target_soc: float | None = None
    s_min: float = 0.0
    s_max: float = 2.0
    soc_tolerance: float = 1e-4
    max_iterations: int = 40

    def run_with(self, subject: Scenario | Case, trace: SpeedTrace, s: float) -> RunResult:
        case = resolve_case(subject)

        def decide(t: int, soc: float, demand: float, was_on: bool) -> tuple[float, bool]:
            return ecms_decision(case, s, demand, soc, was_on)

        result = drive(case, trace, decide, "ecms")
        result.summary["equivalence_factor"] = s
        return result

    def run(self, subject: Scenario | Case, trace: SpeedTrace) -> RunResult:
        case = resolve_case(subject)
        if self.equivalence_factor is not None:
            return self.run_with(case, trace, self.equivalence_factor)
        target = case.scenario.soc_initial if self.target_soc is None else self.target_soc
        lo, hi = self.s_min, self.s_max
        best = None
        for _ in range(self.max_iterations):
            mid = 0.5 * (lo + hi)
            best = self.run_with(case, trace, mid)
            err = best.summary["soc_final"] - target
            if abs(err) <= self.soc_tolerance:
                break
            if err < 0:  # ended too low: battery energy must look dearer
                lo = mid
            else:
                hi = mid
        assert best is not None
        best.summary["target_soc"] = target
        return best
