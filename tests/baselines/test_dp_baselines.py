from __future__ import annotations

import itertools

import numpy as np
import pytest

from pareto_shev.baselines.dp import solve_dp
from pareto_shev.baselines.drive import trace_from_cycle, trace_from_trajectory
from pareto_shev.baselines.rules import Ecms, Thermostat
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp.soc_dp import PENALTY_G_PER_SOC, DpSettings
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import Cycle, load_cycle
from pareto_shev.model.scenario_powertrain import powertrain_of
from pareto_shev.model.speed_trace import SpeedTrace, check_drivable
from pareto_shev.simulation.evaluation import run as run_loop
from tests.helpers import assert_plant_limits

SEG = default_scenario().replace(duration_s=180)  # the first 180 s of UDDS are drivable as the cycle


def tiny_trace(scale: float = 1.0) -> SpeedTrace:
    v = np.array([0.0, 1.0, 2.5, 3.5, 2.0]) * scale
    cyc = Cycle("tiny", 1.0, v, np.zeros_like(v))
    return SpeedTrace("tiny", 1.0, v, np.zeros_like(v), cyc)


@pytest.mark.parametrize("powertrain", ["paper", "ddp_shev"])
def test_dp_equals_brute_force_on_a_tiny_problem(powertrain):
    """Every sequence of 5 engine powers over the steps, on the exact battery (OCV(SOC) for ddp_shev)."""
    sc = default_scenario().replace(powertrain=powertrain, soc_initial=0.6)
    pt = powertrain_of(sc)
    trace = tiny_trace(scale=1.0 if powertrain == "paper" else 2.0)
    demand = check_drivable(sc, trace)
    settings = DpSettings(soc_points=4001, engine_points=5, soc_final=0.6, soc_final_tolerance=1e-3)
    res = solve_dp(sc, trace, settings)
    engine = np.linspace(0, pt.genset.power_max_kw, 5)
    b, dt = pt.battery, 1.0
    best = np.inf
    for seq in itertools.product(engine, repeat=len(demand)):
        soc, fuel, ok = 0.6, 0.0, True
        for d, e in zip(demand, seq):
            lo, hi = b.power_bounds_kw(soc, dt)
            pb = d - e
            if pb > hi + 1e-12:
                ok = False
                break
            pb = min(max(pb, lo), hi)
            soc = soc - b.current_a(pb, soc) * dt / b.capacity_c
            fuel += float(pt.genset.fuel_gps(e)) * dt
        if ok:
            best = min(best, fuel + PENALTY_G_PER_SOC * max(0.0, abs(soc - 0.6) - 1e-3))
    assert res.summary["dp_predicted_fuel_g"] == pytest.approx(best, rel=1e-4)


@pytest.fixture(scope="module")
def segment_results():
    trace = trace_from_cycle(SEG)
    thermo = Thermostat(soc_low=0.655, soc_high=0.665).run(SEG, trace)
    ecms = Ecms().run(SEG, trace)
    mpc = run_loop(SEG)
    return trace, thermo, ecms, mpc


def test_baselines_respect_every_limit(segment_results):
    _, thermo, ecms, _ = segment_results
    for traj in (thermo.trajectory, ecms.trajectory):
        assert_plant_limits(traj, SEG)
    assert abs(ecms.summary["soc_final"] - SEG.soc_initial) < 1e-3  # tuned for charge sustaining
    assert thermo.trajectory.engine_power_kw.max() == pytest.approx(SEG.engine.power_max_kw)


def test_dp_is_at_least_as_good_as_every_controller_at_the_same_final_soc(segment_results):
    trace, thermo, ecms, mpc = segment_results
    mpc_trace = trace_from_trajectory(SEG, mpc.trajectory)
    for label, summary, tr in (
        ("thermostat", thermo.summary, trace),
        ("ecms", ecms.summary, trace),
        ("mpc", mpc.summary, mpc_trace),
    ):
        dp = solve_dp(SEG, tr, DpSettings(soc_points=1601, soc_final=summary["soc_final"], soc_final_tolerance=0.0005))
        assert_plant_limits(dp.trajectory, SEG)
        # within grid resolution (0.5 %), on SOC-corrected fuel since the windows differ slightly
        assert dp.summary["fuel_corrected_g"] <= summary["fuel_corrected_g"] * 1.005, label


def test_dp_converges_with_the_grid(segment_results):
    trace = segment_results[0]
    fuels = [
        solve_dp(SEG, trace, DpSettings(soc_points=n, soc_final_tolerance=0.0005)).summary["fuel_corrected_g"]
        for n in (801, 1601, 3201)
    ]
    assert abs(fuels[2] - fuels[1]) <= abs(fuels[1] - fuels[0]) + 1e-6
    assert abs(fuels[2] - fuels[1]) / fuels[2] < 0.005


def test_undrivable_trace_is_a_clear_error():
    """The error names the first step whose demand, computed here from the paper's formulas, exceeds the
    engine's plus the battery's most power (UDDS at t = 193 s asks 31.3 kW of this 28.6 kW powertrain)."""
    sc = default_scenario()
    veh, v = sc.vehicle, load_cycle("udds").speed_mps
    a = np.diff(v)
    vp = v[:-1] + 0.5 * a
    force = veh.mass_kg * a + veh.drag_coeff_n_per_mps2 * vp**2 + veh.mass_kg * veh.gravity_mps2 * veh.rolling_coeff
    pw = force * vp / 1000.0
    demand = np.where(pw >= 0, pw / (veh.driveline_efficiency * veh.motor_efficiency), 0.0)
    most = sc.engine.power_max_kw + sc.battery.power_max_kw
    first = int(np.flatnonzero(demand > most * 1.001)[0])
    with pytest.raises(ConfigError, match=rf"at t = {first} s the speed trace asks {demand[first]:.1f} kW"):
        check_drivable(sc, trace_from_cycle(sc))


def test_baselines_command_and_report_section(tmp_path):
    from typer.testing import CliRunner

    from pareto_shev.cli import app
    from pareto_shev.report.html_report import build_report
    from pareto_shev.studies.sweep import SweepRunner
    from pareto_shev.studies.sweep_definition import sweep_from_dict

    tiny = {"name": "tiny", "cycles": ["udds"], "duration_s": 60, "weights": {"source": "lattice", "step": 0.5}}
    SweepRunner(sweep_from_dict(tiny), tmp_path, jobs=1).run()
    res = CliRunner().invoke(app, ["baselines", str(tmp_path)])
    assert res.exit_code == 0, res.output
    import pandas as pd

    base = pd.read_csv(tmp_path / "baselines.csv")
    assert set(base.controller) == {
        "dp_charge_sustaining",
        "dp_at_knee_final_soc",
        "thermostat",
        "ecms_charge_sustaining",
    }
    assert base.fuel_g.notna().all()
    page = build_report(tmp_path, tmp_path / "rep").read_text()
    assert 'id="baselines"' in page and "baselines_0.png" in page


@pytest.mark.parametrize(
    ("s", "demand", "soc"),
    [(0.9, 12.0, 0.6), (1.2, 20.0, 0.5), (0.97, 5.0, 0.45), (0.5, 30.0, 0.6), (1.8, 8.0, 0.55), (1.0, 0.0, 0.5)],
)
def test_the_ecms_split_on_a_linear_map_is_the_closed_form(s, demand, soc):
    # the paper's genset is affine in P_e: the optimum of alpha (D - P_b) + s alpha V_oc I_b(P_b) is where
    # V_oc / sqrt(V_oc^2 - 4000 R P_b) = 1 / s, clipped to the limits; the library finds it by golden section
    from pareto_shev.baselines.rules import ecms_battery_power_kw

    sc = default_scenario()
    pt = powertrain_of(sc)
    b = pt.battery
    assert pt.genset.affine() is not None
    v, r = float(b.ocv_v(soc)), float(b.resistance_ohm(soc, 1.0))
    assert float(b.resistance_ohm(soc, -1.0)) == r  # one resistance both ways: the closed form holds charging too
    lo, hi = b.power_bounds_kw(soc, sc.controller.dt_s)
    left, right = max(demand - pt.genset.power_max_kw, lo), min(hi, demand)
    closed = min(max(v * v * (1.0 - s * s) / (4000.0 * r), left), right)
    assert ecms_battery_power_kw(sc, s, demand, soc) == pytest.approx(closed, abs=1e-6)


def test_the_dp_baseline_knows_the_deviated_plant():
    """With ``[plant]`` deviations (heavier, an unseen aux load and grade) the DP baseline's own prediction is the fuel
    its plant run burns (it plans on the plant's truth), and it is at least as good as the controller on that plant at
    the same final SOC."""
    from pareto_shev.config.scenario import scenario_from_dict

    sc = scenario_from_dict(
        {"duration_s": 180.0, "plant": {"mass_factor": 1.15, "aux_load_w": 700.0, "grade_noise_std": 0.01, "seed": 2}}
    )
    mpc = run_loop(sc)
    mpc_trace = trace_from_trajectory(sc, mpc.trajectory)
    settings = DpSettings(soc_points=1601, soc_final=mpc.summary["soc_final"], soc_final_tolerance=0.0005)
    dp = solve_dp(sc, mpc_trace, settings)
    assert dp.summary["fuel_g"] == pytest.approx(dp.summary["dp_predicted_fuel_g"], rel=5e-3)
    np.testing.assert_array_equal(dp.trajectory.grade.to_numpy(), mpc.trajectory.grade.to_numpy())
    assert dp.summary["fuel_corrected_g"] <= mpc.summary["fuel_corrected_g"] * 1.005
    from pareto_shev.config.deviations import PlantDeviations

    nominal = solve_dp(sc.replace(plant=PlantDeviations()), mpc_trace, settings)  # the same trace on the model
    assert dp.summary["fuel_g"] > nominal.summary["fuel_g"] * 1.1
