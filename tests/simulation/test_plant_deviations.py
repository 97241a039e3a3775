"""A plant apart from the controller's model (``[plant]``) and what the controller measures (``[measurement]``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import default_scenario, scenario_from_dict
from pareto_shev.errors import ConfigError
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.evaluation import run
from tests.helpers import assert_plant_limits

SHORT = {"duration_s": 80.0}
DDP = {"powertrain": "ddp_shev", "soc_initial": 0.6, "controller": {"soc_ref": 0.6}}


def _traj(result):
    return result.trajectory.drop(columns="solve_time_s")


def _first_decisions(scenario, steps=1):
    seen = []
    run(scenario, energy_kpi=False, on_step=lambda t, obs, d, rec: seen.append((d.accel_mps2, d.battery_power_kw)))
    return seen[:steps]


@pytest.mark.parametrize("extra", [{}, DDP, {"powertrain": "ddp_shev_start_stop", "soc_initial": 0.6}])
def test_every_deviation_at_its_default_reproduces_the_nominal_run_bit_for_bit(extra):
    nominal = scenario_from_dict({**SHORT, **extra})
    defaults = {
        "plant": {
            "mass_factor": 1.0,
            "rolling_factor": 1.0,
            "drag_factor": 1.0,
            "aux_load_w": 0.0,
            "grade_noise_std": 0.0,
            "grade_file": "",
            "motor_loss_factor": 1.0,
            "genset_fuel_factor": 1.0,
            "battery_resistance_factor": 1.0,
            "battery_capacity_factor": 1.0,
            "ocv_offset_v": 0.0,
            "seed": 7,
        },
        "measurement": {"soc_bias": 0.0, "soc_noise_std": 0.0, "soc_drift_per_h": 0.0, "seed": 3},
    }
    deviated = scenario_from_dict({**SHORT, **extra, **defaults})
    a, b = run(nominal), run(deviated)
    assert _traj(a).equals(_traj(b))
    keep = {k: v for k, v in a.summary.items() if k != "scenario" and "time" not in k}  # the seeds are recorded
    assert keep == {k: b.summary[k] for k in keep}
    assert nominal.parts() == default_scenario().replace(**{k: getattr(nominal, k) for k in nominal.parts()}).parts()
    assert "plant" not in nominal.parts() and "plant" not in nominal.to_dict()


@pytest.mark.parametrize("extra", [{}, DDP])
def test_the_plant_carries_the_mass_and_the_controller_does_not(extra):
    """With mass_factor 1.1 every step's traction force is 1.1 m u plus the road load at 1.1 m (computed here from
    the nominal road load's numbers), while the controller's first move (the same observation) is the nominal run's."""
    nominal = scenario_from_dict({**SHORT, **extra})
    heavy = scenario_from_dict({**SHORT, **extra, "plant": {"mass_factor": 1.1}})
    case = resolve_case(heavy)
    assert case.powertrain is resolve_case(nominal).powertrain or case.powertrain == resolve_case(nominal).powertrain
    rl = case.powertrain.road_load  # the controller's: nominal
    result = run(heavy, energy_kpi=False)
    assert result.ok
    traj = result.trajectory
    inp = traj.iloc[:-1]
    v, u = traj.speed_mps.to_numpy()[:-1], inp.accel_mps2.to_numpy()
    vp = v + 0.5 * u
    m = 1.1 * rl.mass_kg
    if hasattr(rl, "f0_n"):  # coast-down: f0 scales with the mass
        c0 = 1.1 * rl.f0_n + m * rl.gravity_mps2 * np.sin(np.arctan(inp.grade.to_numpy()))
        c1, c2 = rl.f1_n_per_mps, rl.f2_n_per_mps2
    else:
        theta = np.arctan(inp.grade.to_numpy())
        c0 = m * rl.gravity_mps2 * (rl.rolling_coeff * np.cos(theta) + np.sin(theta))
        c1, c2 = 0.0, rl.drag_coeff_n_per_mps2
    force = (m + rl.rotating_mass_kg) * u + c2 * vp**2 + c1 * vp + c0
    moving = vp > 0.5
    assert moving.sum() > 30
    np.testing.assert_allclose(inp.wheel_power_kw.to_numpy()[moving] * 1000.0 / vp[moving], force[moving], rtol=1e-9)
    assert _first_decisions(heavy) == _first_decisions(nominal)
    assert result.summary["fuel_g"] > run(nominal, energy_kpi=False).summary["fuel_g"]


def test_the_deviated_plant_conserves_energy_with_its_own_components():
    """Every deviation at once on ddp_shev: the plant's energy balance, each loss from the plant's (deviated)
    components, to 1e-6; the plant's limits hold; the KPI is computed on the plant's powertrain."""
    plant = {
        "mass_factor": 1.08,
        "rolling_factor": 1.2,
        "drag_factor": 0.9,
        "aux_load_w": 600.0,
        "grade_noise_std": 0.02,
        "motor_loss_factor": 1.3,
        "genset_fuel_factor": 1.05,
        "battery_resistance_factor": 1.4,
        "battery_capacity_factor": 0.85,
        "ocv_offset_v": -3.0,
        "seed": 11,
    }
    sc = scenario_from_dict({**DDP, "duration_s": 300.0, "plant": plant, "controller": {"soc_ref": 0.6}})
    result = run(sc)
    assert result.ok and result.summary["fallbacks"] == 0
    case = resolve_case(sc)
    pt, dt = case.plant_powertrain, sc.controller.dt_s
    assert pt.aux_load_w == pytest.approx(case.powertrain.aux_load_w + 600.0)
    assert pt.battery.capacity_ah == pytest.approx(0.85 * case.powertrain.battery.capacity_ah)
    assert_plant_limits(result.trajectory, sc)
    traj = result.trajectory
    inp = traj.iloc[:-1]
    assert np.std(traj.grade.to_numpy()) > 0.005  # the plant drove a grade the flat cycle does not have
    v = traj.speed_mps.to_numpy()
    w = pt.motor_speed_radps(0.5 * (v[:-1] + v[1:]))
    pw, motor = inp.wheel_power_kw.to_numpy(), inp.motor_power_kw.to_numpy()
    eta_d = pt.driveline_efficiency
    driveline = np.where(pw >= 0, pw / eta_d - pw, pw * eta_d - pw)
    motor_loss = pt.motor.electric_kw(motor, w) - motor
    soc, current = traj.soc.to_numpy()[:-1], inp.battery_current_a.to_numpy()
    chemical = pt.battery.chemical_energy_kj(traj.soc.to_numpy(), current, dt)
    friction = -np.sum(inp.brake_power_kw.to_numpy()) * dt
    engine = np.sum(inp.engine_power_kw.to_numpy()) * dt
    aux = pt.aux_load_w / 1000.0 * dt * len(inp)
    used = np.sum(pw + driveline + motor_loss) * dt + pt.battery.loss_kj(current, soc, dt) + friction + aux
    assert abs(engine + chemical - used) <= 1e-6 * (engine + abs(chemical))
    fuel = np.sum(1.05 * case.powertrain.genset.fuel_gps(inp.engine_power_kw.to_numpy()) * inp.engine_on) * dt
    assert result.summary["fuel_g"] == pytest.approx(fuel, rel=1e-9)
    assert math.isfinite(result.summary["fuel_equivalent_g"])
    # the SOC falls by the plant's (aged) capacity
    np.testing.assert_allclose(np.diff(traj.soc.to_numpy()), -current * dt / pt.battery.capacity_c, atol=1e-15)


def test_the_controller_sees_the_estimate_and_the_trajectory_both():
    """A SOC bias b: the first move is the nominal controller's at SOC(0) + b; the estimate column is the true SOC
    plus bias, drift and noise drawn from the seed (recomputed here), clipped to [0, 1]."""
    meas = {"soc_bias": 0.125, "soc_noise_std": 0.01, "soc_drift_per_h": 0.5, "speed_noise_std_mps": 0.2, "seed": 4}
    sc = scenario_from_dict({**SHORT, "soc_initial": 0.5, "measurement": meas})
    result = run(sc, energy_kpi=False)
    traj = result.trajectory
    rng = np.random.default_rng(4)
    n = len(traj)
    soc_noise, speed_noise = 0.01 * rng.standard_normal(n), 0.2 * rng.standard_normal(n)
    t_h = traj.time_s.to_numpy() / 3600.0
    expect = np.clip(traj.soc.to_numpy() + 0.125 + 0.5 * t_h + soc_noise, 0.0, 1.0)
    np.testing.assert_allclose(traj.soc_estimate.to_numpy(), expect, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj.speed_estimate_mps, np.maximum(traj.speed_mps + speed_noise, 0.0), atol=1e-15)
    biased_only = scenario_from_dict({**SHORT, "soc_initial": 0.5, "measurement": {"soc_bias": 0.125}})
    assert _first_decisions(biased_only) == _first_decisions(scenario_from_dict({**SHORT, "soc_initial": 0.625}))
    assert _first_decisions(biased_only) != _first_decisions(scenario_from_dict({**SHORT, "soc_initial": 0.5}))


def test_a_seeded_grade_is_reproducible_and_unseen_by_the_controller(tmp_path):
    sc = scenario_from_dict({**SHORT, "plant": {"grade_noise_std": 0.03, "seed": 5}})
    a, b = run(sc, energy_kpi=False), run(sc, energy_kpi=False)
    assert _traj(a).equals(_traj(b))
    grade = a.trajectory.grade.to_numpy()
    assert 0.005 < np.std(grade) < 0.1 and abs(np.corrcoef(grade[:-1], grade[1:])[0, 1]) > 0.9
    other = run(scenario_from_dict({**SHORT, "plant": {"grade_noise_std": 0.03, "seed": 6}}), energy_kpi=False)
    assert not np.array_equal(other.trajectory.grade.to_numpy(), grade)
    assert _first_decisions(sc) == _first_decisions(scenario_from_dict(SHORT))
    path = tmp_path / "hill.csv"
    path.write_text("time_s,grade\n0,0\n40,0.04\n80,0.0\n")
    hill = run(scenario_from_dict({**SHORT, "plant": {"grade_file": str(path)}}), energy_kpi=False)
    np.testing.assert_allclose(hill.trajectory.grade.to_numpy(), np.interp(np.arange(81.0), [0, 40, 80], [0, 0.04, 0]))


@pytest.mark.parametrize(
    ("table", "field", "value"),
    [
        ("plant", "mass_factor", -1.0),
        ("plant", "rolling_factor", -0.2),
        ("plant", "grade_noise_std", -0.01),
        ("plant", "battery_capacity_factor", 0.0),
        ("plant", "motor_loss_factor", 20.0),
        ("plant", "seed", -1),
        ("measurement", "soc_noise_std", -0.01),
        ("measurement", "speed_noise_std_mps", -1.0),
        ("measurement", "seed", 1.5),
    ],
)
def test_bad_deviations_are_one_line_naming_the_field(table, field, value):
    with pytest.raises(ConfigError, match=rf"^{table}\.{field}: "):
        scenario_from_dict({table: {field: value}})


def test_bad_deviation_input_exits_2_on_the_command_line(tmp_path):
    runner = CliRunner()
    cases = [
        ("[plant]\nmass_factor = -1.0\n", "plant.mass_factor"),
        ("[plant]\nheadwind = 3.0\n", "plant.headwind"),
        ("[measurement]\nsoc_noise_std = -0.1\n", "measurement.soc_noise_std"),
        ("[plant]\ngrade_file = 'missing.csv'\n", "plant.grade_file"),
        ("powertrain = 'ddp_shev'\nsoc_initial = 0.6\n[plant]\nmotor_loss_factor = 9.0\n", "plant.motor_loss_factor"),
    ]
    for i, (text, field) in enumerate(cases):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(text)
        res = runner.invoke(app, ["run", "--scenario", str(path), "--duration", "10", "--out", str(tmp_path / "x")])
        assert res.exit_code == 2, (text, res.output)
        assert field in res.output and "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1, res.output


def test_a_sweeps_dp_reference_is_the_plants(tmp_path):
    """``sweep.json``'s cycle energy (the DP on the cycle, the report's fuel split) is on the plant's powertrain and
    grade: heavier and hillier than the controller's model, it needs more fuel than the nominal one."""
    from pareto_shev.studies.sweep import SweepRunner
    from pareto_shev.studies.sweep_definition import sweep_from_dict

    definition = {
        "name": "truth",
        "cycles": ["udds"],
        "duration_s": 120,
        "weights": {"source": "list", "triples": [[0.5, 0.25, 0.25]]},
        "scenario": {"plant": {"mass_factor": [1.0, 1.2], "grade_noise_std": [0.0, 0.02]}},
    }
    meta = SweepRunner(sweep_from_dict(definition), tmp_path, jobs=1, energy_kpi=False).run().meta
    by_group = {}
    for key, sc in meta["group_scenarios"].items():
        plant = sc.get("plant", {})
        by_group[(plant.get("mass_factor", 1.0), plant.get("grade_noise_std", 0.0))] = meta["cycle_energy"][key]
    fuel = {k: v["fuel_charge_sustaining_g"] for k, v in by_group.items()}
    assert len(fuel) == 4
    assert fuel[(1.2, 0.0)] > fuel[(1.0, 0.0)] * 1.05
    assert fuel[(1.0, 0.02)] != fuel[(1.0, 0.0)]
