from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.horizon_problem import build_horizon_problem
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.closed_loop import simulate
from pareto_shev.studies.schedule_fit import ScheduleFitter, minimise_bounded
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 40, "weights": {"source": "lattice", "step": 0.5}}


@given(
    k=st.floats(0, 50), e0=st.floats(0, 10), lo=st.floats(0, 1), hi=st.floats(0, 1), r=st.floats(0, 1),
    e1=st.floats(0, 100), e2=st.floats(0, 100),
)  # fmt: skip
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
    [({"steepness": -1}, "steepness"), ({"alpha1_low": 0.8, "alpha1_high": 0.2}, "alpha1_low"),
     ({"fuel_share": 1.5}, "fuel_share"), ({"midpoint": float("nan")}, "midpoint")],
)  # fmt: skip
def test_bad_schedule_parameters(kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        LogisticSchedule(**kwargs)


def test_schedule_raises_a1_when_behind():
    sc = default_scenario().replace(duration_s=60, position_initial_m=-15.0)
    res = simulate(sc, policy=LogisticSchedule.shen(1.0))
    traj = res.trajectory
    assert traj.alpha1.iloc[0] > 0.99  # 15 m behind: tracking takes over
    assert traj.alpha1.iloc[40:59].max() < traj.alpha1.iloc[0]
    assert abs(traj.position_m.iloc[-1] - traj.ref_position_m.iloc[-1]) < 2.0
    assert res.summary["fallbacks"] == 0
    assert build_horizon_problem(sc).problem.is_dpp()  # weights are Parameters: no recompilation


def test_search_finds_known_optimum_and_is_reproducible():
    target = np.array([3.0, 1.5, 0.2, 0.7, 0.4])
    bounds = [(0, 10), (0, 5), (0, 1), (0, 1), (0, 1)]
    calls = []

    def f(points):
        calls.append(len(points))
        return [float(np.sum(((p - target) / np.array([10, 5, 1, 1, 1])) ** 2)) for p in points]

    x0 = np.array([1.0, 0.0, 0.5, 0.5, 0.5])
    grid = [np.array([k, e, 0.5, 0.5, 0.5]) for k in (1, 5) for e in (0, 2)]
    best, val, hist = minimise_bounded(f, x0, bounds, grid=grid, budget=300, batch=4, seed=1)
    assert val < 1e-4 and len(hist) == 300
    assert np.all(np.abs(best - target) <= 0.05 * np.array([10, 5, 1, 1, 1])), best
    best2, val2, _ = minimise_bounded(f, x0, bounds, grid=grid, budget=300, batch=4, seed=1)
    np.testing.assert_array_equal(best, best2)


def test_fit_on_a_sweep_writes_outputs_and_is_reproducible(tmp_path):
    SweepRunner(sweep_from_dict(TINY), tmp_path, jobs=1).run()
    fitter = ScheduleFitter(criterion="utopia", evaluations=12, seed=3, jobs=1).fit(tmp_path)
    assert len(fitter.evaluations_) == 12
    assert set(fitter.comparison_) >= {"dominates_static_runs", "J2_offset_from_front"}
    path = fitter.write()
    doc = json.loads(path.read_text())
    assert doc["evaluations_used"] == 12 and doc["group_key"] == "0:udds"
    assert (tmp_path / "schedule_alpha1_vs_error.png").exists() and (tmp_path / "schedule_trajectory.csv").exists()
    assert doc["comparison"]["static_at_mean_weights"]["status"] == "ok"
    from pareto_shev.report.html_report import build_report

    page = build_report(tmp_path, tmp_path / "rep").read_text()
    assert 'id="schedule"' in page and "fitted schedule" in page
    assert "udds, paper objective set: fitted schedule" in page
    again = ScheduleFitter(criterion="utopia", evaluations=12, seed=3, jobs=1).fit(tmp_path)
    assert again.schedule_ == fitter.schedule_
    res = CliRunner().invoke(app, ["fit-schedule", str(tmp_path), "--evaluations", "12", "--seed", "3", "--jobs", "1",
                                   "--criterion", "utopia"])  # fmt: skip
    assert res.exit_code == 0, res.output
    bad = CliRunner().invoke(app, ["fit-schedule", str(tmp_path), "--criterion", "magic"])
    assert bad.exit_code == 2
