from __future__ import annotations

import json

import pandas as pd
from typer.testing import CliRunner

from pareto_shev.cli import app

runner = CliRunner()


def test_run_writes_outputs(tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", "--duration", "40", "--weights", "0.5,0.25,0.25", "--out", str(out)])
    assert res.exit_code == 0, res.output
    traj = pd.read_csv(out / "trajectory.csv")
    assert len(traj) == 41
    summary = json.loads((out / "summary.json").read_text())
    assert summary["weights"]["alpha1"] == 0.5
    assert summary["scenario"]["duration_s"] == 40
    for name in ("fig3_states", "fig4_powers", "fig5_battery_fuel"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_scenario_file_and_bad_inputs(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = -5\n")
    res = runner.invoke(app, ["run", "--scenario", str(bad), "--out", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert "vehicle.mass_kg" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["run", "--weights", "0,0,0"])
    assert res.exit_code == 2 and "weights" in res.output
    res = runner.invoke(app, ["run", "--cycle", str(tmp_path / "missing.csv")])
    assert res.exit_code == 2 and "cycle" in res.output


def test_help_everywhere():
    assert runner.invoke(app, ["--help"]).exit_code == 0
    assert "--weights" in runner.invoke(app, ["run", "--help"]).output
