"""The engine's on/off as binaries of the horizon QP (``control.engine.engine_miqp``), against brute force: every on/off
sequence the minimum times allow, each solved as a QP and costed on the controller's own problem
(``control.engine.engine_patterns.PatternCoster``, written for the enumeration study, not for the MIQP)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.engine.engine_miqp import EngineTerms, MiqpEnginePlanner
from pareto_shev.control.engine.engine_patterns import PatternCoster, allowed_patterns
from pareto_shev.control.mompc import MompcController
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.energy_value import priced_case
from pareto_shev.simulation.evaluation import run
from tests.helpers import with_controller, with_energy_settings


def _case(
    tmp_path,
    horizon: int,
    duration_s: float,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
    weights=(0.5, 0.5, 0.0),
    objectives: str = "energy",
    soc_initial: float = 0.6,
):
    from pareto_shev.model.files.powertrain_file import shipped_path

    text = shipped_path("ddp_shev_start_stop").read_text()
    text = text.replace("min_on_s = 0.0", f"min_on_s = {min_on_s}")
    text = text.replace("min_off_s = 0.0", f"min_off_s = {min_off_s}")
    for f in shipped_path("ddp_shev").parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "car.toml").write_text(text)
    sc = with_controller(
        default_scenario().replace(
            powertrain=str(tmp_path / "car.toml"),
            soc_initial=soc_initial,
            duration_s=duration_s,
            weights=Weights(*weights),
        ),
        objectives=objectives,
        soc_ref=0.6,
        horizon_steps=horizon,
    )
    return priced_case(sc)


@pytest.mark.parametrize(
    ("min_on_s", "min_off_s", "weights", "objectives"),
    [
        (0.0, 0.0, (0.5, 0.5, 0.0), "energy"),
        (0.0, 0.0, (0.2, 0.8, 0.0), "energy"),
        (3.0, 2.0, (0.5, 0.5, 0.0), "energy"),
        (0.0, 0.0, (0.2, 0.05, 0.75), "paper"),
        (2.0, 3.0, (0.2, 0.05, 0.75), "paper"),
    ],
)
def test_the_applied_sequence_is_the_enumerated_optimum_of_the_controllers_own_problem(
    tmp_path, min_on_s, min_off_s, weights, objectives
):
    # the paper set below its SOC reference and weighting J_b, so that the engine runs and stops within the segment
    case = _case(
        tmp_path,
        horizon=6,
        duration_s=130.0,
        min_on_s=min_on_s,
        min_off_s=min_off_s,
        weights=weights,
        objectives=objectives,
        soc_initial=0.6 if objectives == "energy" else 0.55,
    )
    ctrl = MompcController(case)
    seen, on_states = [], 0

    def grab(t, obs, decision, rec):
        nonlocal on_states
        if t % 4 or decision.fallback:
            return
        assert isinstance(ctrl.planner, MiqpEnginePlanner)
        coster = PatternCoster(ctrl, obs)
        rule = case.powertrain.engine
        patterns = allowed_patterns(rule, 1.0, 6, obs.engine_on, obs.engine_steps)
        costs = {p: coster.solve(p)[0] for p in patterns}
        best = min(costs.values())
        applied = tuple(int(e > 0.5) for e in decision.plan_engine_on)
        assert applied in costs, (t, applied)  # the minimum times hold
        assert costs[applied] - best <= 1e-6 * max(1.0, abs(best)), (t, applied, costs[applied], best)
        cost, z = coster.solve(applied)
        assert z[ctrl.slices["u"]][0] == pytest.approx(decision.accel_mps2, abs=1e-6)
        on_states += int(any(applied))
        seen.append(t)

    result = run(case, controller=ctrl, on_step=grab, energy_kpi=False)
    assert result.summary["status"] == "ok"
    assert len(seen) >= 30 and on_states >= 3  # states with the engine running somewhere in the horizon, too
    assert ctrl.planner.fallbacks == 0


def test_the_terms_cost_a_sequence_as_its_running_steps_starts_and_end():
    terms = EngineTerms(np.array([0.1, 0.2, 0.3, 0.4]), 1.5, -0.25, False, 1, 0, 0, 60.0)
    assert terms.cost(np.array([1, 1, 0, 1])) == pytest.approx(0.1 + 0.2 + 0.4 + 2 * 1.5 - 0.25)
    assert dataclasses.replace(terms, was_on=True).cost(np.array([1, 1, 0, 0])) == pytest.approx(0.3)
    assert terms.cost(np.zeros(4)) == 0.0


def test_the_minimum_time_rows_allow_exactly_the_sequences_the_engine_rule_allows(tmp_path):
    """The MIQP's rows on the binaries against the plant's own rule: each sequence fixed by the bounds is feasible
    in the rows exactly when ``allowed_patterns`` has it."""
    from pareto_shev.control.engine.engine_miqp import MiqpEngineSolver

    solver = MiqpEngineSolver(dense=None, horizon=5)  # the rows need no QP
    for m_on, m_off, was_on, steps in itertools.product((0, 2, 3), (0, 2), (False, True), (1, 2, 3)):
        terms = EngineTerms(np.zeros(5), 1.0, 0.0, was_on, steps, m_on, m_off, 60.0)
        rows, lo, hi = solver._binary_rows(terms)
        e_lo, e_hi = solver._fixed(terms)
        from pareto_shev.model.components.engine_rules import StartStop

        rule = StartStop(start_fuel_g=1.0, min_on_s=float(m_on), min_off_s=float(m_off))
        allowed = set(allowed_patterns(rule, 1.0, 5, was_on, steps))
        prev = 1.0 if was_on else 0.0
        for pattern in itertools.product((0, 1), repeat=5):
            e = np.array(pattern, dtype=float)
            s = np.maximum(e - np.concatenate(([prev], e[:-1])), 0.0)
            y = np.concatenate([e, s])
            feasible = all(low - 1e-12 <= r @ y <= high + 1e-12 for r, low, high in zip(rows, lo, hi))
            feasible = feasible and bool(np.all(e >= e_lo) and np.all(e <= e_hi))
            assert feasible == (pattern in allowed), (m_on, m_off, was_on, steps, pattern)


def test_engine_onoff_is_checked_and_dp_plan_follows_the_dps_sequence():
    sc = default_scenario().replace(powertrain="ddp_shev_start_stop", duration_s=40.0)
    with pytest.raises(ConfigError, match="controller.engine_onoff: must be one of auto, miqp, dp-plan, got 'exact'"):
        with_controller(sc, engine_onoff="exact")
    planned = with_controller(sc, engine_onoff="dp-plan")
    ctrl = MompcController(planned)
    patterns = []
    run(
        planned,
        controller=ctrl,
        energy_kpi=False,
        on_step=lambda t, obs, d, rec: patterns.append(tuple(d.plan_engine_on)),
    )
    assert not isinstance(ctrl.planner, MiqpEnginePlanner) and hasattr(ctrl.planner, "policy")
    assert patterns and all(len(p) == sc.controller.horizon_steps for p in patterns)


def test_the_terminal_engine_value_lies_between_minus_a_start_and_zero(tmp_path):
    """V(s, on) - V(s, off) of the start-stop DP is in [-start fuel, 0] (on, a later start may be saved;
    never worse than off, which may stay off), and it is not zero everywhere (else the term would carry nothing)."""
    case = _case(tmp_path, horizon=3, duration_s=200.0)
    ctrl = MompcController(case)
    run(case, controller=ctrl, energy_kpi=False)
    planned = ctrl.planner.planned
    b = case.powertrain.battery
    values = np.array(
        [[planned.terminal_value(t, soc) for soc in np.linspace(b.soc_min, b.soc_max, 41)] for t in range(0, 200, 7)]
    )
    assert np.all(values <= 1e-9) and np.all(values >= -1.3 - 1e-9) and np.any(values < -1e-6)


def test_a_failed_miqp_falls_back_to_the_dps_sequence_and_the_step_says_so(tmp_path, monkeypatch):
    from pareto_shev.control.engine import engine_miqp
    from pareto_shev.control.solvers.solvers import SolveResult

    def failed(self, values, terms, incumbent=None):
        return SolveResult(False, "daqp_miqp_exitflag_-7", None)

    monkeypatch.setattr(engine_miqp.MiqpEngineSolver, "solve", failed)
    case = _case(tmp_path, horizon=4, duration_s=30.0)
    ctrl = MompcController(case)
    result = run(case, controller=ctrl, energy_kpi=False)
    statuses = result.trajectory["solver_status"].iloc[:-1]
    assert result.summary["status"] == "ok" and result.summary["fallbacks"] == 0
    assert (statuses == "optimal, on/off by the DP plan (daqp_miqp_exitflag_-7)").all()
    assert ctrl.planner.fallbacks >= 30


def test_with_a_least_power_while_on_the_plan_keeps_it(tmp_path):
    """``power_min_kw``: P_e,k >= P_min e_k in the MIQP, so every planned running step gives at least that."""
    from pareto_shev.model.files.powertrain_file import shipped_path

    text = shipped_path("ddp_shev_start_stop").read_text()
    assert "power_min_kw = 0.0" in text
    for f in shipped_path("ddp_shev").parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "car.toml").write_text(text.replace("power_min_kw = 0.0", "power_min_kw = 25.0"))
    sc = with_controller(
        default_scenario().replace(
            powertrain=str(tmp_path / "car.toml"), soc_initial=0.45, duration_s=60.0, weights=Weights(0.5, 0.5, 0.0)
        ),
        objectives="energy",
        soc_ref=0.6,
        horizon_steps=5,
    )
    sc = with_energy_settings(sc, price_feedback_per_soc=1.0)  # charge dearer below SOC_r: it runs from 0.45
    ctrl = MompcController(priced_case(sc))
    running = []

    def grab(t, obs, decision, rec):
        if decision.engine_on and not decision.fallback:
            running.append(decision.engine_power_kw)

    run(ctrl.case, controller=ctrl, on_step=grab, energy_kpi=False)
    assert len(running) >= 10 and min(running) >= 25.0 - 1e-6


def test_a_known_sequence_bounds_the_search_without_changing_its_answer(tmp_path, monkeypatch):
    # every sequence the engine may take, handed to the solver as its incumbent, at states of a closed loop: the
    # answer costs what the unbounded search's does (to the margin), also where the incumbent is the optimum itself
    from pareto_shev.control.engine import engine_miqp

    case = _case(tmp_path, horizon=5, duration_s=90.0)
    ctrl = MompcController(case)
    recorded = []
    original = engine_miqp.MiqpEngineSolver.solve

    def record(self, values, terms, incumbent=None):
        if len(recorded) < 40:
            recorded.append((values.copy(), terms))
        return original(self, values, terms, incumbent)

    monkeypatch.setattr(engine_miqp.MiqpEngineSolver, "solve", record)
    run(case, controller=ctrl, energy_kpi=False)
    monkeypatch.setattr(engine_miqp.MiqpEngineSolver, "solve", original)
    solver = ctrl.planner.miqp
    rule = case.powertrain.engine
    bounded_answers = 0
    for values, terms in recorded[::4]:
        assert solver.solve(values, terms).ok
        best = solver.last_pattern.copy()
        data = solver._assemble(values, terms)[0]
        best_cost = solver._incumbent_bound(data, best)[0]
        for pattern in allowed_patterns(rule, 1.0, 5, terms.was_on, terms.steps_in_state):
            known = np.array(pattern, dtype=float)
            result = solver.solve(values, terms, known)
            assert result.ok
            found = solver.last_pattern.copy()
            assert solver._incumbent_bound(data, found)[0] <= best_cost + 1e-9 * max(1.0, abs(best_cost))
            if np.array_equal(known, best):
                assert np.array_equal(found, best)
        # a bound the leaves cannot reach (the margin below the incumbent's cost): nothing beats it, it is returned
        monkeypatch.setattr(engine_miqp, "INCUMBENT_MARGIN", -1e-6)
        assert solver.solve(values, terms, best).ok and solver.last_was_incumbent
        assert np.array_equal(solver.last_pattern, best)
        monkeypatch.setattr(engine_miqp, "INCUMBENT_MARGIN", 1e-9)
        bounded_answers += 1
    assert bounded_answers >= 5


@pytest.mark.slow  # a whole cycle (or every on/off sequence at IPOPT's states): make test-all
def test_on_whole_udds_the_planner_starts_once_and_the_controller_drives_at_the_dp():
    """ddp_shev_start_stop, whole UDDS, energy (0.5, 0.5, 0): the planner's DP (its priced end) runs the engine once
    along the reference (a window end started it again at t = 1335 for the window's charge), and the closed loop
    (MIQP, no SOC feedback of the price) starts once too and comes within 0.1 % of the start-stop DP on its own trace
    (measured -0.004 %; with the feedback 0.93 % and two starts)."""
    from pareto_shev.control.engine.engine_planner import DpEnginePlanner
    from pareto_shev.model.cycles import load_cycle

    sc = with_controller(
        default_scenario().replace(powertrain="ddp_shev_start_stop", soc_initial=0.6, weights=Weights(0.5, 0.5, 0.0)),
        objectives="energy",
        soc_ref=0.6,
    )
    case = priced_case(sc)
    plan = DpEnginePlanner(case, load_cycle("udds")).nominal
    assert int(np.sum(plan[1:] & ~plan[:-1]) + plan[0]) == 1
    result = run(case)
    s = result.summary
    assert s["engine_starts"] == 1 and s["status"] == "ok"
    assert abs(s["dp_gap_pct"]) < 0.1, s["dp_gap_pct"]
