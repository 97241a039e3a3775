"""Hostile and odd input on the newest surfaces (start-stop fields, FASTSim files, nlp-check's options, the energy
KPI of start-stop runs): one line naming the file or field and the value, exit 2, nothing written or left; and
whole, possible KPIs on valid runs."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import pareto_shev as ps
from pareto_shev.cli import app
from pareto_shev.errors import ConfigError
from pareto_shev.model.files import fastsim_import
from pareto_shev.model.files.fastsim_import import FastsimImportOptions, fastsim_to_powertrain, read_fastsim_yaml
from pareto_shev.model.files.powertrain_file import shipped_path
from pareto_shev.simulation.energy_value import EnergyKpi
from pareto_shev.simulation.run_files import writing_folder
from pareto_shev.studies.nlp_check import check_times
from tests.model.test_fastsim_import import SMALL, small

runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line(result) -> str:
    err = result.stderr.strip()
    assert "Traceback" not in err and isinstance(result.exception, SystemExit | None), err
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    return err


def start_stop_file(tmp_path: Path, old: str, new: str) -> Path:
    """The shipped ddp_shev_start_stop with one text edited (its motor map copied beside it)."""
    text = shipped_path("ddp_shev_start_stop").read_text()
    assert old in text
    for f in shipped_path("ddp_shev").parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    path = tmp_path / "car.toml"
    path.write_text(text.replace(old, new))
    return path


# --- minimum times the DP cannot hold -------------------------------------------------------------------------


@pytest.mark.parametrize("field", ["min_on_s", "min_off_s"])
def test_a_minimum_time_longer_than_the_cycle_is_refused_before_anything_is_written(field, tmp_path):
    car = start_stop_file(tmp_path, f"{field} = 0.0", f"{field} = 1e9")
    out = tmp_path / "run"
    err = one_line(res := cli("run", "-p", car, "--duration", "60", "-o", out))
    assert res.exit_code == 2 and f"genset.start_stop.{field}: 1e+09 s is longer than the run (60 s" in err
    assert not out.exists()
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        f'name = "s"\ncycles = ["udds"]\nduration_s = 60\n[scenario]\npowertrain = "{car}"\n'
        '[weights]\nsource = "lattice"\nstep = 0.5\n'
    )
    for attempt in ([], ["--retry-failed"]):
        res = cli("sweep", sweep, "-o", tmp_path / "sw", "-j", 1, *attempt)
        assert res.exit_code == 2 and field in one_line(res)
        assert not (tmp_path / "sw").exists()  # no record, no lock, no runs/


def test_a_state_space_above_its_limit_is_refused_naming_the_limit(tmp_path):
    car = start_stop_file(tmp_path, "min_on_s = 0.0", "min_on_s = 800.0")
    res = cli("run", "-p", car, "-o", tmp_path / "run")
    err = one_line(res)
    assert res.exit_code == 2 and "state space" in err and "above its limit of 2.5e+08" in err
    assert not (tmp_path / "run").exists()


# --- the energy KPI of start-stop runs -----------------------------------------------------------------------


def test_the_kpi_of_a_run_whose_dp_never_starts_the_engine_is_whole():
    sc = ps.default_scenario().replace(powertrain="ddp_shev_start_stop", duration_s=30.0)
    s = ps.run(sc).summary
    assert s["energy_kpi_message"] == "" and s["fuel_g"] == 0.0
    assert s["dp_fuel_g"] == 0.0 and s["dp_gap_pct"] == 0.0
    assert math.isfinite(s["fuel_equivalent_g"]) and s["fuel_equivalent_g"] >= 0.0


def test_a_gap_to_a_dp_that_burns_nothing_is_said_undefined_not_divided_by_zero():
    kpi = EnergyKpi(fuel_g=2.0, dp_fuel_g=0.0, dp_fuel_charge_sustaining_g=1.5)
    d = kpi.as_dict()
    assert math.isnan(d["dp_gap_pct"]) and "dp_gap_pct undefined" in d["energy_kpi_message"]
    assert d["fuel_equivalent_g"] == 3.5
    assert EnergyKpi(0.0, 0.0, 1.0).dp_gap_pct == 0.0 and EnergyKpi(0.0, 0.0, 1.0).message == ""


def test_an_empty_start_stop_table_gives_no_negative_dp_fuel(tmp_path):
    text = start_stop_file(tmp_path, "", "").read_text()
    block = "[genset.start_stop]\nstart_fuel_g = 1.3\nmin_on_s = 0.0\nmin_off_s = 0.0\npower_min_kw = 0.0\n"
    assert block in text
    (tmp_path / "car.toml").write_text(text.replace(block, "[genset.start_stop]\n"))
    sc = ps.default_scenario().replace(powertrain=str(tmp_path / "car.toml"), duration_s=60.0)
    s = ps.run(sc).summary
    assert s["dp_fuel_g"] >= 0.0 and s["dp_fuel_charge_sustaining_g"] >= 0.0
    assert s["dp_gap_pct"] >= -0.05 or math.isnan(s["dp_gap_pct"])
    assert s["fuel_equivalent_g"] >= 0.0


def test_an_engine_whose_least_power_is_its_most_is_valued_at_what_its_charge_cost(tmp_path):
    """power_min_kw = power_max_kw from SOC 0.42 (the energy set, SOC_r 0.6, 150 s of UDDS): the DP's priced end
    stopped short of its target and the slope there, carried over the miss, valued the charge above what it cost;
    and the DP had no power below the least, which the plant's engine yields to where the battery cannot take the
    surplus. Before: fuel_equivalent_g -16.8 g with 204.9 g burnt, dp_fuel_g 250.4 g (dp_gap_pct -18.1 %)."""
    car = start_stop_file(tmp_path, "power_min_kw = 0.0", "power_min_kw = 54.74358974358974")
    sc = ps.scenario_from_dict(
        {
            "powertrain": str(car),
            "soc_initial": 0.42,
            "duration_s": 150.0,
            "controller": {"objectives": "energy", "soc_ref": 0.6},
        }
    )
    s = ps.run(sc).summary
    assert s["fuel_g"] > 150.0
    assert s["dp_gap_pct"] >= -0.05, s
    assert 0.0 < s["fuel_equivalent_g"] <= s["fuel_g"] + s["dp_fuel_charge_sustaining_g"]


# --- settings that cannot apply, values that cannot be afforded ------------------------------------------------


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        (
            '[controller.energy]\nenergy_price_g_per_soc = 1e300\n[controller]\nobjectives = "energy"\n',
            "controller.energy.energy_price_g_per_soc: 1e+300 is outside [0, 1e+06]",
        ),
        ('powertrain = "ddp_shev"\nsoc_initial = 0.6\nengine_on_initial = true\n', "engine_on_initial: true"),
        ('[controller]\nengine_onoff = "dp-plan"\n', "controller.engine_onoff: 'dp-plan'"),
    ],
    ids=["price", "engine-on-initial", "dp-plan-always-on"],
)
def test_a_setting_that_cannot_apply_or_be_afforded_is_one_line(scenario, message, tmp_path):
    path = tmp_path / "sc.toml"
    path.write_text(scenario)
    res = cli("run", "-s", path, "--duration", "10", "-o", tmp_path / "run")
    assert res.exit_code == 2 and message in one_line(res)
    assert not (tmp_path / "run").exists()


def test_another_sets_settings_are_kept_but_the_run_says_they_are_ignored(tmp_path):
    """A scenario may carry another objective set's settings (``Scenario.to_dict`` writes them, a sweep over both sets
    shares them), so they are not refused: the run says in one line that it ignores them."""
    path = tmp_path / "sc.toml"
    path.write_text("[controller.energy]\nsoc_floor_weight = 5.0\n")
    res = cli("scenario", "-s", path)
    assert res.exit_code == 0 and "soc_floor_weight = 5.0" in res.stdout
    assert res.stderr.strip() == (
        "warning: controller.energy: the 'energy' objective set's settings are ignored: "
        "controller.objectives is 'paper'"
    )


def test_a_failed_command_leaves_no_output_folder_it_made(tmp_path):
    with pytest.raises(RuntimeError), writing_folder(tmp_path / "a" / "b"):
        assert (tmp_path / "a" / "b").is_dir()
        raise RuntimeError("the run failed")
    assert not (tmp_path / "a").exists()
    (tmp_path / "kept").mkdir()
    with pytest.raises(RuntimeError), writing_folder(tmp_path / "kept"):
        raise RuntimeError("the run failed")
    assert (tmp_path / "kept").is_dir()  # it was there before


def test_nmpc_calibrates_the_energy_price_as_run_does(tmp_path):
    pytest.importorskip("casadi")
    path = tmp_path / "sc.toml"
    path.write_text('[controller]\nobjectives = "energy"\n[controller.energy]\nenergy_price_g_per_soc = 0.0\n')
    res = cli("run", "-s", path, "--controller", "nmpc", "--duration", "4", "-o", tmp_path / "run", "--no-figures")
    assert res.exit_code == 0, res.stderr
    assert (tmp_path / "run" / "summary.json").exists()


# --- nlp-check's options ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("count", "until", "field"),
    [(-1, None, "count"), (0, None, "count"), (10**10, None, "count"), (5, -5, "until"), (5, 0, "until")],
)
def test_nlp_check_counts_and_windows_it_cannot_hold_are_one_line(count, until, field):
    speed = ps.prepare_cycle(ps.default_scenario()).speed_mps
    with pytest.raises(ConfigError, match=f"^{field}: "):
        check_times(speed, count, until)
    args = ["nlp-check", "--count", count, "--duration", "60"] + (["--until", until] if until is not None else [])
    res = cli(*args)
    assert res.exit_code == 2 and one_line(res).startswith(f"error: {field}: ")


def test_nlp_check_states_lie_within_the_window():
    speed = ps.prepare_cycle(ps.default_scenario()).speed_mps
    assert all(0 <= t < 3 for t in check_times(speed, 2, until=3))


# --- FASTSim files -----------------------------------------------------------------------------------------------


def imported_toml(data: dict, source: str = "v.yaml", **opts) -> dict:
    return tomllib.loads(fastsim_to_powertrain(data, source, b"", FastsimImportOptions(**opts)).toml)


@pytest.mark.parametrize(
    ("edits", "message"),
    [
        (dict(chassis__num_wheels=3.5), "chassis.num_wheels: must be a whole number of wheels, got 3.5"),
        (dict(mass_kilograms=1e300), "mass_kilograms: 1e+300 is outside (0, 100000]"),
        (dict(min_on=1e9), "pt_cntrl.fc_min_time_on_seconds: 1000000000.0 is outside [0, 3600]"),
        (dict(name={"a": 1}), "name: must be text, got {'a': 1}"),
    ],
    ids=["wheels", "mass", "min-on", "name-mapping"],
)
def test_a_fastsim_value_that_cannot_be_a_vehicle_is_refused(edits, message):
    data = _with_min_on(edits["min_on"]) if "min_on" in edits else small(**edits)
    with pytest.raises(ConfigError, match="^fastsim v.yaml: ") as caught:
        imported_toml(data)
    assert message in str(caught.value) and str(caught.value).count("fastsim v.yaml") == 1


def _with_min_on(value: float) -> dict:
    data = small()
    parts = next(iter(data["pt_type"].values()))
    for rule in parts["pt_cntrl"].values():
        rule["fc_min_time_on_seconds"] = value
    return data


def test_a_missing_field_names_its_source_once():
    data = small()
    del data["mass_kilograms"]
    with pytest.raises(ConfigError) as caught:
        imported_toml(data)
    assert str(caught.value) == "fastsim v.yaml: mass_kilograms: missing"


def test_a_generator_efficiency_of_almost_nothing_is_refused(tmp_path):
    res = cli("powertrain", "import-fastsim", SMALL, "--generator-efficiency", "1e-300", "-o", tmp_path / "x.toml")
    assert res.exit_code == 2 and "generator_efficiency: 1e-300 is outside [0.1, 1]" in one_line(res)
    assert not (tmp_path / "x.toml").exists()


def test_a_dangling_link_as_out_is_not_replaced(tmp_path):
    link = tmp_path / "x.toml"
    link.symlink_to(tmp_path / "nowhere.toml")
    res = cli("powertrain", "import-fastsim", SMALL, "-o", link)
    assert res.exit_code == 2 and "exists" in one_line(res)
    assert link.is_symlink() and not (tmp_path / "nowhere.toml").exists()


HOSTILE_TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=40)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=HOSTILE_TEXT, version=HOSTILE_TEXT, stem=HOSTILE_TEXT)
def test_the_writer_escapes_every_string_it_copies(name, version, stem):
    """Whatever the vehicle's name, version text and file name, the file written reads back to the same values."""
    source = f"{stem}.yaml"
    doc = imported_toml(small(name=name, min_fastsim_version=version), source=source)
    assert doc["description"] == f"{name} (FASTSim) as a series hybrid"
    assert doc["provenance"]["source"] == source
    assert doc["provenance"]["fastsim_version"].endswith(f"(the file asks >= {version})")
    assert doc["name"].startswith("fastsim") and doc["name"].isascii()


@pytest.mark.parametrize("name", ['pri"us', "back\\slash", "new\nline", 'Evil" # '])
def test_hostile_names_import_through_the_command(name, tmp_path):
    path = tmp_path / f"{name.replace(chr(10), '_')}.yaml"
    path.write_text(yaml.safe_dump(small(name=name)))
    res = cli("powertrain", "import-fastsim", path, "-o", tmp_path / "x.toml")
    assert res.exit_code == 0, res.stderr
    assert tomllib.loads((tmp_path / "x.toml").read_text())["description"].startswith(name)


def test_an_alias_bomb_is_refused_quickly(tmp_path):
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\nname: *a8\npt_type: *a8\n")
    with pytest.raises(ConfigError, match="aliases expand to more than"):
        read_fastsim_yaml(path)


def test_deep_nesting_is_refused_without_recursion(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("name: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match="nested deeper than 64 levels"):
        read_fastsim_yaml(path)


def test_a_file_above_the_size_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    monkeypatch.setattr(fastsim_import, "YAML_MAX_BYTES", 100)
    path = tmp_path / "big.yaml"
    path.write_text("name: " + "x" * 200 + "\n")
    with pytest.raises(ConfigError, match="above the limit of 100"):
        read_fastsim_yaml(path)
    assert os.path.getsize(path) > 100 and np.isfinite(fastsim_import.YAML_MAX_BYTES)
