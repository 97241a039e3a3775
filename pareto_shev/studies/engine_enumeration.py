"""Is the engine's on/off over the horizon the best the controller's own problem allows? Every on/off sequence of
the horizon that the minimum times allow is solved and costed exactly, at states along a closed loop.

The controller's own problem and how a sequence is costed: ``control.engine.engine_patterns``; a sequence whose QP is
infeasible is counted apart.

The controller does not enumerate: the energy set solves its on/off as binaries of the same problem (a mixed-integer
QP, ``control.engine.engine_miqp``), so this study is the brute-force check of that solver on whole runs; with
``controller.engine_onoff = "dp-plan"`` (the start-stop DP on the reference plans the sequence) it measures what the
plan costs in the controller's own terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.engine.engine_patterns import PatternCoster, allowed_patterns, engine_costs
from pareto_shev.control.interface import Observation
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.backends import make_solver
from pareto_shev.model.components.engine_rules import EngineRule
from pareto_shev.model.scenario_powertrain import Case
from pareto_shev.simulation.energy_value import priced_case
from pareto_shev.simulation.evaluation import run

PATTERN_TOLERANCE = 1e-6
"""The applied sequence is the enumerated optimum when its cost is within this times max(1, |J*|)."""


@dataclass(frozen=True)
class PatternCheck:
    """The controller's on/off sequence against every sequence of its horizon at one state (module docstring).

    Costs are in the objective set's units; ``gap_g`` is the gap in grams of fuel (the energy set's cost is grams
    weighted by w2).
    """

    t: int
    applied_pattern: str
    best_pattern: str
    cost_applied: float
    cost_best: float
    gap: float
    """(cost_applied - cost_best) / max(1, |cost_best|)."""
    gap_g: float
    patterns: int
    """Sequences the minimum times allow from the measured engine state."""
    infeasible: int
    """Of those, sequences whose horizon QP has no solution."""
    applied_reproduced: bool
    """The applied sequence's QP, solved again here, gives the controller's own first move (to 1e-6)."""
    cost_best_same_start: float
    """The least cost among the sequences whose e_0 is the applied one (a receding horizon applies e_0 only)."""

    @property
    def optimal(self) -> bool:
        """The applied sequence is the enumerated optimum (within :data:`PATTERN_TOLERANCE` max(1, |J*|))."""
        return bool(self.gap <= PATTERN_TOLERANCE)

    @property
    def first_state_optimal(self) -> bool:
        """The applied e_0 is the enumerated optimum's: the best sequence starting as applied is within tolerance."""
        return bool((self.cost_best_same_start - self.cost_best) / max(1.0, abs(self.cost_best)) <= PATTERN_TOLERANCE)


def check_patterns(
    ctrl: MompcController,
    obs: Observation,
    t: int,
    applied: tuple[int, ...],
    applied_move: float,
    solver: object | None = None,
) -> PatternCheck:
    """Every allowed sequence at the controller's last problem (taken right after its step at ``obs``), each solved
    cold by ``solver`` (default: a new dense solver)."""
    coster = PatternCoster(ctrl, obs, solver)
    rule, dt = ctrl.pt.engine, ctrl.scenario.controller.dt_s
    patterns = allowed_patterns(rule, dt, ctrl.n, obs.engine_on, obs.engine_steps)
    solved = {p: coster.solve(p) for p in patterns}
    costs = {p: cost for p, (cost, _) in solved.items()}
    cost_applied, z = solved[applied] if applied in solved else coster.solve(applied)
    reproduced = z is not None and abs(float(z[ctrl.slices["u"]][0]) - applied_move) <= 1e-6
    best = min(costs, key=costs.__getitem__)
    j_star = costs[best]
    same_start = min((c for p, c in costs.items() if p[0] == applied[0]), default=math.inf)
    gap = (cost_applied - j_star) / max(1.0, abs(j_star))
    grams = ctrl.objectives.grams_per_cost(ctrl.weights, ctrl.scenario)
    return PatternCheck(
        t=t,
        applied_pattern="".join(map(str, applied)),
        best_pattern="".join(map(str, best)),
        cost_applied=cost_applied,
        cost_best=j_star,
        gap=gap,
        gap_g=(cost_applied - j_star) * grams,
        patterns=len(patterns),
        infeasible=sum(math.isinf(c) for c in costs.values()),
        applied_reproduced=reproduced,
        cost_best_same_start=same_start,
    )


def pattern_study(scenario: Scenario, times: list[int]) -> list[PatternCheck]:
    """Run the closed loop of ``scenario`` as a user runs it and enumerate the on/off sequences at steps ``times``
    (on a powertrain whose engine may switch off; for one that cannot, there is one sequence and nothing to check).

    Raises
    ------
    ConfigError
        When the objective set's horizon cost has no on/off terms (a registered set without them).
    """
    case = priced_case(scenario)
    return case.powertrain.engine.choose(_PatternStudy(case, times))


@dataclass(frozen=True)
class _PatternStudy:
    """The enumeration for each way the engine may behave (``engine_rules.RuleCases``)."""

    case: Case
    times: list[int]

    def always_on(self) -> list[PatternCheck]:
        return []  # one sequence: nothing to enumerate

    def may_stop(self, rule: EngineRule) -> list[PatternCheck]:
        return _enumerate_along_run(self.case, self.times)


def _enumerate_along_run(case: Case, times: list[int]) -> list[PatternCheck]:
    """The closed loop of ``case``, enumerating the on/off sequences at steps ``times``."""
    ctrl = MompcController(case)
    engine_costs(ctrl, ctrl.last_problem()[0], np.zeros(ctrl.n))  # said before the run, not at its first state
    wanted, out = set(times), []
    solver = make_solver(case, lambda: ctrl.hp, "dense")

    def grab(t, obs, decision, rec):
        if t in wanted and decision.plan_engine_on is not None and not decision.fallback:
            applied = tuple(int(e > 0.5) for e in decision.plan_engine_on)
            out.append(check_patterns(ctrl, obs, t, applied, decision.accel_mps2, solver))

    run(case, controller=ctrl, on_step=grab, energy_kpi=False)
    return out


def pattern_summary(checks: list[PatternCheck]) -> str:
    """One line: at how many states the applied sequence (and its e_0) is the enumerated optimum, and the gaps."""
    if not checks:
        return "on/off enumeration: no state checked"
    optimal = sum(c.optimal for c in checks)
    first = sum(c.first_state_optimal for c in checks)
    worst = max(checks, key=lambda c: c.gap)
    grams = [c.gap_g for c in checks if math.isfinite(c.gap_g)]
    in_g = f" ({max(grams):.3g} g; {sum(grams):.3g} g over the states)" if grams else ""
    text = (
        f"on/off enumeration: the applied sequence is the enumerated optimum of the controller's own problem at "
        f"{optimal} of {len(checks)} states, its first engine state at {first}; largest gap {worst.gap:.2e}"
        f"{in_g} at t = {worst.t} s"
    )
    unreproduced = sum(not c.applied_reproduced for c in checks)
    if unreproduced:
        text += f"; at {unreproduced} the applied sequence's QP solved again did not give the applied move"
    return text
