"""pareto-shev tune: a target under constraints, through the sweep's runner, resumable, bad input."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.errors import ConfigError
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict
from pareto_shev.studies.tune import Constraint, Tuner

pytest.importorskip("optuna")

TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 80, "weights": {"source": "lattice", "step": 0.5}}


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    SweepRunner(sweep_from_dict(TINY), out, jobs=1).run()
    return out


@pytest.fixture(scope="module")
def tuned(sweep_dir):
    """The first tuning of the directory (a fixture, so that any test of this module may run first or alone)."""
    return Tuner(
        sweep_dir, minimise="fuel_equivalent_g", subject_to=["rms_speed_error_mps<=0.10"], budget=6, jobs=1, seed=1
    ).run()


def test_tune_finds_a_feasible_optimum_and_resumes(sweep_dir, tuned):
    doc = tuned
    k = doc["kpis"]["udds"]
    assert k["rms_speed_error_mps"] <= 0.10 and doc["objective"] == pytest.approx(k["fuel_equivalent_g"])
    # no evaluated feasible run beats the answer (the tuner reports the best it saw, not the last)
    feasible = [e["objective"] for e in doc["evaluations"] if max(e["violation"]) <= 0]
    assert doc["objective"] == min(feasible)
    assert 0 < doc["new_runs"] <= 6 and doc["binding_constraint"] == "rms_speed_error_mps<=0.1"
    assert json.loads((sweep_dir / "tune.json").read_text())["weights"] == doc["weights"]
    from pareto_shev.report.html_report import build_report

    page = build_report(sweep_dir, sweep_dir / "rep").read_text()
    assert 'id="tune"' in page and "Binding constraint: rms_speed_error_mps&lt;=0.1" in page
    again = Tuner(
        sweep_dir, minimise="fuel_equivalent_g", subject_to=["rms_speed_error_mps<=0.10"], budget=6, jobs=1, seed=1
    ).run()
    assert again["new_runs"] == 0 and again["weights"] == doc["weights"]  # re-runs nothing that is stored


def test_tuned_weights_reproduce_with_run(sweep_dir, tuned, tmp_path):
    doc = tuned
    w = ",".join(repr(x) for x in doc["weights"])
    res = CliRunner().invoke(app, ["run", "--weights", w, "--duration", "80", "--out", str(tmp_path), "--no-figures"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    for kpi in ("fuel_equivalent_g", "rms_speed_error_mps", "J1", "J2"):
        assert summary[kpi] == pytest.approx(doc["kpis"]["udds"][kpi], rel=1e-9), kpi


@pytest.mark.parametrize(
    ("args", "needle", "code"),
    [
        (["--minimise", "nonsense"], "KPI: 'nonsense' is unknown", 2),
        (["--minimise", "fuel_g", "--subject-to", "rms<0.1"], "subject_to: expected KPI<=VALUE", 2),
        (["--minimise", "fuel_g", "--subject-to", "x<=abc"], "subject_to: expected KPI<=VALUE", 2),
        (["--minimise", "fuel_g", "--cycles", "nowhere"], "cycles[0]", 2),
        (["--minimise", "fuel_g", "--budget", "0"], "budget: must be an integer >= 1", 2),
        (
            ["--minimise", "fuel_g", "--subject-to", "rms_speed_error_mps<=0.0001", "--budget", "1"],
            "no run satisfies rms_speed_error_mps<=0.0001",
            1,
        ),
    ],
)
def test_tune_bad_input(sweep_dir, args, needle, code):
    res = CliRunner().invoke(app, ["tune", str(sweep_dir), *args, "--jobs", "1"])
    assert res.exit_code == code, res.output
    assert needle in res.output and "Traceback" not in res.output


def test_constraint_parse():
    c = Constraint.parse(" fuel_g >= 3.5 ")
    assert (c.kpi, c.op, c.value) == ("fuel_g", ">=", 3.5) and c.violation(4.0) == -0.5
    with pytest.raises(ConfigError):
        Constraint.parse("fuel_g == 3")


def test_tune_across_cycles_reports_regret(sweep_dir):
    doc = Tuner(
        sweep_dir,
        minimise="fuel_equivalent_g",
        subject_to=["rms_speed_error_mps<=0.5"],
        cycles=["udds", "hwfet"],
        aggregate="mean",
        budget=6,
        jobs=1,
        seed=2,
    ).run()
    assert set(doc["kpis"]) == {"udds", "hwfet"}
    mean = (doc["kpis"]["udds"]["fuel_equivalent_g"] + doc["kpis"]["hwfet"]["fuel_equivalent_g"]) / 2
    assert doc["objective"] == pytest.approx(mean)
    rob = doc["robustness"]
    for c in ("udds", "hwfet"):
        assert doc["kpis"][c]["rms_speed_error_mps"] <= 0.5
        best, tuned = rob["cycle_best"][c], doc["kpis"][c]["fuel_equivalent_g"]
        assert rob["tuned_regret_pct"][c] == pytest.approx(100.0 * (tuned - best) / abs(best))
        only = rob["udds_only"]
        assert only["regret_pct"][c] == pytest.approx(100.0 * (only["kpi"][c] - best) / abs(best))
    # the tuned weights minimise the mean over the runs feasible on both cycles: a one-cycle pick that is feasible
    # on both cannot beat them on the mean
    if all(rob["udds_only"]["feasible_on"].values()):
        assert sum(rob["udds_only"]["kpi"].values()) / 2 >= doc["objective"] - 1e-9


def test_tune_a_schedule_with_its_fixed_mean_control(sweep_dir):
    doc = Tuner(
        sweep_dir,
        minimise="fuel_equivalent_g",
        subject_to=["rms_speed_error_mps<=0.2"],
        policy="schedule",
        budget=4,
        jobs=1,
        seed=0,
    ).run()
    s = doc["schedule"]
    assert doc["policy"] == "schedule" and 0 <= s["alpha1_low"] <= s["alpha1_high"] <= 1
    assert doc["kpis"]["udds"]["rms_speed_error_mps"] <= 0.2
    control = doc["control_fixed_mean"]
    assert control["weights"] == pytest.approx(doc["weights"]) and "udds" in control["kpis"]
    assert sum(doc["weights"]) == pytest.approx(1.0)


def test_a_kpi_that_could_not_be_computed_counts_as_missing():
    # a run on a trace that cannot be driven charge-sustaining has fuel_equivalent_g null in its record
    from pareto_shev.studies.tune import _number

    assert math.isnan(_number(None)) and math.isnan(_number("n/a")) and _number("1.5") == 1.5
    c = Constraint.parse("fuel_equivalent_g<=300")
    assert c.violation(_number(None)) == math.inf  # never feasible


def test_tune_bounds_the_battery_life(sweep_dir):
    """The life columns are KPIs like any other: a bound between the sweep's least and longest life is met by the
    answer, and one beyond every run is refused (``--subject-to "battery_life_km>=..."``)."""
    import pandas as pd

    lives = pd.read_csv(sweep_dir / "results.csv")["battery_life_km"]
    assert lives.notna().all() and lives.max() > lives.min()
    bound = float(lives.quantile(0.5))
    doc = Tuner(
        sweep_dir, minimise="fuel_equivalent_g", subject_to=[f"battery_life_km>={bound!r}"], budget=3, jobs=1, seed=2
    ).run()
    assert doc["kpis"]["udds"]["battery_life_km"] >= bound
    res = CliRunner().invoke(
        app,
        ["tune", str(sweep_dir), "--minimise", "battery_life_used_ppm", "--subject-to", "battery_life_km>=1e12"]
        + ["--budget", "1", "--jobs", "1"],
    )
    assert res.exit_code == 1 and "no run satisfies battery_life_km>=1e+12" in res.output, res.output
