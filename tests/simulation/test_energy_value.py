"""The consistent energy KPI: DP-optimal runs score the same whatever SOC they end at."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pareto_shev.baselines.dp import solve_dp
from pareto_shev.baselines.drive import trace_from_trajectory
from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.dp.soc_dp import DpSettings
from pareto_shev.model.scenario_powertrain import powertrain_of
from pareto_shev.simulation.energy_value import cycle_energy_price_g_per_soc, energy_kpi
from pareto_shev.simulation.evaluation import run as run_loop


@pytest.fixture(scope="module")
def udds_tracking_run():
    sc = default_scenario().replace(weights=Weights(0.9, 0.0, 0.1))
    return sc, run_loop(sc)


def test_dp_runs_ending_anywhere_have_the_same_equivalent_fuel(udds_tracking_run):
    sc, run = udds_tracking_run
    trace = trace_from_trajectory(sc, run.trajectory)
    # from SOC 0.66 the DP can draw UDDS down to 0.446 at most (the battery's current limit), not to soc_min 0.3
    check_consistency(sc, trace, (0.45, 0.50, 0.55, 0.60, sc.soc_initial, 0.70, sc.battery.soc_max - 0.002))


@pytest.mark.slow  # a whole cycle (or every on/off sequence at IPOPT's states): make test-all
def test_with_an_ocv_that_depends_on_the_soc_too():
    """ddp_shev (OCV(SOC), whole UDDS): the cost to go depends on the level, and the KPI stays consistent over
    the whole SOC window, its floor and ceiling included (sustaining charge at the run's own final SOC was 1.1 %
    dearer at the floor)."""
    sc = default_scenario().replace(
        powertrain="ddp_shev",
        soc_initial=0.6,
        weights=Weights(0.9, 0.0, 0.1),
        controller=dataclasses.replace(default_scenario().controller, soc_ref=0.6),
    )
    run = run_loop(sc, energy_kpi=False)
    b = powertrain_of(sc).battery
    check_consistency(
        sc, trace_from_trajectory(sc, run.trajectory), (b.soc_min + 0.002, 0.5, 0.6, 0.7, b.soc_max - 0.002)
    )


@pytest.mark.slow  # a whole cycle (or every on/off sequence at IPOPT's states): make test-all
def test_with_an_engine_that_can_stop_too():
    """ddp_shev_start_stop (whole UDDS): DP runs aimed at five final SOCs score within 0.5 % of each other. They are
    the engine-state DP's own, whose end is priced (a window DP made a late start for the window's last 1e-4 of
    charge in one of them, 0.54 % apart), so they end within 0.01 of their aims, not 0.003."""
    sc = default_scenario().replace(
        powertrain="ddp_shev_start_stop",
        soc_initial=0.6,
        weights=Weights(0.9, 0.0, 0.1),
        controller=dataclasses.replace(default_scenario().controller, soc_ref=0.6),
    )
    run = run_loop(sc, energy_kpi=False)
    spread, j1711 = check_consistency(
        sc, trace_from_trajectory(sc, run.trajectory), (0.45, 0.55, 0.6, 0.65, 0.75), within=0.01, j1711_spread=0.0
    )
    # the engine runs near its most efficient power, so the J1711 price (its marginal fuel there) is near the
    # optimum's and its figure only 1.7 % inconsistent; the KPI is still the more consistent
    assert spread < j1711 / 3


def check_consistency(sc, trace, targets, within=0.003, j1711_spread=0.02):
    """The spread of the KPI over DP runs aimed at ``targets`` (< 0.5 %) and of the J1711 figure (above
    ``j1711_spread``)."""
    equivalent, corrected = [], []
    for target in targets:
        dp = solve_dp(sc, trace, DpSettings(soc_final=target))
        assert abs(dp.summary["soc_final"] - target) < within
        equivalent.append(energy_kpi(sc, dp.trajectory).fuel_equivalent_g)
        corrected.append(dp.summary["fuel_corrected_g"])
    spread = (max(equivalent) - min(equivalent)) / np.mean(equivalent)
    assert spread < 0.005, equivalent
    # the J1711-style figure is not consistent: that is why the KPI exists
    j1711 = (max(corrected) - min(corrected)) / np.mean(corrected)
    assert j1711 > j1711_spread
    return spread, j1711


def test_closed_loop_kpi_is_bounded_by_the_optimum(udds_tracking_run):
    sc, run = udds_tracking_run
    s = run.summary
    assert s["dp_fuel_g"] <= s["fuel_g"] * 1.005  # the DP is no worse than the run at its own final SOC
    assert s["fuel_equivalent_g"] >= s["dp_fuel_charge_sustaining_g"] - 0.005 * s["fuel_equivalent_g"]
    assert s["fuel_equivalent_g"] == pytest.approx(s["fuel_g"] + s["dp_fuel_charge_sustaining_g"] - s["dp_fuel_g"])
    assert 0 < s["dp_gap_pct"] < 20


def test_the_knee_of_the_paper_front_pays_for_its_waste():
    sc = default_scenario().replace(duration_s=300)
    knee = run_loop(sc.replace(weights=Weights(0.1, 0.0, 0.9))).summary
    tracking = run_loop(sc.replace(weights=Weights(0.9, 0.0, 0.1))).summary
    assert knee["J2"] < tracking["J2"]  # the paper's objective prefers the knee ...
    assert knee["fuel_equivalent_g"] > tracking["fuel_equivalent_g"] + 1.0  # ... which uses more energy


def test_cycle_price_is_the_slope_between_dp_runs(udds_tracking_run):
    sc, _ = udds_tracking_run
    price = cycle_energy_price_g_per_soc(sc.replace(duration_s=600))
    assert 500 < price < 2000  # g per unit SOC: about alpha x Q_b V_oc = 1141, less the engine's idle share


def test_short_segment_keeps_the_co_state_out_of_the_terminal_penalty():
    # 40 s of UDDS cannot move the SOC by 0.01: a slope through unreachable SOCs is the DP's penalty
    # (it once made fuel_equivalent_g -34 g); the charge the run drew must cost fuel instead.
    sc = default_scenario().replace(duration_s=40, weights=Weights(1.0, 0.0, 0.0))
    s = run_loop(sc).summary
    drawn = s["soc_initial"] - s["soc_final"]
    assert drawn > 0.002  # the run drew charge
    assert s["dp_fuel_g"] <= s["fuel_g"] + 1e-6 < s["fuel_equivalent_g"]
    assert 0 < s["dp_fuel_charge_sustaining_g"] <= s["fuel_equivalent_g"]
    price = (s["fuel_equivalent_g"] - s["fuel_g"]) / drawn
    assert 200 < price < 3000  # g per unit SOC; whole UDDS: 1110


KPI_COLUMNS = ("fuel_equivalent_g", "dp_fuel_g", "dp_fuel_charge_sustaining_g")


def _fine_agreement(powertrain: str, cycle: str, objectives: str, weights: tuple, duration: float = 0.0) -> float:
    """The worst relative difference of the KPI at its own grid against a fine DP (2001 SOC x 61 engine points)."""
    import dataclasses

    from pareto_shev.simulation.energy_value import kpi_settings

    sc = default_scenario().replace(cycle=cycle, weights=Weights(*weights), duration_s=duration)
    extra = {}
    if powertrain != "paper":
        sc, extra = sc.replace(powertrain=powertrain, soc_initial=0.6), {"soc_ref": 0.6}
    sc = sc.replace(controller=dataclasses.replace(sc.controller, objectives=objectives, **extra))
    traj = run_loop(sc, energy_kpi=False).trajectory
    ours = energy_kpi(sc, traj).as_dict()
    fine = energy_kpi(sc, traj, dataclasses.replace(kpi_settings(sc), soc_points=2001, engine_points=61)).as_dict()
    return max(abs(ours[k] / fine[k] - 1) for k in KPI_COLUMNS)


@pytest.mark.parametrize(
    ("powertrain", "objectives", "weights"),
    [
        ("paper", "paper", (0.33, 0.33, 0.33)),
        ("paper", "energy", (0.2, 0.8, 0.0)),
        ("ddp_shev", "energy", (0.2, 0.8, 0.0)),
        ("ddp_shev_start_stop", "energy", (0.2, 0.8, 0.0)),
    ],
)
def test_the_kpi_grid_agrees_with_a_fine_dp_on_a_segment(powertrain, objectives, weights):
    """The quick version of the whole-cycle test below: 400 s burn about a third of UDDS's fuel for about the
    same absolute grid error, so the bound is 0.1 % here (measured 0.054 % for the paper set)."""
    assert _fine_agreement(powertrain, "udds", objectives, weights, duration=400) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("cycle", ["udds", "us06", "wltc3b"])
@pytest.mark.parametrize("powertrain", ["paper", "ddp_shev", "ddp_shev_start_stop"])
@pytest.mark.parametrize(("objectives", "weights"), [("paper", (0.33, 0.33, 0.33)), ("energy", (0.2, 0.8, 0.0))])
def test_the_kpi_grid_agrees_with_a_fine_dp_on_whole_cycles(cycle, powertrain, objectives, weights):
    """Issue #20's bound: within 0.05 % of 2001 x 61 on UDDS, US06 and WLTC 3b runs of both objective sets (and
    issue #27's, on the start-stop powertrain)."""
    assert _fine_agreement(powertrain, cycle, objectives, weights) < 5e-4


def test_the_price_feedback_left_to_the_engine_rule_is_resolved_with_the_price():
    """``price_feedback_per_soc`` None: 1 for an always-on engine, 0 where the engine may stop; a value given is
    kept; a run's scenario never leaves it unresolved, and a bad value names the field."""
    from pareto_shev.control.charge_price import charge_price_g_per_soc
    from pareto_shev.errors import ConfigError
    from pareto_shev.simulation.energy_value import priced_case

    base = default_scenario().replace(soc_initial=0.6, duration_s=60.0)
    energy = dataclasses.replace(base.controller, objectives="energy", soc_ref=0.6)
    own = energy.set_settings("energy")
    assert own.price_feedback_per_soc is None

    def feedback(sc):
        return priced_case(sc).scenario.controller.set_settings("energy").price_feedback_per_soc

    for powertrain, expected in (("ddp_shev", 1.0), ("ddp_shev_start_stop", 0.0), ("paper", 1.0)):
        assert feedback(base.replace(powertrain=powertrain, controller=energy)) == expected
    given = energy.with_set_settings("energy", dataclasses.replace(own, price_feedback_per_soc=0.5))
    assert feedback(base.replace(powertrain="ddp_shev_start_stop", controller=given)) == 0.5
    with pytest.raises(ConfigError, match="controller.energy.price_feedback_per_soc: not resolved"):
        charge_price_g_per_soc(dataclasses.replace(own, energy_price_g_per_soc=800.0), 0.6, 0.6)
    for bad in (-1.0, float("nan"), "one"):
        with pytest.raises(ConfigError, match="controller.energy.price_feedback_per_soc"):
            dataclasses.replace(own, price_feedback_per_soc=bad)


def test_the_cycle_energy_says_how_far_a_powertrain_falls_behind_its_cycle():
    """The paper powertrain (a 39 kW genset and 90 A) cannot follow US06; ddp_shev follows UDDS; the report's answer
    says so where a cycle is beyond the powertrain."""
    from pareto_shev.report.answer import drivable_sentence
    from pareto_shev.simulation.energy_value import cycle_energy

    paper = cycle_energy(default_scenario().replace(cycle="us06"))
    ddp = cycle_energy(default_scenario().replace(powertrain="ddp_shev", duration_s=300))
    assert paper.lag_max_mps > 1.0 and paper.lag_steps > 50, paper
    assert ddp.lag_max_mps == 0.0 and ddp.lag_steps == 0, ddp
    assert "cannot drive this cycle as written" in drivable_sentence(paper.to_dict())
    assert f"{paper.lag_max_mps:.2f} m/s" in drivable_sentence(paper.to_dict())
    assert drivable_sentence(ddp.to_dict()) == ""
    brief = {**paper.to_dict(), "lag_steps": 3}  # a lag at 3 of US06's 601 samples is a brief one
    assert "At 3 of the cycle's 601 samples" in drivable_sentence(brief) and "brief lag" in drivable_sentence(brief)
