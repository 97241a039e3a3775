"""Component fields as sweep dimensions (``[scenario.powertrain_fields]``): one group per value, each validated as
the powertrain file would be; the limit holds in every trajectory and in the group's DP."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import load_scenario, scenario_from_dict, scenario_to_toml
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.studies.results_dir import ResultsDir

LIMITS = (216, 150, 108)
SWEEP = f"""name = "limits"
cycles = ["us06"]
duration_s = 60
[weights]
source = "lattice"
step = 0.5
[scenario]
powertrain = "ddp_shev"
[scenario.powertrain_fields]
"battery.current_max_a" = {list(LIMITS)}
"""


def test_both_toml_spellings_are_one_scenario_and_it_round_trips(tmp_path):
    dotted = scenario_from_dict({"powertrain": "ddp_shev", "powertrain_fields": {"battery.current_max_a": 150}})
    nested = scenario_from_dict({"powertrain": "ddp_shev", "powertrain_fields": {"battery": {"current_max_a": 150}}})
    assert dotted == nested and dotted.powertrain_fields == (("battery.current_max_a", 150),)
    (tmp_path / "s.toml").write_text(scenario_to_toml(dotted))
    assert load_scenario(tmp_path / "s.toml") == dotted


def test_a_symmetric_limit_moves_both_sides_and_says_so():
    case = resolve_case(
        scenario_from_dict({"powertrain": "ddp_shev", "powertrain_fields": {"battery.current_max_a": 150}})
    )
    b = case.powertrain.battery
    assert (b.current_min_a, b.current_max_a) == (-150.0, 150.0)
    assert dict(case.powertrain.fields_changed) == {"battery.current_max_a": 150, "battery.current_min_a": -150}
    both = resolve_case(
        scenario_from_dict(
            {"powertrain": "ddp_shev", "powertrain_fields": {"battery": {"current_max_a": 150, "current_min_a": -90}}}
        )
    )
    assert (both.powertrain.battery.current_min_a, both.powertrain.battery.current_max_a) == (-90.0, 150.0)


@pytest.mark.parametrize(
    ("fields", "needle"),
    [
        ({"battery.current_max_a": -5}, "[battery] current_max_a: -5 is outside (0, inf]"),
        ({"battery.colour": 1}, "[battery] colour: unknown field"),
        ({"battery.capacity_ah": float("nan")}, "[battery] capacity_ah: must be a finite number"),
        ({"battery.current_max_a": [1, 2]}, "one value per scenario"),
        ({"current_max_a": 150}, "must name a table and a field"),
    ],
)
def test_a_bad_field_is_one_error_naming_it(fields, needle):
    with pytest.raises(ConfigError) as err:
        resolve_case(scenario_from_dict({"powertrain": "ddp_shev", "powertrain_fields": fields}))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_paper_powertrain_takes_its_fields_from_the_scenario_tables():
    with pytest.raises(ConfigError, match=r"powertrain_fields.battery.current_max_a: the paper powertrain"):
        scenario_from_dict({"powertrain_fields": {"battery.current_max_a": 150}})


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("[216, 150, 108]", "[]"), "scenario.powertrain_fields.battery.current_max_a: an empty list varies nothing"),
        (("[216, 150, 108]", "[216, -3]"), "[battery] current_max_a: -3 is outside (0, inf]"),
        (('"battery.current_max_a"', '"battery.current_peak_a"'), "[battery] current_peak_a: unknown field"),
        (
            ('"battery.current_max_a" = [216, 150, 108]', '"genset.response.ramp_lag_s" = [6.1, 0.0]'),
            "ramp_lag_s: 0.0 is outside (0",
        ),
        (
            ('"battery.current_max_a" = [216, 150, 108]', '"genset.response.ramp_lag_s" = [-1.0]'),
            "ramp_lag_s: -1.0 is outside (0",
        ),
        (
            ('"battery.current_max_a" = [216, 150, 108]', '"genset.response.ramp_lag_s" = [nan]'),
            "ramp_lag_s: must be a finite",
        ),
        (
            ('"battery.current_max_a" = [216, 150, 108]', '"genset.response.power_init_kw" = [5.0]'),
            "ramp_lag_s: missing",
        ),
    ],
)
def test_a_bad_sweep_dimension_is_exit_2_and_runs_nothing(tmp_path, edit, needle):
    defn = tmp_path / "bad.toml"
    defn.write_text(SWEEP.replace(*edit))
    res = CliRunner().invoke(app, ["sweep", str(defn), "--out", str(tmp_path / "o"), "--jobs", "1"])
    assert res.exit_code == 2, res.output
    lines = [x for x in res.output.splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in res.output, res.output
    assert not (tmp_path / "o" / "runs").exists() or not any((tmp_path / "o" / "runs").iterdir())


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("limits")
    defn = out / "limits.toml"
    defn.write_text(SWEEP)
    res = CliRunner().invoke(app, ["sweep", str(defn), "--out", str(out / "res"), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    return out / "res"


def test_a_sweep_over_the_current_limit_runs_one_group_per_value_within_its_limit(swept):
    table = pd.read_csv(swept / "results.csv")
    column = "powertrain_fields.battery.current_max_a"
    assert sorted(table[column].unique()) == sorted(LIMITS) and (table.status == "ok").all()
    assert table.groupby(column).size().tolist() == [6, 6, 6]
    rd = ResultsDir(swept)
    for _, row in table.iterrows():
        current = rd.read_trajectory(row.run_id)["battery_current_a"].to_numpy()
        assert np.nanmax(np.abs(current)) <= row[column] + 1e-9, (row[column], np.nanmax(np.abs(current)))
    changed = json.loads((swept / "sweep.json").read_text())["group_powertrain_fields"]
    assert sorted(doc["battery.current_min_a"] for doc in changed.values()) == sorted(-x for x in LIMITS)
    assert any(t.endswith("(battery.current_max_a = 150)") for t in rd.group_labels().values())
    # the group's DP sees its limit: the charge-sustaining optimum on the cycle dearer as the limit tightens
    energy = rd.meta()["cycle_energy"]
    by_limit = {}
    for key, doc in energy.items():
        group = int(key.split(":")[0])
        by_limit[rd.meta()["groups"][group][column]] = doc["fuel_charge_sustaining_g"]
    assert by_limit[216] <= by_limit[150] <= by_limit[108] and by_limit[108] > by_limit[216] + 1e-6, by_limit
