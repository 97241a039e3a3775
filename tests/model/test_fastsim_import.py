"""Reading a FASTSim vehicle file as a series hybrid, without the fastsim package: a small hybrid written in
FASTSim 3's layout (tests/data/fastsim_small_hybrid.yaml), each number traced to its field, bad files refused in
one line naming the field (the cross-check against FASTSim itself: test_fastsim_crosscheck.py)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.errors import ConfigError
from pareto_shev.model.files.fastsim_import import (
    FASTSIM_AIR_DENSITY_KG_PER_M3,
    FastsimImportOptions,
    fastsim_to_powertrain,
)
from pareto_shev.model.files.fastsim_writer import import_fastsim
from pareto_shev.model.files.powertrain_file import load_powertrain, powertrain_from_data

SMALL = Path(__file__).parents[1] / "data" / "fastsim_small_hybrid.yaml"


def small(**edits) -> dict:
    data = yaml.safe_load(SMALL.read_text())
    for path, value in edits.items():
        node = data
        *head, last = path.split("__")
        for part in head:
            node = node[part]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return data


def imported(data: dict, opts: FastsimImportOptions | None = None):
    result = fastsim_to_powertrain(data, "small.yaml", b"raw", opts)
    return powertrain_from_data(tomllib.loads(result.toml), Path("small.toml")), result


def test_every_number_comes_from_its_field():
    pt, result = imported(small())
    rl = pt.road_load
    assert rl.mass_kg == 1500.0
    assert rl.drag_coeff_n_per_mps2 == pytest.approx(0.5 * FASTSIM_AIR_DENSITY_KG_PER_M3 * 0.3 * 2.2, rel=1e-15)
    assert rl.rolling_coeff == 0.008 and rl.gravity_mps2 == 9.8
    assert rl.rotating_mass_kg == pytest.approx(4 * 0.8 / 0.32**2)
    assert rl.inertial_mass_kg == pytest.approx(1500.0 + 4 * 0.8 / 0.32**2)
    assert pt.driveline_efficiency == 0.97 and pt.aux_load_w == 700.0
    assert pt.adhesion_coeff == pytest.approx(0.8 * 0.6)
    # motor: FASTSim's curve over the fraction of 50 kW; generating at the efficiency of zero power
    m = pt.motor
    assert m.power_max_kw == 50.0
    assert m.electric_kw(20.0) == pytest.approx(20.0 / 0.94)
    assert m.electric_kw(5.0) == pytest.approx(5.0 / 0.9)
    assert m.electric_kw(-20.0) == pytest.approx(-20.0 * 0.85)
    # genset: electric power 0.95 x engine power, fuel = max(engine / eta, idle) / LHV
    g = pt.genset
    lhv_j_per_g = 33.7 * 3.6e6 / 3.785 / 0.75 / 1000.0
    assert g.power_max_kw == pytest.approx(57.0)
    assert g.fuel_gps(0.2 * 60 * 0.95) == pytest.approx(0.2 * 60000 / 0.37 / lhv_j_per_g)
    assert g.fuel_gps(0.0) == pytest.approx(2000.0 / lhv_j_per_g)
    assert pt.engine.min_on_s == 8.0 and pt.engine.start_fuel_g == 1.3
    # battery: a constant OCV, and the resistance that loses FASTSim's 2 % at 5 C
    b = pt.battery.params
    q = 3.6e6 / 250.0 / 3600.0
    assert b.capacity_ah == pytest.approx(q)
    i = 5.0 * q
    assert 1.0 - i * b.resistance_ohm / b.open_circuit_voltage_v == pytest.approx(0.98)
    assert b.power_at_current_kw(b.current_max_a) == pytest.approx(40.0)
    assert (b.soc_min, b.soc_max) == (0.3, 0.9)
    assert "rule-based powertrain controller" in result.warning


def test_the_mirrored_option_and_the_other_options_reach_the_file():
    opts = FastsimImportOptions(
        generating="mirrored",
        generator_efficiency=0.9,
        c_rate=2.0,
        pack_voltage_v=300.0,
        start_fuel_g=0.5,
        idle_fuel_w=5000.0,
    )
    pt, _ = imported(small(), opts)
    assert pt.motor.electric_kw(-20.0) == pytest.approx(-20.0 * 0.94)  # at |P|
    assert pt.genset.power_max_kw == pytest.approx(54.0)
    b = pt.battery.params
    assert b.open_circuit_voltage_v == 300.0
    assert 1.0 - 2.0 * b.capacity_ah * b.resistance_ohm / 300.0 == pytest.approx(0.98)
    assert pt.engine.start_fuel_g == 0.5
    lhv_j_per_g = 33.7 * 3.6e6 / 3.785 / 0.75 / 1000.0
    assert pt.genset.fuel_gps(0.0) == pytest.approx(5000.0 / lhv_j_per_g)  # FASTSim's rule: max(P / eta, idle)
    _, result = imported(small(pt_type__HEV__fc__pwr_idle_fuel_watts=0.0))
    assert "burns nothing" in result.warning


def test_a_placeholder_battery_limit_becomes_the_motors_rated_electric_power():
    pt, result = imported(small(pt_type__HEV__res__pwr_out_max_watts=1.0e6))
    b = pt.battery.params
    assert b.power_at_current_kw(b.current_max_a) == pytest.approx(50.0 / 0.92)
    assert "placeholder" in result.warning


def test_the_convex_hull_is_what_the_qp_sees_and_the_table_what_the_plant_burns():
    pt, _ = imported(small())
    g = pt.genset
    hull = g.convex_hull
    assert hull is not g  # the engine's efficiency rises from 10 % at no load: not convex
    x = np.linspace(0.0, g.power_max_kw, 2001)
    assert np.all(hull.fuel_gps(x) <= g.fuel_gps(x) + 1e-12)  # below the table everywhere
    slopes = np.diff(hull.fuel.y) / np.diff(hull.fuel.x)
    assert np.all(np.diff(slopes) >= -1e-12)  # convex
    for p, f in zip(hull.fuel.x, hull.fuel.y):  # on the table at its vertices
        assert g.fuel_gps(p) == pytest.approx(f)
    assert g.hull_gap_gps == pytest.approx(float(np.max(np.asarray(g.fuel.y) - hull.fuel_gps(np.asarray(g.fuel.x)))))
    assert g.hull_gap_gps > 0.05


BAD = {
    "missing field": (dict(chassis__drag_coef=None), "chassis.drag_coef: missing"),
    "missing mass": (dict(mass_kilograms=None), "mass_kilograms: missing"),
    "axis not increasing": (
        dict(pt_type__HEV__em__eff_interp_achieved__data__grid=[[0.0, 0.4, 0.1, 1.0]]),
        "eff_interp_achieved.data.grid: row 3: must increase strictly",
    ),
    "efficiency zero": (
        dict(pt_type__HEV__fc__eff_interp_from_pwr_out__data__values=[0.0, 0.25, 0.33, 0.37, 0.36, 0.34, 0.31]),
        "eff_interp_from_pwr_out.data.values: row 1: efficiency 0.0 is outside (0, 1]",
    ),
    "efficiency above one": (
        dict(pt_type__HEV__em__eff_interp_achieved__data__values=[0.85, 1.2, 0.94, 0.92]),
        "eff_interp_achieved.data.values: row 2: efficiency 1.2 is outside (0, 1]",
    ),
    "text for a number": (dict(chassis__wheel_rr_coef="low"), "chassis.wheel_rr_coef: must be a number, got 'low'"),
    "no engine": (dict(pt_type__HEV__fc=None), "has no engine (fuel converter, fc)"),
    "battery efficiency form": (
        dict(pt_type__HEV__res__eff_interp={"SOCTemperature": {}}),
        "pt_type.HEV.res.eff_interp: 'SOCTemperature' is not read",
    ),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_a_bad_fastsim_file_is_one_line_naming_the_field(case, tmp_path):
    edits, message = BAD[case]
    with pytest.raises(ConfigError, match="^fastsim .*" + message.replace("(", r"\(").replace(")", r"\)")):
        imported(small(**edits))
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(small(**edits)))
    out = CliRunner().invoke(app, ["powertrain", "import-fastsim", str(path), "--out", str(tmp_path / "x.toml")])
    assert out.exit_code == 2
    assert out.stderr.count("\n") == 1 and message.split(":")[-1].strip() in out.stderr
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.parametrize("text", ["pt_type: [unclosed", "just a line of text", "\x00\x01"])
def test_not_yaml_is_one_line(text, tmp_path):
    path = tmp_path / "v.yaml"
    path.write_text(text)
    out = CliRunner().invoke(app, ["powertrain", "import-fastsim", str(path)])
    assert out.exit_code == 2 and out.stderr.startswith("error: fastsim ") and out.stderr.count("\n") == 1


def test_the_file_written_loads_unchanged_and_is_never_overwritten_by_default(tmp_path):
    out = tmp_path / "small.toml"
    path, result = import_fastsim(SMALL, out)
    assert path == out
    text = out.read_text()
    assert "source_sha256" in text and "chassis.drag_coef" in text and "importer option" in text
    pt = load_powertrain(str(out))
    assert pt.aux_load_w == 700.0 and math.isclose(pt.motor.power_max_kw, 50.0)
    with pytest.raises(ConfigError, match="exists"):
        import_fastsim(SMALL, out)
    out.write_text("mine")
    runner = CliRunner()
    res = runner.invoke(app, ["powertrain", "import-fastsim", str(SMALL), "--out", str(out)])
    assert res.exit_code == 2 and out.read_text() == "mine"
    res = runner.invoke(app, ["powertrain", "import-fastsim", str(SMALL), "--out", str(out), "--overwrite"])
    assert res.exit_code == 0 and "warning: FASTSim fields not carried" in res.stderr
    assert load_powertrain(str(out)).road_load.mass_kg == 1500.0


def test_the_imported_file_runs_a_sweep_and_its_report(tmp_path):
    from pareto_shev.report.html_report import build_report
    from pareto_shev.studies.sweep import SweepRunner
    from pareto_shev.studies.sweep_definition import sweep_from_dict

    path, _ = import_fastsim(SMALL, tmp_path / "small.toml")
    spec = sweep_from_dict(
        {
            "name": "fastsim_small",
            "cycles": ["udds"],
            "duration_s": 60,
            "scenario": {
                "powertrain": str(path),
                "soc_initial": 0.6,
                "controller": {"soc_ref": 0.6, "objectives": "energy"},
            },
            "weights": {"source": "list", "triples": [[0.5, 0.5, 0.0], [0.2, 0.8, 0.0]]},
        }
    )
    SweepRunner(spec, tmp_path / "out", jobs=1).run()
    import pandas as pd

    table = pd.read_csv(tmp_path / "out" / "results.csv")
    assert (table.status == "ok").all() and len(table) == 2
    assert np.allclose(table.aux_energy_kj, 0.7 * 60)
    assert table.dp_gap_pct.notna().all()
    index = build_report(tmp_path / "out", tmp_path / "rep")
    assert "small" in index.read_text()
