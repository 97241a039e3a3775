"""Powertrain files: the shipped ones load, and bad input is one line naming the file, the table and the
row or field, exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.errors import ConfigError
from pareto_shev.model.files.powertrain_file import load_powertrain, shipped_path
from pareto_shev.model.scenario_powertrain import powertrain_of

runner = CliRunner()
DDP = shipped_path("ddp_shev")
CSV = DDP.parent / "ddp_shev_motor_efficiency.csv"


@pytest.fixture
def copy(tmp_path) -> Path:
    shutil.copy(DDP, tmp_path / "car.toml")
    shutil.copy(CSV, tmp_path)
    return tmp_path / "car.toml"


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new))


def error_of(path: Path) -> str:
    r = runner.invoke(
        app, ["run", "--powertrain", str(path), "--duration", "5", "--no-figures", "--out", str(path.parent / "out")]
    )
    assert r.exit_code == 2, r.output
    lines = [x for x in r.stderr.splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in r.output
    return lines[0]


def test_the_shipped_ddp_shev_is_the_source_data():
    pt = load_powertrain("ddp_shev")
    assert pt.mass_kg == 1200 and pt.road_load.f2_n_per_mps2 == 0.3664 and pt.motor_brake_share == 0.7
    assert pt.wheel_radius_m == 0.3 and pt.final_drive_ratio == 4.2
    assert pt.motor.torque_max_nm == 300 and pt.motor.power_max_kw == 85
    assert len(pt.motor.efficiency.x) == 14 and len(pt.motor.efficiency.y) == 11
    assert pt.genset.power_max_kw == pytest.approx(54.74358974) and pt.battery.capacity_ah == 21.6
    assert (DDP.parent / "LICENSE-ddp-shev.txt").read_text().startswith("MIT License")


def test_a_file_powertrain_in_a_scenario_and_its_limits(copy):
    sc = scenario_from_dict({"powertrain": str(copy), "soc_initial": 0.6})
    assert powertrain_of(sc).name == "ddp_shev"
    with pytest.raises(ConfigError, match=r"soc_initial: must lie within ddp_shev's SOC window \[0.4, 0.8\]"):
        powertrain_of(scenario_from_dict({"powertrain": str(copy), "soc_initial": 0.35}))
    with pytest.raises(ConfigError, match="vehicle: the .vehicle., .engine. and .battery. tables describe the paper"):
        scenario_from_dict({"powertrain": "ddp_shev", "vehicle": {"mass_kg": 1500.0}})
    with pytest.raises(ConfigError, match="neither a shipped powertrain"):
        powertrain_of(scenario_from_dict({"powertrain": "no_such_car"}))


CASES = {
    "axis not increasing": (
        lambda p: edit(p.parent / CSV.name, "0.0,0.52", "999.0,0.52"),
        "[motor] efficiency_file",
        "row 3: the axis must increase strictly",
    ),
    "torque axis not increasing": (
        lambda p: edit(p.parent / CSV.name, "speed_radps,0,30,", "speed_radps,0,0,"),
        "[motor] efficiency_file",
        "column 3: the axis must increase strictly",
    ),
    "nan in a table": (lambda p: edit(p, "3.23740854764228,", "nan,"), "[battery] cell_ocv_v", "row 1"),
    "efficiency above 1": (
        lambda p: edit(p.parent / CSV.name, "0.0,0.52,0.78", "0.0,1.52,0.78"),
        "[motor] efficiency",
        "row 1, column 1: efficiency 1.52 is outside (0, 1]",
    ),
    "fuel curve not convex": (
        lambda p: edit(p, "[0.17999602, 1.685491, 3.17499209]", "[0.18, 3.0, -1.0]"),
        "[genset] coefficients_gps",
        "not convex on its range",
    ),
    "missing table file": (lambda p: (p.parent / CSV.name).unlink(), "[motor] efficiency_file", "table file not found"),
    "negative capacity": (
        lambda p: edit(p, "capacity_ah = 21.6", "capacity_ah = -21.6"),
        "[battery] capacity_ah",
        "-21.6 is outside (0, inf]",
    ),
    "unknown field": (lambda p: edit(p, "f0_n = 76.11", "f0_n = 76.11\nf3 = 1.0"), "[road_load] f3", "unknown field"),
    "unknown model": (
        lambda p: edit(p, 'model = "polynomial"', 'model = "rotary"'),
        "[genset] model",
        "must be one of affine, polynomial, table, engine_map",
    ),
    "missing table": (lambda p: edit(p, "[road_load]", "[road_loadx]"), "", "unknown table"),
    "bad TOML": (lambda p: edit(p, "mass_kg = 1200.0", "mass_kg = = 1200.0"), "", "invalid TOML"),
    "not UTF-8": (lambda p: p.write_bytes(p.read_bytes().replace(b"# ", b"# \xff\xfe ", 1)), "", "not UTF-8 text"),
    "table file a symlink loop": (lambda p: _symlink_loop(p), "[motor] efficiency_file", "cannot be opened"),
    "table file outside the folder": (
        lambda p: edit(p, '"ddp_shev_motor_efficiency.csv"', '"' + "../" * 40 + 'etc/passwd"'),
        "[motor] efficiency_file",
        "is outside the powertrain file's folder",
    ),
    "table file absolute": (
        lambda p: edit(p, '"ddp_shev_motor_efficiency.csv"', '"/proc/self/environ"'),
        "[motor] efficiency_file",
        "is outside the powertrain file's folder",
    ),
    "ocv falls with soc": (
        lambda p: edit(p, "3.32504787988464,", "3.2,"),
        "[battery] ocv_v",
        "row 5: falls with SOC (168.606 V at SOC 0.25, 163.2 V at 0.3)",
    ),
    "soc window outside the table": (
        lambda p: edit(
            p,
            "soc = [0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45,",
            "soc = [0.42, 0.425, 0.43, 0.435, 0.44, 0.445, 0.45, 0.455,",
        ),
        "[battery] soc_min",
        "is not inside the ocv_v table's SOC range [0.42",
    ),
    "cells_series not whole": (
        lambda p: edit(p, "cells_series = 51", "cells_series = 51.5"),
        "[battery] cells_series",
        "must be a whole number >= 1, got 51.5",
    ),
    "vehicle field once prefixed": (
        lambda p: edit(p, "driveline_efficiency = 1.0 ", "driveline_efficiency = 1.5 "),
        "[vehicle] driveline_efficiency",
        "driveline_efficiency",
    ),
}


def _symlink_loop(p: Path) -> None:
    (p.parent / "loop_a.csv").symlink_to(p.parent / "loop_b.csv")
    (p.parent / "loop_b.csv").symlink_to(p.parent / "loop_a.csv")
    edit(p, '"ddp_shev_motor_efficiency.csv"', '"loop_a.csv"')


def test_a_missing_column_error_does_not_echo_the_file(copy):
    (copy.parent / "secret.csv").write_text("TOKEN=hunter2,x\n1,2\n")
    text = copy.read_text()
    head, rest = text.split("[genset]", 1)
    genset = '[genset]\nmodel = "table"\ntable_file = "secret.csv"\n\n[battery]'
    copy.write_text(head + genset + rest.split("[battery]", 1)[1])
    line = error_of(copy)
    assert "[genset] table_file" in line and "missing column 'power_kw'" in line and "hunter2" not in line, line


def test_a_bad_powertrain_in_a_sweep_list_is_named_as_the_powertrain(copy):
    from pareto_shev.studies.sweep_definition import sweep_from_dict

    edit(copy, "capacity_ah = 21.6", "capacity_ah = -21.6")
    with pytest.raises(ConfigError) as info:
        sweep_from_dict(
            {"cycles": ["udds"], "duration_s": 10, "scenario": {"powertrain": ["paper", str(copy)], "soc_initial": 0.6}}
        )
    text = str(info.value)
    assert text.startswith(f"sweep.scenario.powertrain = {str(copy)!r}: powertrain {copy}: [battery] capacity_ah")
    assert "cycles" not in text and text.count("powertrain " + str(copy)) == 1


@pytest.mark.parametrize("case", CASES)
def test_bad_powertrain_files_are_one_line_naming_file_table_and_row(copy, case):
    damage, where, what = CASES[case]
    damage(copy)
    line = error_of(copy)
    assert str(copy) in line and where in line and what in line, line
    assert line.count(f"powertrain {copy}:") == 1, line


def test_an_edited_table_file_is_read_again_and_changes_the_run_id(tmp_path):
    """A table in a folder of its own, edited between two loads in one process: the second load has the new
    numbers, and a run of the scenario gets another id (the cached first load is never reused)."""
    from pareto_shev.studies.runner import run_id_for

    (tmp_path / "maps").mkdir()
    shutil.copy(DDP, tmp_path / "car.toml")
    shutil.copy(CSV, tmp_path / "maps" / "eff.csv")
    edit(tmp_path / "car.toml", 'efficiency_file = "ddp_shev_motor_efficiency.csv"', 'efficiency_file = "maps/eff.csv"')
    sc = scenario_from_dict(
        {"powertrain": str(tmp_path / "car.toml"), "soc_initial": 0.6, "controller": {"soc_ref": 0.6}}
    )
    before, id_before = load_powertrain(str(tmp_path / "car.toml")), run_id_for(sc)
    lines = (tmp_path / "maps" / "eff.csv").read_text().splitlines()
    cells = lines[5].split(",")
    cells[5] = str(float(cells[5]) * 0.9)  # one efficiency, 10 % lower
    lines[5] = ",".join(cells)
    (tmp_path / "maps" / "eff.csv").write_text("\n".join(lines) + "\n")
    after, id_after = load_powertrain(str(tmp_path / "car.toml")), run_id_for(sc)
    assert after is not before and after != before
    assert id_after != id_before


SS = shipped_path("ddp_shev_start_stop")
START_STOP_CASES = {
    "negative start fuel": ("start_fuel_g = 1.3", "start_fuel_g = -1.3", "start_fuel_g", "-1.3 is outside [0, inf]"),
    "NaN start fuel": ("start_fuel_g = 1.3", "start_fuel_g = nan", "start_fuel_g", "must be a finite number"),
    "negative min on time": ("min_on_s = 0.0", "min_on_s = -2.0", "min_on_s", "-2.0 is outside [0, inf]"),
    "negative min off time": ("min_off_s = 0.0", "min_off_s = -1.0", "min_off_s", "-1.0 is outside [0, inf]"),
    "least power above the maximum": (
        "power_min_kw = 0.0",
        "power_min_kw = 80.0",
        "power_min_kw",
        "80.0 kW is above the genset's power_max_kw",
    ),
    "unknown key": ("power_min_kw = 0.0", "power_min_kw = 0.0\nwarm_up_s = 3.0", "warm_up_s", "unknown field"),
}


def assert_one_line_error(tmp_path: Path, source: Path, edit_: tuple[str, str], table: str, field: str, what: str):
    """A copy of ``source`` with one edit is refused in one line naming the file, ``table`` and ``field``."""
    shutil.copy(source, tmp_path / "car.toml")
    shutil.copy(CSV, tmp_path)
    edit(tmp_path / "car.toml", *edit_)
    line = error_of(tmp_path / "car.toml")
    assert str(tmp_path / "car.toml") in line and table in line and field in line and what in line, line
    assert line.count("powertrain ") == 1, line


@pytest.mark.parametrize("case", START_STOP_CASES)
def test_bad_start_stop_tables_are_one_line_naming_file_and_field(tmp_path, case):
    old, new, field, what = START_STOP_CASES[case]
    assert_one_line_error(tmp_path, SS, (old, new), "[genset.start_stop]", field, what)


def test_an_engine_rule_is_read_by_its_registered_table(tmp_path, monkeypatch):
    """A rule the registry names is built from its own table under [genset] (as ``[genset.start_stop]`` is); a
    genset that declares two rules is one line naming both tables."""
    import dataclasses

    from pareto_shev.model.components.engine_rules import StartStop
    from pareto_shev.model.files import powertrain_file

    @dataclasses.dataclass(frozen=True)
    class Rested(StartStop):  # a rule of its own table, here with the start-stop rule's behaviour
        pass

    def rested(sec):
        return Rested(start_fuel_g=float(sec.data.pop("start_fuel_g")))

    monkeypatch.setitem(powertrain_file.ENGINE_RULES, "rested", rested)
    shutil.copy(SS, tmp_path / "car.toml")
    shutil.copy(CSV, tmp_path)
    edit(tmp_path / "car.toml", "[genset.start_stop]", "[genset.rested]")
    text = (tmp_path / "car.toml").read_text()
    start = text.index("[genset.rested]")
    block_end = text.find("\n[", start + 1)
    (tmp_path / "car.toml").write_text(text[:start] + "[genset.rested]\nstart_fuel_g = 2.5\n" + text[block_end:])
    pt = load_powertrain(str(tmp_path / "car.toml"))
    assert pt.engine == Rested(start_fuel_g=2.5)
    (tmp_path / "car.toml").write_text(
        (tmp_path / "car.toml").read_text().replace("[genset.rested]", "[genset.start_stop]\n\n[genset.rested]")
    )
    line = error_of(tmp_path / "car.toml")
    assert "[genset.start_stop], [genset.rested]: a genset has at most one engine rule" in line, line
