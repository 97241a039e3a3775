"""BLAST-Lite's ageing of a run's daily duty (``simulation.blast_ageing``), checked against BLAST-Lite called
directly in its own environment (``make setup-life``, which ``make test`` and ``.ci/run`` install)."""

from __future__ import annotations

import dataclasses
import html
import json
import re
import subprocess
import textwrap

import numpy as np
import pandas as pd
import pytest

from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery_ageing import BlastAgeing
from pareto_shev.model.files.powertrain_file import load_powertrain, shipped_path
from pareto_shev.simulation.blast_ageing import BlastError, blast_ageing, blast_python, daily_duty


def _blast() -> str:
    try:
        return str(blast_python())
    except BlastError as exc:
        pytest.skip(str(exc))


def _trip(n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n, dtype=float)
    return t, 0.6 + 0.04 * np.sin(t / 37.0) - 0.005 * t / n


def test_the_daily_duty_is_the_trips_evenly_spaced_with_rests_at_their_final_soc():
    t, soc = _trip()
    duty = daily_duty(t + 100.0, soc, BlastAgeing(trips_per_day=3, ambient_temperature_c=31.0))
    assert np.all(np.diff(duty.time_s) > 0) and duty.time_s.iloc[0] == 0.0 and duty.time_s.iloc[-1] == 86400.0
    for j in range(3):
        trip = duty[(duty.time_s >= j * 28800.0) & (duty.time_s < j * 28800.0 + 600.0)]
        np.testing.assert_array_equal(trip.soc.to_numpy(), soc)
        rest = duty[duty.time_s == (j + 1) * 28800.0 - 1.0]
        assert rest.soc.item() == soc[-1]
    assert duty.soc.iloc[-1] == soc[0] and (duty.temperature_c == 31.0).all()
    assert len(duty) == 3 * (600 + 1) + 1


def test_trips_that_do_not_fit_in_a_day_are_refused():
    t = np.arange(0.0, 43200.0)
    with pytest.raises(ConfigError, match=r"battery.life.trips_per_day: 2 trips of 43199 s do not fit"):
        daily_duty(t, np.full(t.size, 0.6), BlastAgeing(trips_per_day=2))


def _paper_with(tmp_path, **fields):
    """The shipped paper powertrain file with its ``[battery.life]`` ageing fields replaced."""
    text = shipped_path("paper").read_text()
    for name, value in fields.items():
        text, n = re.subn(rf"(?m)^{name} = .*$", f"{name} = {value}", text)
        assert n == 1, name
    path = tmp_path / "pt.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"ageing_model": '"blast:NoSuchCell"'}, r"\[battery.life\] ageing_model: no BLAST-Lite cell model"),
        ({"ageing_model": '"Lfp_Gr_250AhPrismatic"'}, r"\[battery.life\] ageing_model: must be 'blast:"),
        ({"trips_per_day": "0"}, r"\[battery.life\] trips_per_day: must be a whole number >= 1, got 0"),
        ({"ambient_temperature_c": "nan"}, r"\[battery.life\] ambient_temperature_c: must be a finite number"),
        ({"ageing_years": "0"}, r"\[battery.life\] ageing_years: 0 is outside \(0"),
    ],
)
def test_a_bad_ageing_field_is_one_line_naming_the_file_and_the_field(tmp_path, fields, message):
    with pytest.raises(ConfigError, match=r"^powertrain .*pt.toml: " + message):
        load_powertrain(_paper_with(tmp_path, **fields))


def test_a_file_names_its_blast_cell_and_duty_and_the_severity_model_keeps_its_own_fields(tmp_path):
    path = _paper_with(
        tmp_path,
        ageing_model='"blast:Lfp_Gr_250AhPrismatic"',
        trips_per_day="4",
        ageing_years="8.0",
        temperature_k="300.0",
    )
    pt = load_powertrain(path)
    assert pt.battery_ageing == BlastAgeing(cell="Lfp_Gr_250AhPrismatic", trips_per_day=4, years=8.0)
    assert pt.battery_life.temperature_k == 300.0
    assert load_powertrain("paper").battery_ageing == BlastAgeing()


DIRECT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from blast import models
    req = json.load(sys.stdin)
    out = []
    for duty in req["duties"]:
        cell = getattr(models, req["cell"])()
        t, s, c = (np.asarray(duty[k], float) for k in ("time_s", "soc", "temperature_c"))
        days = req["days"]
        if req["constant"]:
            cell.simulate_battery_life({"Time_s": t, "SOC": s, "Temperature_C": c},
                                       threshold_time=(days - 0.5) / 365, is_constant_input=True)
        else:
            tt = np.concatenate([t] + [t[1:] + 86400.0 * d for d in range(1, days)])
            cell.simulate_battery_life({"Time_s": tt, "SOC": np.concatenate([s] + [s[1:]] * (days - 1)),
                                        "Temperature_C": np.concatenate([c] + [c[1:]] * (days - 1))})
        out.append(float(np.interp(days, cell.stressors["t_days"], cell.outputs["q"])))
    json.dump(out, sys.stdout)
    """
)


def _direct(python: str, cell: str, duties: list[pd.DataFrame], days: int, constant: bool) -> list[float]:
    """Remaining capacity [-] from BLAST-Lite's own ``simulate_battery_life``, written here apart from the worker."""
    req = {
        "cell": cell,
        "days": days,
        "constant": constant,
        "duties": [{k: d[k].tolist() for k in ("time_s", "soc", "temperature_c")} for d in duties],
    }
    proc = subprocess.run([python, "-c", DIRECT], input=json.dumps(req), capture_output=True, text=True, check=True)
    return json.loads(proc.stdout)


@pytest.mark.parametrize(
    "cell", ["Lfp_Gr_SonyMurata3Ah_Battery", pytest.param("Lfp_Gr_250AhPrismatic", marks=pytest.mark.slow)]
)
def test_the_figures_are_blast_lites_own_on_the_same_duty(cell):
    python = _blast()
    t, soc = _trip(1200)
    ageing = BlastAgeing(cell=cell, trips_per_day=2, years=1.0)
    duties = [daily_duty(t, soc, ageing), daily_duty(t, 0.5 + 0.5 * (soc - 0.6), ageing)]
    fast = blast_ageing(ageing, duties)
    same = _direct(python, cell, duties, 365, constant=True)
    every_day = _direct(python, cell, duties, 365, constant=False)
    for f, q_same, q_daily in zip(fast, same, every_day, strict=True):
        assert f.capacity_remaining_pct == pytest.approx(100.0 * q_same, abs=1e-9)
        assert 100.0 - f.capacity_remaining_pct == pytest.approx(f.calendar_loss_pct + f.cycling_loss_pct, abs=1e-9)
        # the repeated duty against every day written out: BLAST-Lite's two paths (docs/battery-life.md)
        assert f.capacity_remaining_pct == pytest.approx(100.0 * q_daily, abs=0.03)
    daily = blast_ageing(ageing, duties, mode="daily")
    for d, q_daily in zip(daily, every_day, strict=True):
        assert d.capacity_remaining_pct == pytest.approx(100.0 * q_daily, abs=1e-9)


def test_a_duty_at_constant_soc_ages_by_the_calendar_alone():
    _blast()
    t = np.arange(0.0, 900.0)
    ageing = BlastAgeing(years=3.0, ambient_temperature_c=35.0)
    (f,) = blast_ageing(ageing, [daily_duty(t, np.full(t.size, 0.55), ageing)])
    assert f.cycling_loss_pct <= 1e-8 and f.calendar_loss_pct > 0.5  # BLAST-Lite starts a break-in loss at 1e-10
    assert f.capacity_remaining_pct == pytest.approx(100.0 - f.calendar_loss_pct, abs=1e-7)
    cool = dataclasses.replace(ageing, ambient_temperature_c=15.0)
    (cooler,) = blast_ageing(cool, [daily_duty(t, np.full(t.size, 0.55), cool)])
    assert cooler.calendar_loss_pct < f.calendar_loss_pct


def test_without_blast_lite_the_error_says_how_to_install_it(monkeypatch, tmp_path):
    monkeypatch.setenv("PARETO_SHEV_BLAST_PYTHON", str(tmp_path / "none"))
    with pytest.raises(BlastError, match=r"^PARETO_SHEV_BLAST_PYTHON: no such file"):
        blast_python()


def test_pareto_shev_life_blast_writes_each_runs_ageing(tmp_path):
    _blast()
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    defn = tmp_path / "s.toml"
    defn.write_text(
        'name = "a"\ncycles = ["udds"]\nduration_s = 60\n[weights]\nsource = "list"\n'
        'triples = [[0.5, 0.5, 0.0], [0.2, 0.8, 0.0]]\n[scenario]\npowertrain = "ddp_shev"\nsoc_initial = 0.6\n'
    )
    out = tmp_path / "res"
    runner = CliRunner()
    assert runner.invoke(app, ["sweep", str(defn), "--out", str(out), "--jobs", "1"]).exit_code == 0
    res = runner.invoke(app, ["life", str(out), "--no-bound", "--blast"])
    assert res.exit_code == 0, res.output
    ageing = pd.read_csv(out / "ageing.csv")
    assert not (out / "life.csv").exists() and len(ageing) == 2
    assert (ageing.ageing_model == "blast:Lfp_Gr_SonyMurata3Ah_Battery").all() and (ageing.ageing_years == 10).all()
    assert ageing.blast_capacity_remaining_pct.between(50.0, 100.0).all()
    total = ageing.blast_calendar_loss_pct + ageing.blast_cycling_loss_pct
    np.testing.assert_allclose(100.0 - ageing.blast_capacity_remaining_pct, total, atol=1e-9)
    from pareto_shev.report.answer import pick_row
    from pareto_shev.report.html_report import answer_tables, build_report, with_ageing
    from pareto_shev.report.sweep_figures import front_views as _views
    from pareto_shev.studies.results_dir import ResultsDir

    page = build_report(out, tmp_path / "rep").read_text()
    rd = ResultsDir(out)
    (view,) = _views(with_ageing(rd), rd.group_labels())
    pick = pick_row(view)
    assert pick is not None
    row = ageing.set_index("run_id").loc[pick.run_id]
    assert (
        f"leaves {row.blast_capacity_remaining_pct:.1f} % of the capacity after 10 years" in page
        and f"{row.blast_calendar_loss_pct:.1f} % lost to the calendar" in page
    )
    assert (ageing.blast_duty_dod < 0.8).all() and ageing.blast_outside_data.str.startswith("dod ").all()
    assert f"outside the cell model's data ({row.blast_outside_data})" in html.unescape(page)
    ((_, table),) = answer_tables(out)
    cells = table.loc[table.run_id == pick.run_id, "BLAST-Lite capacity left [%]"]
    assert len(cells) >= 1 and (cells == row.blast_capacity_remaining_pct).all()
    missing = runner.invoke(app, ["life", str(out), "--no-bound", "--blast"], env={"PARETO_SHEV_BLAST_PYTHON": "/no"})
    assert missing.exit_code == 1 and missing.output.strip().endswith("no such file '/no'")
