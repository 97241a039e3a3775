"""Robust sweeps (``[robustness]``): samples drawn once and shared, runs per (triple, sample), aggregates, the
report and tune on an aggregate."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from pareto_shev.analysis.sample_aggregates import aggregate, aggregated_table
from pareto_shev.cli import app
from pareto_shev.errors import ConfigError
from pareto_shev.studies.robustness import parse_robustness
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict
from tests.studies.test_sweep import kill_mid_sweep

ROBUST = {
    "name": "robust_tiny",
    "cycles": ["udds"],
    "duration_s": 40,
    "weights": {"source": "list", "triples": [[0.5, 0.25, 0.25], [0.05, 0.9, 0.05]]},
    "robustness": {
        "samples": 3,
        "seed": 7,
        "plant": {"mass_factor": {"uniform": [0.9, 1.1]}, "aux_load_w": [0, 800]},
        "measurement": {"soc_bias": {"normal": [0.0, 0.01]}},
    },
}
KEYS = ["alpha1_nominal", "sample"]


def _table(res):
    cols = [c for c in res.table.columns if c not in ("wall_time_s", "source") and "solve_time" not in c]
    return res.table[cols].sort_values(KEYS).reset_index(drop=True)


def test_every_triple_runs_on_the_same_samples_and_the_nominal_plant(tmp_path):
    res = SweepRunner(sweep_from_dict(ROBUST), tmp_path, jobs=1).run()
    t = res.table
    assert len(t) == 2 * (3 + 1) and set(t["sample"]) == {-1, 0, 1, 2}
    assert res.meta["robustness"]["samples"] == 3 and (t.status == "ok").all()
    # common random numbers: the stored scenario of sample i is the same for both triples but the weights
    drawn_cols = [c for c in t.columns if c.startswith(("plant.", "measurement."))]
    assert {"plant.mass_factor", "plant.aux_load_w", "measurement.soc_bias", "plant.seed"} <= set(drawn_cols)
    for sample, sub in t.groupby("sample"):
        assert len(sub[drawn_cols].drop_duplicates()) == 1  # the same sample for every triple
        first = sub.iloc[0]
        if sample >= 0:
            assert 0.9 <= first["plant.mass_factor"] <= 1.1 and first["plant.aux_load_w"] in (0, 800)
        else:
            assert first["plant.mass_factor"] == 1.0 and first["measurement.soc_bias"] == 0.0
    draws = parse_robustness(ROBUST["robustness"]).draws()
    mass = t[t["sample"] >= 0].drop_duplicates("sample").sort_values("sample")["plant.mass_factor"].tolist()
    assert mass == [d["plant"]["mass_factor"] for d in draws]
    # the aggregates are those of the triple's samples, computed here from its rows
    for _, sub in t.groupby("alpha1_nominal"):
        drawn = sub[sub["sample"] >= 0].fuel_equivalent_g.to_numpy()
        assert sub.fuel_equivalent_g_mean.iloc[0] == pytest.approx(np.mean(drawn), rel=1e-12)
        assert sub.fuel_equivalent_g_worst.iloc[0] == np.max(drawn)
        assert sub.fuel_equivalent_g_cvar90.iloc[0] == np.max(drawn)  # ceil(0.1 * 3) = 1: the worst
        assert sub.battery_life_km_worst.iloc[0] == np.min(sub[sub["sample"] >= 0].battery_life_km)
    assert t[t["sample"] >= 0].fuel_equivalent_g.nunique() > 3  # the samples moved the plant


def test_the_order_of_execution_does_not_change_a_robust_sweep(tmp_path):
    one = SweepRunner(sweep_from_dict(ROBUST), tmp_path / "one", jobs=1).run()
    two = SweepRunner(sweep_from_dict(ROBUST), tmp_path / "two", jobs=2).run()
    pd.testing.assert_frame_equal(_table(one), _table(two))


def test_a_killed_robust_sweep_resumes_to_the_same_table(tmp_path):
    d = sweep_from_dict(ROBUST)
    full = SweepRunner(d, tmp_path / "full", jobs=1).run()
    out = tmp_path / "killed"
    done_before = kill_mid_sweep(ROBUST, out, 3)
    assert 0 < done_before < 8, "the kill should land mid-sweep"
    res = SweepRunner(d, out, jobs=1).run()
    assert res.meta["runs_executed_this_call"] == 8 - done_before
    pd.testing.assert_frame_equal(_table(res), _table(full))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=60), st.booleans())
def test_aggregates_against_a_plain_sort(values, higher_is_better):
    v = np.array(values)
    worst_first = sorted(values, reverse=not higher_is_better)
    k = math.ceil(0.1 * len(values))
    assert aggregate(v, "worst", higher_is_better) == worst_first[0]
    assert aggregate(v, "cvar90", higher_is_better) == pytest.approx(sum(worst_first[:k]) / k, rel=1e-12, abs=1e-9)
    assert aggregate(v, "mean", higher_is_better) == pytest.approx(sum(values) / len(values), rel=1e-12, abs=1e-9)


def test_an_aggregated_triple_with_a_failed_sample_is_failed():
    cases = [(-1, "ok", 1.0, ""), (0, "ok", 2.0, "reversals"), (1, "failed", np.nan, ""), (2, "ok", 3.0, "reversals")]
    triple = {"group": 0, "cycle": "udds", "alpha1_nominal": 0.5, "alpha2_nominal": 0.5, "alpha3_nominal": 0.0}
    rows = [
        {**triple, "sample": s, "status": st_, "fuel_g": f, "audit_flags": fl, "run_id": f"r{s}", "message": ""}
        for s, st_, f, fl in cases
    ]
    agg = aggregated_table(pd.DataFrame(rows), "mean")
    assert len(agg) == 1 and agg.status.iloc[0] == "failed" and "1 of 3 samples" in agg.message.iloc[0]
    assert math.isnan(agg.fuel_g.iloc[0]) and agg.run_id.iloc[0] == "r-1"
    assert agg.audit_flags.iloc[0] == "reversals"  # raised by 2 of 3 samples


@pytest.mark.parametrize(
    ("robustness", "field"),
    [
        ({"samples": 0, "plant": {"mass_factor": [1.0]}}, "robustness.samples"),
        ({"samples": 2, "plant": {"mass_factor": {"normal": [1.0, -0.1]}}}, "robustness.plant.mass_factor.normal"),
        ({"samples": 2, "plant": {"mass_factor": {"uniform": [1.1, 0.9]}}}, "robustness.plant.mass_factor.uniform"),
        ({"samples": 2, "plant": {"headwind": [1.0]}}, "robustness.plant.headwind"),
        ({"samples": 2, "weather": {}}, "robustness.weather"),
        ({"samples": 2, "plant": {"mass_factor": {"normal": [0.0, 0.01]}}}, "robustness.plant.mass_factor"),
        ({"samples": 2}, "robustness"),
    ],
)
def test_bad_robustness_is_one_line_naming_the_field_exit_2(tmp_path, robustness, field):
    with pytest.raises(ConfigError, match=rf"^{field.replace('.', chr(92) + '.')}"):
        sweep_from_dict({**ROBUST, "robustness": robustness})
    lines = ['cycles = ["udds"]', "duration_s = 20", "[weights]", 'source = "list"', "triples = [[0.5, 0.25, 0.25]]"]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines) + "\n" + _toml("robustness", robustness))
    res = CliRunner().invoke(app, ["sweep", str(path), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2 and field in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output


def _toml(name, table):
    out, sub = [f"[{name}]"], []
    for k, v in table.items():
        if isinstance(v, dict):
            sub.append(_toml(f"{name}.{k}", v))
        else:
            out.append(f"{k} = {json.dumps(v) if not isinstance(v, dict) else v}")
    text = "\n".join(out) + "\n" + "".join(sub)
    return text.replace('{"normal": ', "{ normal = ").replace('{"uniform": ', "{ uniform = ").replace("]}", "] }")


def test_report_and_tune_on_a_sample_aggregate(tmp_path):
    out = tmp_path / "sweep"
    SweepRunner(sweep_from_dict(ROBUST), out, jobs=1).run()
    runner = CliRunner()
    res = runner.invoke(app, ["report", str(out), "-o", str(tmp_path / "rep"), "--sample-aggregate", "cvar90"])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Over the 3 samples, the pick on their cvar90" in page and "nominal pick" in page
    assert "Each front point over the samples" in page
    res = runner.invoke(app, ["report", str(out), "-o", str(tmp_path / "rep2"), "--sample-aggregate", "median"])
    assert res.exit_code == 2 and "sample_aggregate" in res.output
    res = runner.invoke(
        app,
        [
            "tune",
            str(out),
            "--minimise",
            "fuel_equivalent_g",
            "--budget",
            "6",
            "-j",
            "1",
            "--sample-aggregate",
            "worst",
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "tune.json").read_text())
    assert doc["sample_aggregate"] == "worst" and doc["new_runs"] <= 6
    plain = tmp_path / "plain"
    SweepRunner(
        sweep_from_dict({k: v for k, v in ROBUST.items() if k != "robustness"} | {"name": "p"}), plain, jobs=1
    ).run()
    res = runner.invoke(app, ["report", str(plain), "-o", str(tmp_path / "rep3"), "--sample-aggregate", "mean"])
    assert res.exit_code == 2 and "no samples" in res.output


def test_out_of_sample_runs_each_groups_picks_on_fresh_samples_of_that_group(tmp_path):
    import pareto_shev as ps
    from pareto_shev.studies.results_dir import ResultsDir

    out = tmp_path / "sweep"
    definition = {**ROBUST, "scenario": {"controller": {"horizon_steps": [10, 8]}}}
    SweepRunner(sweep_from_dict(definition), out, jobs=1).run()
    table = ps.out_of_sample(out, seed=8, samples=2, jobs=1)
    assert set(table.group_key) == {"0:udds", "1:udds"} and set(table.role) == {"robust_pick", "nominal_pick"}
    assert (table.fresh_samples == 2).all() and (table.tuned_samples == 3).all()
    for key, horizon in (("0_udds", 10), ("1_udds", 8)):
        fresh = ResultsDir(out / "fresh_seed8" / key)
        (scenario,) = fresh.group_scenarios().values()  # the group alone, its varied field fixed
        assert scenario.controller.horizon_steps == horizon
        drawn = fresh.load_results()
        assert drawn["sample"].max() == 1 and len(drawn) == (2 + 1) * drawn.alpha1_nominal.nunique()
        tuned = ResultsDir(out).load_results()
        assert not set(drawn["plant.mass_factor"][drawn["sample"] >= 0]) & set(tuned["plant.mass_factor"])
    assert (out / "out_of_sample.csv").is_file()
    with pytest.raises(ConfigError, match=r"^out_of_sample\.seed: 7 is the sweep's own seed"):
        ps.out_of_sample(out, seed=7, samples=2)
