from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.horizon.horizon_problem import build_horizon_problem
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.evaluation import run as run_loop
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 40, "weights": {"source": "lattice", "step": 0.5}}


@given(
    k=st.floats(0, 50),
    e0=st.floats(0, 10),
    lo=st.floats(0, 1),
    hi=st.floats(0, 1),
    r=st.floats(0, 1),
    e1=st.floats(0, 100),
    e2=st.floats(0, 100),
)
def test_logistic_bounds_monotone_and_sum(k, e0, lo, hi, r, e1, e2):
    lo, hi = min(lo, hi), max(lo, hi)
    s = LogisticSchedule(steepness=k, midpoint=e0, alpha1_low=lo, alpha1_high=hi, fuel_share=r)
    a, b = s.alpha1(min(e1, e2)), s.alpha1(max(e1, e2))
    assert lo - 1e-12 <= a <= b + 1e-12 <= hi + 2e-12
    w = s.weights_for_error(e1)
    assert sum(w.as_tuple()) == pytest.approx(1.0)
    if w.alpha1 < 1:
        assert w.alpha2 / (w.alpha2 + w.alpha3) == pytest.approx(r, abs=1e-9)


def test_shen_special_case():
    s = LogisticSchedule.shen(2.0)
    assert s.alpha1(0.0) == pytest.approx(0.5)
    e = np.array([0.1, 1.0, 3.0])
    np.testing.assert_allclose(s.alpha1(e), 1 / (1 + np.exp(-2.0 * e)))
    assert s.alpha1(1e6) == pytest.approx(1.0)
    w = s.weights_for_error(0.0)
    assert w.as_tuple() == pytest.approx((0.5, 0.25, 0.25))


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"steepness": -1}, "steepness"),
        ({"alpha1_low": 0.8, "alpha1_high": 0.2}, "alpha1_low"),
        ({"fuel_share": 1.5}, "fuel_share"),
        ({"midpoint": float("nan")}, "midpoint"),
    ],
)
def test_bad_schedule_parameters(kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        LogisticSchedule(**kwargs)


def test_schedule_raises_a1_when_behind():
    sc = default_scenario().replace(duration_s=60, position_initial_m=-15.0)
    res = run_loop(sc, policy=LogisticSchedule.shen(1.0))
    traj = res.trajectory
    assert traj.alpha1.iloc[0] > 0.99  # 15 m behind: tracking takes over
    assert traj.alpha1.iloc[40:59].max() < traj.alpha1.iloc[0]
    assert abs(traj.position_m.iloc[-1] - traj.ref_position_m.iloc[-1]) < 2.0
    assert res.summary["fallbacks"] == 0
    assert build_horizon_problem(sc).problem.is_dpp()  # weights are Parameters: no recompilation ...
    ctrl = MompcController(sc)
    solver = ctrl.solver
    again = run_loop(sc, policy=LogisticSchedule.shen(1.0), controller=ctrl)
    assert ctrl.solver is solver  # ... and a run whose weights change at every step builds nothing again
    assert again.trajectory.alpha1.nunique() > 10
    np.testing.assert_array_equal(again.trajectory.alpha1.to_numpy(), traj.alpha1.to_numpy())


def test_fit_schedule_is_tune_with_the_schedule_policy(tmp_path):
    SweepRunner(sweep_from_dict(TINY), tmp_path, jobs=1).run()
    args = ["--budget", "6", "--seed", "3", "--jobs", "1", "--subject-to", "rms_speed_error_mps<=0.5"]
    res = CliRunner().invoke(app, ["fit-schedule", str(tmp_path), *args])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "tune_schedule.json").read_text())
    assert doc["policy"] == "schedule" and doc["minimise"] == "fuel_equivalent_g"
    assert doc["new_runs"] == 7  # 6 proposals + the fixed-mean control
    assert set(doc["schedule"]) >= {"steepness", "midpoint", "alpha1_low", "alpha1_high", "fuel_share"}
    control = doc["control_fixed_mean"]
    stored = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("*.json")]
    same = [
        r
        for r in stored
        if r.get("policy")
        and abs(r["alpha1"] - control["weights"][0]) < 1e-12
        and json.loads(r["policy"])["steepness"] == 0.0
    ]
    assert len(same) == 1 and control["objective"] == same[0]["fuel_equivalent_g"]  # the control is that run
    # the alias and tune --policy schedule are the same call: the same document, nothing re-run
    again = CliRunner().invoke(
        app, ["tune", str(tmp_path), "--minimise", "fuel_equivalent_g", "--policy", "schedule", *args]
    )
    assert again.exit_code == 0, again.output
    redo = json.loads((tmp_path / "tune_schedule.json").read_text())
    assert redo["new_runs"] == 0 and redo["schedule"] == doc["schedule"] and redo["objective"] == doc["objective"]
    # a fixed-weight tuning under the same criterion sits beside it, and the report compares the two
    fixed = CliRunner().invoke(app, ["tune", str(tmp_path), "--minimise", "fuel_equivalent_g", *args])
    assert fixed.exit_code == 0, fixed.output
    assert (tmp_path / "tune.json").exists() and (tmp_path / "tune_schedule.json").exists()
    from pareto_shev.report.html_report import build_report

    page = build_report(tmp_path, tmp_path / "rep").read_text()
    assert 'id="schedule"' in page and "tuned schedule" in page
    assert "The best fixed weights under the same criterion" in page and "held fixed give fuel_equivalent_g" in page
    bad = CliRunner().invoke(app, ["fit-schedule", str(tmp_path), "--minimise", "magic"])
    assert bad.exit_code == 2 and "magic" in bad.output
