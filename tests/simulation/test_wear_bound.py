"""The DP with a wear price and the Lagrangian bound on a run's fuel at its wear (``simulation.wear_bound``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pareto_shev as ps
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.wear_bound import wear_bound


def _scenario(price: float, powertrain: str = "ddp_shev", duration: float = 150):
    return scenario_from_dict(
        {
            "powertrain": powertrain,
            "duration_s": duration,
            "soc_initial": 0.6,
            "weights": [0.2, 0.8, 0.0],
            "controller": {"objectives": "energy", "soc_ref": 0.6, "energy": {"wear_price_g_per_ppm": price}},
        }
    )


def test_at_a_prohibitive_wear_price_the_dp_leaves_the_battery_at_rest():
    """A closed-form case: with wear priced far above fuel, the optimum from SOC 0.6 back to 0.6 is the engine
    following the demand (no current, no wear), and its cost is that path's fuel."""
    case = resolve_case(_scenario(0.0))
    demand = np.array([3.0, 12.5, 7.25, 20.0, 1.0, 0.5])  # within (0, P_max): the engine can meet each alone
    settings = DpSettings(soc_points=401, engine_points=21, soc_final=0.6, wear_price_g_per_life=1e12)
    policy = dp_backward(case, demand, settings)
    cost, end = policy.forward(demand, 0.6)
    expected = float(np.sum(case.powertrain.genset.fuel_gps(demand)) * case.scenario.controller.dt_s)
    assert end == pytest.approx(0.6, abs=1e-12)
    assert cost == pytest.approx(expected, rel=1e-12)
    # and without the price the same DP may use the battery: it finds no more fuel than the resting path
    plain, _ = dp_backward(case, demand, dataclasses.replace(settings, wear_price_g_per_life=0.0)).forward(demand, 0.6)
    assert plain <= expected + 1e-9


def test_the_ramped_dp_refuses_a_wear_price():
    sc = _scenario(0.0).replace(powertrain_fields=(("genset.response.ramp_lag_s", 6.1),))
    with pytest.raises(ConfigError, match=r"dp.wear_price_g_per_life: the DP of a genset with a \[genset.response\]"):
        dp_backward(resolve_case(sc), np.array([5.0, 5.0]), DpSettings(soc_final=0.6, wear_price_g_per_life=1e6))


@pytest.mark.parametrize("price", [pytest.param(0.0, marks=pytest.mark.slow), 1.0, 3.0])
def test_a_runs_fuel_is_not_below_the_dp_bound_at_its_wear(price):
    """fuel >= max_lambda (J*_lambda - lambda W) on the run's own trace, to the DP's resolution; for a run that
    spares its battery the bound is above the fuel-only DP's (the price makes it tighter)."""
    sc = _scenario(price)
    result = ps.run(sc)
    bound = wear_bound(sc, result.trajectory, prices=(1.0, 3.0))
    assert bound.fuel_g == pytest.approx(result.summary["fuel_g"], rel=1e-12)
    assert bound.wear_ppm == pytest.approx(result.summary["battery_life_used_ppm"], rel=1e-12)
    assert bound.per_price[0.0] == pytest.approx(result.summary["dp_fuel_g"], rel=1e-12)
    assert bound.above_bound_pct >= -0.1, bound
    if price > 0:
        assert bound.bound_g > result.summary["dp_fuel_g"] + 1.0, bound


@pytest.mark.slow
def test_pareto_shev_life_writes_the_bound_of_every_run_and_the_report_draws_it(tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    defn = tmp_path / "s.toml"
    defn.write_text(
        'name = "w"\ncycles = ["udds"]\nduration_s = 60\n[weights]\nsource = "list"\n'
        "triples = [[0.5, 0.5, 0.0], [0.2, 0.8, 0.0]]\n[scenario]\n"
        'powertrain = ["ddp_shev", "ddp_shev_start_stop"]\nsoc_initial = 0.6\n'
        '[scenario.controller]\nobjectives = "energy"\nsoc_ref = 0.6\n'
    )
    out = tmp_path / "res"
    runner = CliRunner()
    assert runner.invoke(app, ["sweep", str(defn), "--out", str(out), "--jobs", "1"]).exit_code == 0
    res = runner.invoke(app, ["life", str(out), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    life = pd.read_csv(out / "life.csv")
    results = pd.read_csv(out / "results.csv").set_index("run_id")
    assert len(life) == 4 and life.message.isna().all()  # the engine-state DP carries the wear too
    assert (life.fuel_above_bound_pct >= -0.1).all(), life
    for _, r in life.iterrows():
        assert r.fuel_g == pytest.approx(results.loc[r.run_id, "fuel_g"], rel=1e-9)
        assert r.dp_fuel_bound_at_wear_g >= r.dp_fuel_g - 1e-9
    bad = runner.invoke(app, ["life", str(out), "--run", "nonsense"])
    assert bad.exit_code == 2 and "runs: 'nonsense' is not a successful run" in bad.output
    from pareto_shev.report.html_report import build_report

    page = build_report(out, tmp_path / "rep").read_text()
    assert "the least fuel the DP needs at its wear" in page and (tmp_path / "rep" / "life.png").exists()


def test_a_bound_of_no_fuel_is_not_a_ratio():
    """A run that burns nothing against a bound that is J*_lambda - lambda W rounded to 1e-16 is at its bound (0 %),
    a run that burns fuel against a bound of none has no ratio (NaN), and otherwise the percentage is the ratio."""
    import math

    from pareto_shev.simulation.wear_bound import WearBound

    assert WearBound(0.0, 1.8, 8.9e-16, 3.0, {}).above_bound_pct == 0.0
    assert math.isnan(WearBound(1.0, 1.8, 0.0, 0.0, {}).above_bound_pct)
    assert WearBound(10.0, 1.8, 8.0, 1.0, {}).above_bound_pct == pytest.approx(25.0, rel=1e-12)
