"""The IPOPT check of the convexified controller: the applied move's cost gap against the ORIGINAL
nonconvex horizon problem (``control.exact.exact_problem``) at states along a closed loop, and the time per
solve against warm-started IPOPT. Needs the ``[nlp]`` extra (casadi).

The exact problem is solved one pattern of map cells at a time with a search across the cells' edges
(``control.exact.exact_cells``): a tabulated map's optimum on a grid line is found and converged, not stalled at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.exact.exact_problem import ExactHorizonNlp
from pareto_shev.control.interface import Observation
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.energy_value import with_energy_price
from pareto_shev.simulation.evaluation import run


@dataclass(frozen=True)
class GapRecord:
    """The convex controller's applied move against the exact problem at one state.

    ``absolute_gap`` is in the cost's own units; ``gap_g`` is it divided by the fuel weight (alpha2 plus the
    regularisation), i.e. in grams of fuel for the energy objective set, whose cost is fuel mass plus the
    charge at its price, and NaN for the paper set (whose J_f is squared grams). A relative gap means little
    when the optimal cost is near zero (the energy set's cost crosses zero while regenerating).
    """

    t: int
    speed_mps: float
    cost_optimal: float
    cost_applied: float
    relative_gap: float
    absolute_gap: float
    gap_g: float
    accel_applied: float
    accel_optimal: float
    battery_applied_kw: float
    battery_optimal_kw: float
    nlp_time_s: float
    converged: bool = True
    """IPOPT converged (to its tolerance) on the free problem: only then is ``relative_gap`` a gap (else NaN)."""
    status: str = ""
    """IPOPT's return status on the free problem (its best start)."""
    pinned_status: str = ""
    """IPOPT's return status on the problem with the applied first move pinned."""
    engine_pattern: str = ""
    """The engine pattern the controller's plan was solved at, one 0/1 per step (the exact problem is solved at
    the same pattern), on a powertrain whose engine may switch off; else ""."""
    optimum_source: str = "ipopt"
    """Where ``cost_optimal`` comes from: "ipopt" (the free problem), "pinned ipopt" (the pinned problem found a
    lower cost than the free one, which then stopped short), or "controller plan" (the controller's own plan,
    exact-feasible, is the lowest cost found: IPOPT did not beat it)."""
    patterns: int = 0
    """Patterns of map cells solved for the free and the pinned problem (the search across cells,
    ``control.exact.exact_cells``)."""


def applied_move_gap(
    scenario: Scenario,
    obs: Observation,
    weights: Weights,
    applied: tuple[float, float],
    plan: tuple[np.ndarray, np.ndarray],
    t: int = 0,
    engine_on: np.ndarray | None = None,
) -> GapRecord:
    """Relative cost gap of ``applied`` = (u(0), P_b(0)) at ``obs`` (IPOPT from several starts), both at the
    engine pattern ``engine_on`` where the engine may switch off (the controller's on/off is not checked here:
    its continuous moves at its own pattern are)."""
    nlp = ExactHorizonNlp(scenario, obs, weights, engine_on)
    n = nlp.n
    ref_accel = np.diff(obs.ref_speed_mps) / scenario.controller.dt_s
    starts = [plan, (ref_accel, np.zeros(n)), (np.zeros(n), np.zeros(n)), (ref_accel, np.full(n, 5.0))]
    free = nlp.solve(starts)
    if np.all(np.isfinite(free.accel)):  # the free optimum's tail is the natural start of the pinned problem
        starts = [*starts, (free.accel, free.battery_kw)]
    fixed_starts = [(np.concatenate([[applied[0]], a[1:]]), np.concatenate([[applied[1]], b[1:]])) for a, b in starts]
    fixed = nlp.solve(fixed_starts, fix_first=applied)
    pinned_costs = [fixed.cost]
    pinned = abs(plan[0][0] - applied[0]) < 1e-12 and abs(plan[1][0] - applied[1]) < 1e-12
    if pinned and nlp.max_violation(*plan) < 1e-6:
        pinned_costs.append(nlp.cost(*plan))  # the applied plan is itself a point of the pinned problem
    fixed_cost = min((x for x in pinned_costs if math.isfinite(x)), default=math.nan)
    j_star = min((x for x in (free.cost, fixed_cost) if math.isfinite(x)), default=math.nan)
    source = "ipopt"
    if not free.cost <= fixed_cost:  # the free problem's optimum cannot be above a point of the pinned one
        source = "controller plan" if len(pinned_costs) > 1 and pinned_costs[-1] == fixed_cost else "pinned ipopt"
    # a gap is only a gap against an optimum IPOPT reached: a stalled free solve is reported as such (NaN)
    gap = (fixed_cost - j_star) / abs(j_star) if free.success else math.nan
    c = scenario.controller
    return GapRecord(
        t=t,
        speed_mps=obs.speed_mps,
        cost_optimal=j_star,
        cost_applied=fixed_cost,
        relative_gap=gap,
        absolute_gap=(fixed_cost - j_star) if free.success else math.nan,
        gap_g=(
            (fixed_cost - j_star) * objective_set(c.objectives).grams_per_cost(weights, scenario)
            if free.success
            else math.nan
        ),
        accel_applied=applied[0],
        accel_optimal=float(free.accel[0]),
        battery_applied_kw=applied[1],
        battery_optimal_kw=float(free.battery_kw[0]),
        nlp_time_s=free.solve_time_s,
        converged=free.success,
        status=free.status,
        pinned_status=fixed.status,
        engine_pattern="" if engine_on is None else "".join(str(int(e)) for e in engine_on),
        optimum_source=source,
        patterns=free.patterns + fixed.patterns,
    )


def gap_study(scenario: Scenario, times: list[int]) -> list[GapRecord]:
    """Run the closed loop of ``scenario`` as a user runs it (its whole cycle, or its ``duration_s``) and measure
    the applied-move gap at the states of steps ``times`` of that run (steps past its end are left out)."""
    scenario = with_energy_price(scenario)
    wanted = set(times)
    captured: list[tuple[int, Observation, object, object]] = []

    def grab(t, obs, decision, rec):
        if t in wanted:
            captured.append((t, obs, decision, rec))

    run(scenario, on_step=grab, energy_kpi=False)
    out = []
    for t, obs, decision, rec in captured:
        applied = (rec.accel_mps2, rec.battery_power_kw)
        plan = (decision.plan_accel.copy(), decision.plan_battery_kw.copy())
        out.append(
            applied_move_gap(scenario, obs, scenario.weights, applied, plan, t=t, engine_on=decision.plan_engine_on)
        )
    return out


NEAR_ZERO_COST = 1e-6
"""An optimal horizon cost below this (a vehicle at rest, nothing to pay) makes a relative gap meaningless."""


def gap_summary(gaps: list[GapRecord]) -> str:
    """One line on a :func:`gap_study`: the largest gap over the states where IPOPT converged, and how many it did
    not (no gap is claimed there); a ratio to an optimal cost near zero is given with its absolute gap."""
    converged = [g for g in gaps if g.converged]
    stalled = len(gaps) - len(converged)
    if not converged:
        return f"IPOPT converged at none of {len(gaps)} states: no gap is claimed"
    at = max(converged, key=lambda g: g.relative_gap)
    worst = at.relative_gap
    grams = [g.gap_g for g in converged if not np.isnan(g.gap_g)]
    in_g = f" (max {max(grams):.2e} g of fuel)" if grams else ""
    others = sum(g.optimum_source != "ipopt" for g in converged)
    text = (
        f"max relative cost gap {worst:.2e}{in_g} at the {len(converged)} of {len(gaps)} states where IPOPT converged"
    )
    if abs(at.cost_optimal) < NEAR_ZERO_COST:  # a ratio to a cost near zero says nothing: say where it is
        text += (
            f" (the largest at t = {at.t} s, where the optimal cost is {at.cost_optimal:.1e}: its absolute gap "
            f"is {at.absolute_gap:.1e})"
        )
    if stalled:
        text += f"; stalled at {stalled} (no gap claimed there)"
    if others:
        text += f"; at {others} the optimum is not IPOPT's free solve (said per state)"
    return text


MOVE_TOLERANCE = 1e-3
"""How close the applied first move should be to the exact optimum's, in m/s^2 and in kW."""


@dataclass(frozen=True)
class MoveSummary:
    """The applied first moves against the exact optimum's, over the states where IPOPT converged."""

    states: int
    max_accel_mps2: float
    max_battery_kw: float
    beyond: tuple[int, ...]
    """The steps where either differs by more than :data:`MOVE_TOLERANCE`."""


def move_summary(gaps: list[GapRecord]) -> MoveSummary:
    """The largest differences of the applied u(0) and P_b(0) from the exact optimum's, and where they exceed
    :data:`MOVE_TOLERANCE` (converged states only)."""
    converged = [g for g in gaps if g.converged]
    du = [abs(g.accel_applied - g.accel_optimal) for g in converged]
    dp = [abs(g.battery_applied_kw - g.battery_optimal_kw) for g in converged]
    beyond = tuple(g.t for g, a, b in zip(converged, du, dp) if a > MOVE_TOLERANCE or b > MOVE_TOLERANCE)
    return MoveSummary(len(converged), max(du, default=math.nan), max(dp, default=math.nan), beyond)


def check_times(cycle_speed: np.ndarray, count: int, until: int | None = None, seed: int | None = None) -> list[int]:
    """``count`` evenly spaced steps plus every launch from standstill (the hardest linearisations); with ``seed``,
    ``count`` distinct steps drawn uniformly at random instead (numpy's default generator), nothing added."""
    total = len(cycle_speed) - 1
    if until is not None and (isinstance(until, bool) or not isinstance(until, (int, np.integer)) or not 1 <= until):
        raise ConfigError(f"until: must be a whole number of seconds >= 1, got {until!r}")
    steps = total if until is None else min(until, total)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 1 <= count <= steps:
        raise ConfigError(f"count: must be a whole number of states from 1 to the {steps} steps checked, got {count!r}")
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed: must be a non-negative integer, got {seed!r}")
        return sorted(int(t) for t in np.random.default_rng(seed).choice(steps, size=count, replace=False))
    launches = [t for t in range(1, steps) if cycle_speed[t] == 0 and cycle_speed[t + 1] > 0]
    even = list(np.linspace(min(5, steps - 1), steps - 1, count).astype(int))
    return sorted(set(even + launches + [t + 1 for t in launches if t + 1 < steps]))


def warm_ipopt_times(scenario: Scenario, times: list[int]) -> list[tuple[int, float, float, float]]:
    """(t, our step time, warm-started IPOPT time, relative cost gap of our plan) at ``times`` of the whole run.

    IPOPT solves the exact problem once from our own plan (a warm start as good as the previous
    solution shifted); our time is the controller's whole step (all its SQP solves).
    """
    scenario = with_energy_price(scenario)
    wanted, captured = set(times), []

    def grab(t, obs, decision, rec):
        if t in wanted:
            captured.append((t, obs, decision))

    run(scenario, on_step=grab, energy_kpi=False)
    out = []
    for t, obs, decision in captured:
        nlp = ExactHorizonNlp(scenario, obs, scenario.weights, cells=False)  # IPOPT as a controller would use it
        plan = (decision.plan_accel.copy(), decision.plan_battery_kw.copy())
        sol = nlp.solve([plan])
        ours = nlp.cost(*plan) if nlp.max_violation(*plan) < 1e-6 else float("nan")
        gap = (ours - sol.cost) / abs(sol.cost) if np.isfinite(ours) else float("nan")
        out.append((t, decision.solve_time_s, sol.solve_time_s, gap))
    return out
