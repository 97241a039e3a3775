"""The on/off enumeration of the controller's own horizon problem (``studies.engine_enumeration``).

Checked independently: the sequences the minimum times allow against a run-length rule written here; each
sequence's QP solved by DAQP (the study's path) against cvxpy with Clarabel; the fuel the enumeration adds per
running step against the genset's own fuel curve.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.engine.engine_patterns import PatternCoster, allowed_patterns, engine_costs, starts_of
from pareto_shev.control.horizon.step_layout import WEIGHT_2
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.solvers import CvxpySolver
from pareto_shev.model.components.engine_rules import StartStop
from pareto_shev.model.components.fuel_models import FUEL_LINEAR, FUEL_QUADRATIC, AffineFuel
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.energy_value import priced_case
from pareto_shev.simulation.evaluation import run
from pareto_shev.studies.engine_enumeration import pattern_study, pattern_summary
from tests.helpers import with_controller


def _allowed_by_run_lengths(pattern, was_on, steps, m_on, m_off) -> bool:
    """A switch out of a state is allowed once the state has held its minimum number of steps (history counted)."""
    state, length = was_on, steps
    for e in pattern:
        e = bool(e)
        if e != state:
            if length < (m_on if state else m_off):
                return False
            state, length = e, 1
        else:
            length += 1
    return True


@pytest.mark.parametrize("min_on_s,min_off_s", [(0.0, 0.0), (2.0, 0.0), (0.0, 3.0), (2.5, 3.0)])
def test_allowed_sequences_are_those_the_minimum_times_allow(min_on_s, min_off_s):
    rule = StartStop(start_fuel_g=1.3, min_on_s=min_on_s, min_off_s=min_off_s)
    m_on, m_off = rule.min_on_steps(1.0), rule.min_off_steps(1.0)
    for was_on, steps in itertools.product((False, True), (1, 2, 4)):
        got = set(allowed_patterns(rule, 1.0, 6, was_on, steps))
        expected = {
            p for p in itertools.product((0, 1), repeat=6) if _allowed_by_run_lengths(p, was_on, steps, m_on, m_off)
        }
        assert got == expected, (was_on, steps)
        if m_on == m_off == 0:
            assert len(got) == 64
        else:
            assert len(got) < 64


def test_starts_count_off_to_on_switches_after_the_measured_state():
    assert starts_of((1, 1, 0, 1), was_on=False) == 2
    assert starts_of((1, 1, 0, 1), was_on=True) == 1
    assert starts_of((0, 0, 0, 0), was_on=False) == 0


def _fuel_model_value(model, values, w, dt, pe_bar, pe):
    """What the QP's fuel term plus the enumeration's constant says running at ``pe`` costs."""
    const = model.mass_constant(values, w, dt, pe_bar)
    if isinstance(model, AffineFuel):
        return w * dt * model.alpha_gps_per_kw * pe + const
    return values[FUEL_LINEAR] * pe + values[FUEL_QUADRATIC] * pe * pe + const


@pytest.mark.parametrize("powertrain", ["paper", "ddp_shev"])
def test_the_added_constant_makes_the_qp_fuel_term_the_gensets_fuel_at_the_plan(powertrain):
    """At the plan's engine power the term plus the constant is the genset's fuel mass (its idle fuel at zero), and
    its slope there is the curve's: the constant is not a free number that could make any sequence look best."""
    case = resolve_case(default_scenario().replace(powertrain=powertrain))
    genset = case.powertrain.genset
    model = genset.convex_fuel()
    w, dt = 0.7, 1.0
    pe_bar = np.array([0.0, 5.0, 12.0, 20.0])
    values = StepValues(model.step_blocks, pe_bar.size)
    model.set_mass(values, w, dt, pe_bar)
    at_plan = _fuel_model_value(model, values, w, dt, pe_bar, pe_bar)
    assert np.allclose(at_plan, w * dt * genset.fuel_gps(pe_bar), rtol=1e-12, atol=1e-12)
    h = 1e-3
    slope = (
        _fuel_model_value(model, values, w, dt, pe_bar, pe_bar + h)
        - _fuel_model_value(model, values, w, dt, pe_bar, np.maximum(pe_bar - h, 0.0))
    ) / (pe_bar + h - np.maximum(pe_bar - h, 0.0))
    interior = pe_bar > 0
    true_slope = w * dt * (genset.fuel_gps(pe_bar + h) - genset.fuel_gps(pe_bar - h)) / (2 * h)
    assert np.allclose(slope[interior], true_slope[interior], rtol=1e-3)
    assert genset.fuel_gps(0.0) > 0.05  # both idle (0.0583 and 0.18 g/s): at a plan at rest the constant is that
    assert at_plan[0] == pytest.approx(w * dt * float(genset.fuel_gps(0.0)), rel=1e-12)


def _start_stop_case(horizon: int, duration_s: float):
    sc = with_controller(
        default_scenario().replace(
            powertrain="ddp_shev_start_stop", soc_initial=0.6, duration_s=duration_s, weights=Weights(0.5, 0.5, 0.0)
        ),
        objectives="energy",
        soc_ref=0.6,
        horizon_steps=horizon,
    )
    return priced_case(sc)


def test_each_sequence_is_costed_alike_by_daqp_and_by_clarabel_and_the_applied_one_is_reproduced():
    case = _start_stop_case(horizon=4, duration_s=70.0)
    ctrl = MompcController(case)
    seen = []

    def grab(t, obs, decision, rec):
        if t not in (20, 45, 60) or decision.fallback:
            return
        daqp = PatternCoster(ctrl, obs)
        clarabel = PatternCoster(ctrl, obs, CvxpySolver(ctrl.hp))
        applied = tuple(int(e > 0.5) for e in decision.plan_engine_on)
        for pattern in itertools.product((0, 1), repeat=4):
            a, za = daqp.solve(pattern)
            b, zb = clarabel.solve(pattern)
            assert (za is None) == (zb is None), pattern
            if za is not None:
                assert a == pytest.approx(b, rel=1e-5, abs=1e-5), pattern
        _, z = daqp.solve(applied)
        assert z[ctrl.slices["u"]][0] == pytest.approx(decision.accel_mps2, abs=1e-6)
        seen.append(t)

    run(case, controller=ctrl, on_step=grab, energy_kpi=False)
    assert seen == [20, 45, 60]


def test_the_study_reports_every_state_with_the_best_sequence_no_worse_than_the_applied_one():
    case = _start_stop_case(horizon=5, duration_s=70.0)
    checks = pattern_study(case.scenario, [20, 45, 60])
    assert [c.t for c in checks] == [20, 45, 60]
    for c in checks:
        assert c.patterns == 32 and c.applied_reproduced
        assert c.cost_best <= c.cost_applied + 1e-9 and c.cost_best <= c.cost_best_same_start
        assert len(c.applied_pattern) == len(c.best_pattern) == 5
        assert c.optimal == (c.gap <= 1e-6)
    text = pattern_summary(checks)
    assert f"of {len(checks)} states" in text


def test_the_start_cost_is_the_start_fuel_in_each_sets_units():
    """Energy set: w2 times the start fuel. Paper set: its J_f squares the step's fuel mass m = e dt fuel + S s, so
    a start adds w2 R (S^2 + 2 S dt fuel(P_e)) (checked against that square written out) and running adds w2 R
    (dt fuel)^2 less what the QP's term already has."""
    case = _start_stop_case(horizon=3, duration_s=10.0)
    ctrl = MompcController(case)
    values, _ = ctrl.last_problem()
    on, start = engine_costs(ctrl, values, np.zeros(3))
    assert np.allclose(start, values[WEIGHT_2] * 1.3)
    assert on.shape == (3,) and np.all(on > 0)
    paper = MompcController(with_controller(case.scenario, objectives="paper"))
    c, genset = paper.scenario.controller, paper.pt.genset
    pe_bar = np.array([0.0, 8.0, 20.0])
    values = paper._values.copy()
    paper.objectives.set_terms(values, paper.scenario, paper.pt, 0.6, np.zeros(3), np.zeros(3), pe_bar)
    on, start = engine_costs(paper, values, pe_bar)
    m = c.dt_s * genset.fuel_gps(pe_bar)
    assert np.allclose(start, values[WEIGHT_2] * c.r_fuel_per_g2 * ((m + 1.3) ** 2 - m**2), rtol=1e-12)
    term = values[FUEL_LINEAR] * pe_bar + values[FUEL_QUADRATIC] * pe_bar**2
    assert np.allclose(on + term, values[WEIGHT_2] * c.r_fuel_per_g2 * m**2, rtol=1e-12)
    assert pattern_study(default_scenario().replace(duration_s=10.0), [5]) == []  # always on: nothing to enumerate


@pytest.mark.slow  # a whole cycle (or every on/off sequence at IPOPT's states): make test-all
def test_nlp_check_enumerates_where_the_engine_may_stop_and_says_when_it_cannot(tmp_path):
    pytest.importorskip("casadi")
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    scenario = tmp_path / "ss.toml"
    scenario.write_text(
        'powertrain = "ddp_shev_start_stop"\nsoc_initial = 0.6\n[controller]\nsoc_ref = 0.6\nobjectives = "energy"\n'
    )
    res = CliRunner().invoke(
        app, ["nlp-check", "--scenario", str(scenario), "--weights", "0.5,0.5,0", "--duration", "30", "--count", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "1024 sequences" in res.output and "on/off enumeration: the applied sequence" in res.output
    res = CliRunner().invoke(
        app, ["nlp-check", "--powertrain", "ddp_shev_start_stop", "--duration", "30", "--count", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "on/off enumeration: the applied sequence" in res.output  # the paper set's on/off too
    res = CliRunner().invoke(app, ["nlp-check", "--duration", "30", "--count", "2"])
    assert res.exit_code == 0 and "enumeration" not in res.output  # always on: nothing to enumerate
