"""Battery life (``model.components.battery_life``): Wang et al.'s law at hand-computed points, a run's life columns
against the formula computed here from its trajectory, and bad ``[battery.life]`` tables as one line, exit 2."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import pareto_shev as ps
from pareto_shev.model.components.battery_life import SeverityLife
from pareto_shev.model.files.powertrain_file import load_powertrain, shipped_path
from tests.model.test_powertrain_file import CSV, assert_one_line_error, edit

R, T = 8.314, 298.15


def wang_gamma_ah(b: float, c: float, temperature_k: float = T) -> float:
    """Gamma(c) = (20 / (B exp((-31700 + 370.3 c) / (R T))))^(1 / 0.55), written out."""
    return (20.0 / (b * math.exp((-31700.0 + 370.3 * c) / (R * temperature_k)))) ** (1.0 / 0.55)


@pytest.mark.parametrize(
    ("rate", "b"),
    [
        (0.25, 31630.0),  # below the first point: B(0.5)
        (1.0, 31630.0 + (21681.0 - 31630.0) * (0.5 / 1.5)),
        (4.0, 21681.0 + (12934.0 - 21681.0) * (2.0 / 4.0)),
        (8.0, 12934.0 + (15512.0 - 12934.0) * (2.0 / 4.0)),
        (12.0, 15512.0),  # above the last point: B(10)
    ],
)
def test_one_hour_at_a_constant_rate_uses_the_hours_ah_over_gamma(rate, b):
    life = SeverityLife()
    capacity_ah = 21.6
    current = rate * capacity_ah
    steps = 3600
    used = life.life_used(np.full(steps, current), np.ones(steps), capacity_ah)
    cell_ah = rate * 2.2  # one hour at rate c moves c Q_ref Ah of the reference cell
    assert used == pytest.approx(cell_ah / wang_gamma_ah(b, rate), rel=1e-12)
    # charge wears as discharge
    assert life.life_used(np.full(steps, -current), np.ones(steps), capacity_ah) == pytest.approx(used, rel=1e-15)


def test_wangs_cycle_count_at_one_c_is_in_the_papers_range():
    """At 1C and 25 C a 2.2 Ah cell reaches 20 % loss after Gamma(1) Ah: Wang et al. report thousands of full
    cycles (2 x 2.2 Ah each) at moderate rates."""
    gamma = float(SeverityLife().life_ah(1.0))
    assert gamma == pytest.approx(wang_gamma_ah(31630.0 + (21681.0 - 31630.0) / 3.0, 1.0), rel=1e-12)
    assert 2000 < gamma / 4.4 < 10000


def test_a_hotter_cell_wears_faster_and_the_temperature_is_a_field():
    cold, hot = SeverityLife(temperature_k=288.15), SeverityLife(temperature_k=318.15)
    i, dt = np.full(100, 50.0), np.ones(100)
    assert hot.life_used(i, dt, 21.6) > SeverityLife().life_used(i, dt, 21.6) > cold.life_used(i, dt, 21.6)


def independent_life_ppm(traj, capacity_ah: float) -> float:
    """The issue's F from a trajectory's columns, a plain loop."""
    rates, bs = (0.5, 2.0, 6.0, 10.0), (31630.0, 21681.0, 12934.0, 15512.0)
    total = 0.0
    times, amps = traj["time_s"].tolist(), traj["battery_current_a"].tolist()
    for k in range(len(traj) - 1):
        i, dt = abs(amps[k]), times[k + 1] - times[k]
        c = i / capacity_ah
        if c <= rates[0]:
            b = bs[0]
        elif c >= rates[-1]:
            b = bs[-1]
        else:
            j = next(j for j in range(len(rates) - 1) if rates[j] <= c <= rates[j + 1])
            b = bs[j] + (bs[j + 1] - bs[j]) * (c - rates[j]) / (rates[j + 1] - rates[j])
        total += (i * dt / 3600.0) * (2.2 / capacity_ah) / wang_gamma_ah(b, c)
    return 1e6 * total


@pytest.mark.parametrize(("powertrain", "capacity_ah"), [("paper", 23.4), ("ddp_shev", 21.6)])
def test_a_runs_life_columns_are_the_formula_on_its_trajectory(powertrain, capacity_ah):
    sc = ps.default_scenario().replace(duration_s=150, powertrain=powertrain)
    result = ps.run(sc, energy_kpi=False)
    s, traj = result.summary, result.trajectory
    expected = independent_life_ppm(traj, capacity_ah)
    assert expected > 0
    assert s["battery_life_used_ppm"] == pytest.approx(expected, rel=1e-3)
    km = (traj["position_m"].iloc[-1] - traj["position_m"].iloc[0]) / 1000.0
    assert s["battery_life_km"] == pytest.approx(km / (expected * 1e-6), rel=1e-3)


def test_the_shipped_files_name_wangs_law_and_a_file_without_a_table_gets_it():
    for name in ("paper", "ddp_shev", "ddp_shev_start_stop"):
        assert "[battery.life]" in shipped_path(name).read_text()
        assert load_powertrain(name).battery_life == SeverityLife()


def test_a_life_table_with_its_own_numbers_changes_the_life(tmp_path):
    shutil.copy(shipped_path("ddp_shev"), tmp_path / "car.toml")
    shutil.copy(CSV, tmp_path)
    edit(tmp_path / "car.toml", "temperature_k = 298.15", "temperature_k = 318.15")
    pt = load_powertrain(str(tmp_path / "car.toml"))
    assert pt.battery_life == SeverityLife(temperature_k=318.15)


LIFE_CASES = {
    "zero temperature": (
        "temperature_k = 298.15",
        "temperature_k = 0.0",
        "temperature_k",
        "0.0 is outside (0, inf]",
    ),
    "NaN temperature": ("temperature_k = 298.15", "temperature_k = nan", "temperature_k", "must be a finite number"),
    "unknown model": ('model = "severity"', 'model = "arrhenius"', "model", "must be one of severity"),
    "rates not increasing": (
        "rate_points_per_h = [0.5, 2.0, 6.0, 10.0]",
        "rate_points_per_h = [0.5, 6.0, 2.0, 10.0]",
        "rate_points_per_h",
        "must increase",
    ),
    "B points short": (
        "b_factor = [31630.0, 21681.0, 12934.0, 15512.0]",
        "b_factor = [31630.0, 21681.0]",
        "b_factor",
        "needs one value per rate_points_per_h",
    ),
    "unknown field": ("ah_exponent = 0.55", "ah_exponent = 0.55\ndepth = 0.8", "depth", "unknown field"),
}


@pytest.mark.parametrize("case", LIFE_CASES)
def test_bad_life_tables_are_one_line_naming_file_and_field(tmp_path, case):
    old, new, field, what = LIFE_CASES[case]
    assert_one_line_error(tmp_path, shipped_path("ddp_shev"), (old, new), "[battery.life]", field, what)
