"""The controller's objective sets, one object each, behind one interface (``controller.objectives``).

An objective set owns everything that makes it what it is: the terms of its cost and its drivetrain
balance in the horizon QP (:meth:`build`), its extra parameters and how they are set every step
(:meth:`set_weights`, :meth:`set_terms`), the same cost on the exact problem that IPOPT solves
(:meth:`exact_cost`), its P1 pair (:attr:`p1`), what it must know before a run (:meth:`calibrate`), and, for an
engine that may stop, what its cost leaves to the on/off choice (:meth:`engine_step_costs`: the controller's
mixed-integer QP, ``control.engine.engine_miqp``, adds these to the binaries).
A third set is one class (the :class:`ObjectiveSet` protocol) registered by :func:`register_objective_set`:
tests/control/test_objective_set_plugin.py adds one from outside the package and runs it through run, sweep,
pareto and report. A set's own settings are a frozen dataclass it declares (:attr:`default_settings`,
``config.objective_settings``: a scenario file's ``[controller.NAME]``), read with
``scenario.controller.set_settings(name)``.

* :class:`PaperObjectives` ("paper"): w1 J_m + w2 J_f + w3 J_b, the paper's P2; the drivetrain as the
  equality of the branch the linearisation point lies on, so that J_b (which pays for getting rid of
  charge) cannot dump charge into friction.
* :class:`EnergyObjectives` ("energy"): w1 tracking + we S sum u^2 + w2 [sum dt fuel(P_e)
  + price (dt / Q_b) sum I_b(P_b)] + w3 P_floor max(0, SOC_r - SOC(N))^2: fuel mass plus the charge drawn at
  a positive price, and a one-sided charge floor; energy thrown away only ever costs, so the drivetrain can
  be the exact convex epigraph P_e + P_b >= both lines of its map (friction takes any surplus) and the
  engine power is a decision. The charge term is I_b to second order at the plan (``ql``, ``wq``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from pareto_shev.config.objective_settings import SET_SETTINGS, EnergySettings, register_set_settings
from pareto_shev.config.parameters import OBJECTIVE_SETS as SET_NAMES
from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.charge_price import charge_price_g_per_soc
from pareto_shev.control.horizon import step_layout as sl
from pareto_shev.control.horizon.problem_parts import ProblemParts
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.step_blocks import StepBlock, StepValues

EFFORT_WEIGHT = StepBlock("we", False, "1", "the effort weight: max(alpha1, effort_weight_min) + regularisation", True)
CHARGE_LINEAR = StepBlock(
    "ql", True, "g/kW", "the charge's (and wear's) price, linear in P_b at the plan, w2 folded in"
)
CHARGE_QUADRATIC = StepBlock("wq", True, "g/kW^2", "the charge's (and wear's) curvature in P_b, w2 folded in", True)
CHARGE_SOC = StepBlock("qs", True, "g", "the charge's price times the current's slope in the step's starting SOC")
REGEN_0 = StepBlock("b0", True, "kW", "the drivetrain's generating line P_e + P_b >= b0 + bu u + bv ev: constant")
REGEN_U = StepBlock("bu", True, "kW per m/s^2", "the generating line's slope in the acceleration")
REGEN_V = StepBlock("bv", True, "kW per m/s", "the generating line's slope in the speed error")
KINK_0 = StepBlock("k0", True, "kW", "the line across the drivetrain map's kink nearest the plan: constant")
KINK_U = StepBlock("ku", True, "kW per m/s^2", "the kink line's slope in the acceleration")
KINK_V = StepBlock("kv", True, "kW per m/s", "the kink line's slope in the speed error")


def _per_step(x: Any, n: int) -> np.ndarray:
    """``x`` as one float per horizon step (a constant-efficiency motor's lines are numbers)."""
    if isinstance(x, np.ndarray) and x.shape == (n,) and x.dtype == np.float64:
        return x
    return np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()


class PaperObjectives:
    """The paper's P2 (see module docstring)."""

    name = "paper"
    p1 = ("J1", "J2")
    weight_kpis = ("J_m", "J_f", "J_b")
    """The run KPI each weight scales (a sweep's corner normalisation divides each weight by its KPI's span)."""
    step_blocks: tuple[StepBlock, ...] = ()
    extra_decisions: tuple[str, ...] = ()
    free_blocks = ("u", "pb")
    default_settings = None
    """None: its R and P are the paper's J_f and J_b, which every run reports (``ControllerSettings``)."""

    prices_onoff = True
    """Its horizon cost prices the on/off (:meth:`engine_step_costs`): the engine's states are binaries of its QP."""

    def build(self, parts: ProblemParts, ev_at_k: Any) -> tuple[Any, list]:
        """(the cost, the constraints it adds: the drivetrain balance on the plan's branch)."""
        c, idx, p = parts.scenario.controller, parts.index, parts.p
        b = parts.blocks
        w1, w2, w3 = p[sl.WEIGHT_1], p[sl.WEIGHT_2], p[sl.WEIGHT_3]
        balance = [b["pe"] + b["pb"] == parts.wheel_line]
        j_m = parts.quadratic(
            [
                (idx("es"), c.q_position_per_m2, 1.0, 0.0),
                (idx("ev"), c.q_speed_per_mps2, 1.0, 0.0),
                (idx("u"), c.s_accel, 1.0, 0.0),
            ]
        )
        # R (dt fuel(P_e))^2 [g^2], as the genset's convex model gives it
        fuel_term = parts.pt.genset.convex_fuel().mass_squared_term(parts, w2, c.r_fuel_per_g2, c.dt_s)
        j_b = parts.quadratic([(idx("soc"), c.p_soc, 1.0, -c.soc_ref)])
        return w1 * j_m + fuel_term + w3 * j_b, balance

    def grams_per_cost(self, weights: Weights, scenario: Scenario) -> float:
        """Grams of fuel per unit of this set's horizon cost: none (J_f is a squared fuel mass), NaN."""
        return math.nan

    def engine_step_costs(self, values: StepValues, scenario: Scenario, pt: Any, pe_bar: np.ndarray) -> tuple[Any, Any]:
        """The step's fuel mass m_k = e_k dt fuel(P_e,k) + start_fuel s_k inside J_f's square, R m_k^2: with e_k,
        s_k in {0, 1} and P_e,k = 0 where e_k = 0, R m_k^2 = e_k R (dt fuel)^2 + s_k R (S^2 + 2 S dt fuel). Per step
        (the cost of running beyond the QP's squared-fuel term, its idle part for an affine map; the cost of a
        start, its cross term at the plan's engine power), after :meth:`set_terms` at ``pe_bar``."""
        c = scenario.controller
        w2, r, dt, start = values[sl.WEIGHT_2], c.r_fuel_per_g2, c.dt_s, pt.engine.start_fuel_g
        on = pt.genset.convex_fuel().mass_squared_constant(values, w2, r, dt, pe_bar)
        return on, w2 * r * (start * start + 2.0 * start * dt * pt.genset.fuel_gps(pe_bar))

    def set_weights(self, values: StepValues, weights: Weights, scenario: Scenario) -> None:
        eps = scenario.controller.regularisation
        values[sl.WEIGHT_1] = weights.alpha1 + eps
        values[sl.WEIGHT_2] = weights.alpha2 + eps
        values[sl.WEIGHT_3] = weights.alpha3 + eps

    def line_values(
        self,
        values: StepValues,
        lines: Any,
        wheel: tuple,
        speed: tuple,
        power: np.ndarray,
        pb_min: float,
        margin_kw: float,
    ) -> None:
        """The drivetrain equality of the branch the linearisation point lies on: motoring, generating, or friction
        where generating would exceed the battery's charge limit (the electric side then absorbs exactly that). An
        equality has one line: the plan's tangents (``lines.tangents``), not the kink line; with its change in the
        motor speed (``lines.speed_slopes``; none on friction, where the electric side is the limit)."""
        slope_t, icpt_t, slope_r, icpt_r = lines.tangents
        speed_t, speed_r = lines.speed_slopes(kinked=False)
        wheel0, dp_du, dp_dv = wheel
        w0, wu, wv = speed
        traction = power >= 0.0
        sigma = np.where(traction, slope_t, slope_r)
        icpt = np.where(traction, icpt_t, icpt_r)
        friction = sigma * power / 1000.0 + icpt < pb_min + margin_kw
        gamma = np.where(friction, 0.0, np.where(traction, speed_t, speed_r))
        sigma = np.where(friction, 0.0, sigma) / 1000.0
        values[sl.MOTORING_0] = sigma * wheel0 + np.where(friction, pb_min, icpt) + gamma * w0
        values[sl.MOTORING_U] = sigma * dp_du + gamma * wu
        values[sl.MOTORING_V] = sigma * dp_dv + gamma * wv

    def set_terms(
        self,
        values: StepValues,
        scenario: Scenario,
        pt: Any,
        soc: float,
        pb_bar: np.ndarray,
        curvature: np.ndarray,
        pe_bar: np.ndarray,
    ) -> None:
        """The genset's fuel terms R (dt f(P_e))^2 at the plan (nothing to set for an exact model)."""
        c = scenario.controller
        pt.genset.convex_fuel().set_mass_squared(values, values[sl.WEIGHT_2], c.r_fuel_per_g2, c.dt_s, pe_bar)

    def exact_cost(self, ca: Any, scenario: Scenario, pt: Any, w: tuple, extra: Any, step: dict) -> Any:
        """The stage cost of step k on the exact problem (``control.exact.exact_problem``)."""
        c = scenario.controller
        fuel = c.dt_s * step["fuel_gps"]
        return (
            w[0] * (step["track"] + c.s_accel * step["u"] ** 2)
            + w[1] * c.r_fuel_per_g2 * fuel**2
            + w[2] * c.p_soc * (step["soc"] - c.soc_ref) ** 2
        )

    def exact_terminal(self, ca: Any, scenario: Scenario, w: tuple, soc_end: Any) -> Any:
        return 0

    exact_extras: tuple[str, ...] = ()

    def exact_extra(self, scenario: Scenario, weights: Weights, soc: float) -> list[float]:
        return []

    decides_engine_power = False

    def check(self, scenario: Scenario) -> None:
        """Nothing to know before a run."""

    def calibrate(self, scenario: Scenario, pt: Any, price: Callable[[], float]) -> Scenario:
        return scenario


WEAR_CURRENT_FLOOR_C = 0.05
"""The wear model's least current, as a C-rate: below it the QP's quadratic is the one at this current (the
wear's kink at zero current, smoothed) [1/h]."""


def wear_terms(
    pt: Any, current_a: np.ndarray, i1: np.ndarray, pb_bar: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The horizon QP's model of each step's wear psi(|I_b|) (the powertrain's life law), up to a constant: alpha I^2
    with alpha = psi'(a) / (2 a), a = |I| at the plan (at least ``WEAR_CURRENT_FLOOR_C`` Q_b), the current linear in
    P_b at the plan (I0 + i1 (P_b - P_bar)). Its slope in P_b at the plan is the wear's (so an SQP fixed point away
    from zero current meets the exact problem's first-order conditions); it is convex and the same for charge and
    discharge. Returns its (P_b^2, P_b) coefficients per step [fraction of life per kW^2, per kW]."""
    capacity_ah = pt.battery.capacity_c / 3600.0
    amps = np.maximum(np.abs(np.asarray(current_a, dtype=float)), WEAR_CURRENT_FLOOR_C * capacity_ah)
    alpha = pt.battery_life.step_wear_slope(amps, dt_s, capacity_ah) / (2.0 * amps)
    intercept = np.asarray(current_a, dtype=float) - i1 * pb_bar
    return alpha * i1 * i1, 2.0 * alpha * i1 * intercept


class EnergyObjectives:
    """Fuel mass plus charge at its price, and a charge floor (see module docstring)."""

    name = "energy"
    p1 = ("J1", "fuel_equivalent_g")
    weight_kpis = ("J_m", "J_f", "J_b")
    """As the paper set's: its own terms (fuel mass with charge at its price, the one-sided floor) have no run KPI
    of their own that a corner run spans; kept so that a corner-normalised sweep's numbers stay as they were."""
    step_blocks = (
        EFFORT_WEIGHT,
        CHARGE_LINEAR,
        CHARGE_QUADRATIC,
        CHARGE_SOC,
        REGEN_0,
        REGEN_U,
        REGEN_V,
        KINK_0,
        KINK_U,
        KINK_V,
    )
    extra_decisions = ("floor_slack",)  # max(0, SOC_r - SOC(N)), by its epigraph
    free_blocks = ("u", "pb", "pe")
    decides_engine_power = True
    default_settings = EnergySettings()

    def settings(self, scenario: Scenario) -> EnergySettings:
        """Its own settings in ``scenario`` (under its name: a subclass registered under another name reads its own)."""
        return scenario.controller.set_settings(self.name)

    prices_onoff = True
    """Its horizon cost prices the on/off (:meth:`engine_step_costs`): the engine's states are binaries of its QP."""

    def build(self, parts: ProblemParts, ev_at_k: Any) -> tuple[Any, list]:
        import cvxpy as cp

        c, idx, p, b, n = parts.scenario.controller, parts.index, parts.p, parts.blocks, parts.n
        own = self.settings(parts.scenario)
        slack = parts.z[parts.layout.position("floor_slack")]
        regen_line = p[REGEN_0] + cp.multiply(p[REGEN_U], b["u"]) + cp.multiply(p[REGEN_V], ev_at_k)
        kink_line = p[KINK_0] + cp.multiply(p[KINK_U], b["u"]) + cp.multiply(p[KINK_V], ev_at_k)
        extra = [
            slack >= 0.0,
            slack >= c.soc_ref - b["soc"][n - 1],
            b["pe"] + b["pb"] >= parts.wheel_line,
            b["pe"] + b["pb"] >= regen_line,
            b["pe"] + b["pb"] >= kink_line,
        ]
        track = parts.quadratic([(idx("es"), c.q_position_per_m2, 1.0, 0.0), (idx("ev"), c.q_speed_per_mps2, 1.0, 0.0)])
        effort = parts.quadratic([(idx("u"), c.s_accel, 1.0, 0.0)])
        # fuel mass dt fuel(P_e) as the genset's convex model gives it (the idle fuel is a constant), with the least
        # curvature an active-set QP needs (``model.components.fuel_models.ENGINE_CURVATURE``)
        fuel_term = parts.pt.genset.convex_fuel().mass_term(parts, p[sl.WEIGHT_2], c.dt_s)
        soc_at_k = np.eye(n, k=-1) @ b["soc"]  # the SOC at each step's start (k = 0: measured, a constant)
        charge = (
            p[CHARGE_LINEAR] @ b["pb"] + parts.per_step_square(p[CHARGE_QUADRATIC], "pb") + p[CHARGE_SOC] @ soc_at_k
        )
        floor = parts.quadratic([(idx("floor_slack"), own.soc_floor_weight, 1.0, 0.0)])
        objective = p[sl.WEIGHT_1] * track + p[EFFORT_WEIGHT] * effort + fuel_term + charge + p[sl.WEIGHT_3] * floor
        return objective, extra

    def grams_per_cost(self, weights: Weights, scenario: Scenario) -> float:
        """Grams of fuel per unit of this set's horizon cost: its fuel and charge are grams, weighted by w2."""
        return 1.0 / (weights.alpha2 + scenario.controller.regularisation)

    def engine_step_costs(
        self, values: StepValues, scenario: Scenario, pt: Any, pe_bar: np.ndarray
    ) -> tuple[Any, float]:
        """(per step, the cost of running the engine beyond the QP's fuel term: w2 dt fuel at the plan's engine power
        less the term's value there, the idle fuel for an affine map; the cost of one start: w2 start_fuel_g), in
        this set's cost units, after :meth:`set_terms` at ``pe_bar``."""
        c = scenario.controller
        w2 = values[sl.WEIGHT_2]
        on = pt.genset.convex_fuel().mass_constant(values, w2, c.dt_s, pe_bar)
        return on, w2 * pt.engine.start_fuel_g

    def set_weights(self, values: StepValues, weights: Weights, scenario: Scenario) -> None:
        c = scenario.controller
        eps = c.regularisation
        values[sl.WEIGHT_1] = weights.alpha1 + eps
        values[sl.WEIGHT_2] = weights.alpha2 + eps
        values[sl.WEIGHT_3] = weights.alpha3 + eps
        values[EFFORT_WEIGHT] = max(weights.alpha1, self.settings(scenario).effort_weight_min) + eps

    def line_values(
        self,
        values: StepValues,
        lines: Any,
        wheel: tuple,
        speed: tuple,
        power: np.ndarray,
        pb_min: float,
        margin_kw: float,
    ) -> None:
        """P_e + P_b >= every line of the drivetrain map: its exact convex epigraph in P_w (constant
        efficiencies); for a map, the tangents at the plan on each branch and the line across the map's kink
        nearest the plan (``Powertrain.plan_lines``), each with its change in the motor speed
        (``lines.speed_slopes``)."""
        from pareto_shev.control.horizon import line_kernels  # numba, compiled once (cached on disk)

        n = power.size
        slope_t, icpt_t, slope_r, icpt_r, slope_k, icpt_k = (_per_step(x, n) for x in lines.kinked)
        speed_t, speed_r, speed_k = (_per_step(x, n) for x in lines.speed_slopes(kinked=True))
        wheel0, dp_du, dp_dv = (_per_step(x, n) for x in wheel)
        w0, wu, wv = _per_step(speed[0], n), float(speed[1]), float(speed[2])
        for blocks, s, icpt, g in (
            ((sl.MOTORING_0, sl.MOTORING_U, sl.MOTORING_V), slope_t, icpt_t, speed_t),
            ((REGEN_0, REGEN_U, REGEN_V), slope_r, icpt_r, speed_r),
            ((KINK_0, KINK_U, KINK_V), slope_k, icpt_k, speed_k),
        ):
            coefficients = line_kernels.bound_line(s, icpt, g, wheel0, dp_du, dp_dv, w0, wu, wv)
            values[blocks[0]], values[blocks[1]], values[blocks[2]] = coefficients

    def set_terms(
        self,
        values: StepValues,
        scenario: Scenario,
        pt: Any,
        soc: float,
        pb_bar: np.ndarray,
        curvature: np.ndarray,
        pe_bar: np.ndarray,
    ) -> None:
        """The charge at its price (I_b to second order in P_b at the plan, to first order in the SOC at each step's
        start: ``qs``) and, for a genset that is not affine, dt fuel(P_e) to second order at the plan's engine power;
        w2 folded into both."""
        c, b = scenario.controller, pt.battery
        w2 = values[sl.WEIGHT_2]
        scale = w2 * charge_price_g_per_soc(self.settings(scenario), c.soc_ref, soc) * c.dt_s / b.capacity_c
        i1 = values[sl.CURRENT_PB]  # and ``curvature``: I_b's at the plan's battery power and SOC
        linear = scale * (i1 - 2.0 * curvature * pb_bar)
        quadratic = scale * curvature
        values[CHARGE_SOC] = scale * values[sl.CURRENT_SOC]  # the current's SOC slope (0 for a constant OCV)
        wear_price = self.settings(scenario).wear_price_g_per_ppm
        if wear_price > 0:
            wq, ql = wear_terms(pt, values[sl.PLAN_CURRENT], i1, pb_bar, c.dt_s)
            quadratic = quadratic + w2 * wear_price * 1e6 * wq
            linear = linear + w2 * wear_price * 1e6 * ql
        values[CHARGE_LINEAR] = linear
        values[CHARGE_QUADRATIC] = quadratic
        pt.genset.convex_fuel().set_mass(values, w2, c.dt_s, pe_bar)

    def exact_cost(self, ca: Any, scenario: Scenario, pt: Any, w: tuple, extra: Any, step: dict) -> Any:
        c = scenario.controller
        we, price = extra[0], extra[1]
        fuel = c.dt_s * (step["fuel_gps"] - pt.genset.fuel_gps(0.0))  # idle fuel: a constant
        cost = (
            w[0] * step["track"]
            + we * c.s_accel * step["u"] ** 2
            + w[1] * (fuel + price * c.dt_s * step["current"] / pt.battery.capacity_c)
        )
        wear_price = self.settings(scenario).wear_price_g_per_ppm
        if wear_price > 0:
            capacity_ah = pt.battery.capacity_c / 3600.0
            cost = cost + w[1] * wear_price * 1e6 * pt.battery_life.casadi_step_wear(
                ca, step["current"], c.dt_s, capacity_ah
            )
        return cost

    def exact_terminal(self, ca: Any, scenario: Scenario, w: tuple, soc_end: Any) -> Any:
        c = scenario.controller
        return w[2] * self.settings(scenario).soc_floor_weight * ca.fmax(0.0, c.soc_ref - soc_end) ** 2

    exact_extras = ("effort_weight", "charge_price_g_per_soc")

    def exact_extra(self, scenario: Scenario, weights: Weights, soc: float) -> list[float]:
        """(:attr:`exact_extras`) at this state: the effort weight and the price of charge at the SOC."""
        c, own = scenario.controller, self.settings(scenario)
        return [
            max(weights.alpha1, own.effort_weight_min) + c.regularisation,
            charge_price_g_per_soc(own, c.soc_ref, soc),
        ]

    def check(self, scenario: Scenario) -> None:
        """Fails, naming the field, when there is no price of charge yet."""
        charge_price_g_per_soc(self.settings(scenario), scenario.controller.soc_ref, scenario.controller.soc_ref)

    def calibrate(self, scenario: Scenario, pt: Any, price: Callable[[], float]) -> Scenario:
        """The scenario with the SOC feedback of its price resolved (None: the engine rule's, ``pt.engine``: 1 for
        an engine that is always on, 0 for one that may stop) and its price of charge, from ``price()`` when the
        settings leave it at 0."""
        own = self.settings(scenario)
        if own.price_feedback_per_soc is None:
            own = replace(own, price_feedback_per_soc=pt.engine.charge_price_feedback_per_soc)
        if own.energy_price_g_per_soc <= 0:
            value = price()
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"controller.energy.energy_price_g_per_soc: the calibrated price is not positive ({value!r})"
                )
            own = replace(own, energy_price_g_per_soc=value)
        return scenario.replace(controller=scenario.controller.with_set_settings(self.name, own))


class ObjectiveSet(Protocol):
    """What an objective set declares and contributes (the two shipped sets above are the reference)."""

    name: str
    p1: tuple[str, str]
    """Its Pareto pair: the two results-table columns its front is found in."""
    weight_kpis: tuple[str, str, str]
    """The run KPI each weight scales (corner normalisation)."""
    step_blocks: tuple[StepBlock, ...]
    """Its own blocks of the horizon problem's step values (``model.components.step_blocks``), in order."""
    extra_decisions: tuple[str, ...]
    """Its own scalar decisions after the horizon blocks, by name (``control.horizon.layout``)."""
    free_blocks: tuple[str, ...]
    """The horizon blocks the equality rows leave free (the dense backend condenses onto them)."""
    decides_engine_power: bool
    """Whether the engine power is a decision of the exact problem (else the balance gives it)."""
    default_settings: Any
    """Its own settings (a frozen dataclass instance: ``[controller.NAME]``), or None for a set without any."""

    prices_onoff: bool
    """Whether :meth:`engine_step_costs` gives on/off terms (the controller may then decide the on/off exactly)."""

    def build(self, parts: ProblemParts, ev_at_k: Any) -> tuple[Any, list]: ...
    def set_weights(self, values: StepValues, weights: Weights, scenario: Scenario) -> None: ...
    def line_values(
        self,
        values: StepValues,
        lines: Any,
        wheel: tuple,
        speed: tuple,
        power: np.ndarray,
        pb_min: float,
        margin_kw: float,
    ) -> None:
        """The drivetrain's lines as affine in (u, ev) at each step: ``wheel`` = (P_w0, dP_w/du, dP_w/dev) [W, W per
        unit] and ``speed`` = (w0, dw/du, dw/dev) the motor speed's change from the plan [rad/s, per unit]."""
        ...

    def set_terms(
        self,
        values: StepValues,
        scenario: Scenario,
        pt: Any,
        soc: float,
        pb_bar: np.ndarray,
        curvature: np.ndarray,
        pe_bar: np.ndarray,
    ) -> None: ...
    def exact_cost(self, ca: Any, scenario: Scenario, pt: Any, w: tuple, extra: Any, step: dict) -> Any:
        """Step k's cost on the exact problem; ``step`` holds casadi expressions of the step: "u", "pe", "current",
        "soc" (after the step), "track" and "fuel_gps" (the genset's fuel rate at "pe", its tables as the problem
        reads them)."""
        ...

    def exact_terminal(self, ca: Any, scenario: Scenario, w: tuple, soc_end: Any) -> Any: ...

    exact_extras: tuple[str, ...]
    """The names of the values :meth:`exact_extra` gives, in order (parameters of the exact problem)."""

    def exact_extra(self, scenario: Scenario, weights: Weights, soc: float) -> list[float]: ...
    def grams_per_cost(self, weights: Weights, scenario: Scenario) -> float: ...
    def engine_step_costs(self, values: StepValues, scenario: Scenario, pt: Any, pe_bar: np.ndarray) -> tuple[Any, Any]:
        """(per-step cost of running the engine, cost of a start: one, or per step) that its horizon cost leaves to
        the on/off choice, or (None, NaN) when its cost has no on/off terms (``studies.engine_enumeration``)."""
        ...

    def check(self, scenario: Scenario) -> None: ...
    def calibrate(self, scenario: Scenario, pt: Any, price: Callable[[], float]) -> Scenario:
        """The scenario with what the set must know before a run resolved (``pt``: the run's powertrain; ``price``:
        the cycle's price of charge, computed only when called)."""
        ...


OBJECTIVE_SETS: dict[str, ObjectiveSet] = {"paper": PaperObjectives(), "energy": EnergyObjectives()}
assert tuple(OBJECTIVE_SETS) == tuple(SET_NAMES), "config.parameters.OBJECTIVE_SETS names the sets defined here"
assert SET_SETTINGS == {n: o.default_settings for n, o in OBJECTIVE_SETS.items() if o.default_settings is not None}


def protocol_members(protocol: type) -> tuple[str, ...]:
    """The members a Protocol declares (its annotated attributes and its methods, its own, not ``Protocol``'s), in
    declaration order: what registering an implementation checks, read from the Protocol itself."""
    methods = [n for n, v in vars(protocol).items() if callable(v) and not n.startswith("_")]
    return tuple(dict.fromkeys([*vars(protocol).get("__annotations__", {}), *methods]))


def register_objective_set(objectives: ObjectiveSet) -> ObjectiveSet:
    """Make ``objectives`` available as ``controller.objectives = objectives.name`` (in this process; a parallel
    sweep's worker processes import the module that registers it).

    Raises
    ------
    ConfigError
        When the name is taken, or the object lacks a member of :class:`ObjectiveSet` (every member the Protocol
        declares, :func:`protocol_members`).
    """
    name = getattr(objectives, "name", None)
    if not isinstance(name, str) or not name or name in OBJECTIVE_SETS:
        raise ConfigError(f"objective set: name must be a new non-empty text, got {name!r}")
    declared = protocol_members(ObjectiveSet)
    missing = [a for a in declared if not hasattr(objectives, a)]
    if missing:
        raise ConfigError(f"objective set {name}: missing {', '.join(missing)}")
    if objectives.default_settings is not None:
        register_set_settings(name, objectives.default_settings)
    OBJECTIVE_SETS[name] = objectives
    SET_NAMES.append(name)
    return objectives


def objective_set(name: str) -> ObjectiveSet:
    """The objective set called ``name`` (validated by ``ControllerSettings``)."""
    return OBJECTIVE_SETS[name]
