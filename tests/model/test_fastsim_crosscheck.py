"""FASTSim's own vehicles (the ``fastsim`` package, extra ``[fastsim]``) read as series hybrids, against FASTSim's
own simulation of the same vehicle on the same cycle where the two model the same thing: the road load along the
trace (drag, rolling, inertia, positive wheel energy: within 0.1 %) and the motor's electric power for the same
mechanical power (within 0.5 % in energy); every other shipped vehicle refused in one line."""

from __future__ import annotations

import functools
import re

import numpy as np
import pytest

fastsim = pytest.importorskip("fastsim")

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.config.weights import Weights  # noqa: E402
from pareto_shev.errors import ConfigError  # noqa: E402
from pareto_shev.model.files.powertrain_file import load_powertrain  # noqa: E402
from pareto_shev.model.plant import Plant  # noqa: E402
from pareto_shev.simulation.evaluation import run as run_loop  # noqa: E402
from tests.helpers import assert_plant_limits, with_controller  # noqa: E402

HYBRIDS = ("2016_TOYOTA_Prius_Two", "2021_Hyundai_Sonata_Hybrid_Blue_thrml")
REFUSED = {
    "2012_Ford_Fusion": "no motor (em) and no battery (res)",
    "2026_Chrysler_Pacifica_Select": "no motor (em) and no battery (res)",
    "2026_Chrysler_Pacifica_Select_thrml": "no motor (em) and no battery (res)",
    "2016 Nissan Leaf 30 kWh thrml": "no engine (fuel converter, fc)",
    "2020 Chevrolet Bolt EV thrml": "no engine (fuel converter, fc)",
    "2022 Tesla Model 3 RWD thrml": "no engine (fuel converter, fc)",
    "2022_Renault_Zoe_ZE50_R135": "no engine (fuel converter, fc)",
}


def test_the_shipped_vehicles_are_these():
    shipped = {str(p).removesuffix(".yaml") for p in fastsim.Vehicle.list_resources()}
    assert shipped == set(HYBRIDS) | set(REFUSED)


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_vehicle_that_is_not_a_hybrid_is_refused_naming_what_it_lacks(name):
    pattern = f"^fastsim {re.escape('fastsim:' + name)}: pt_type: .*{re.escape(REFUSED[name])}"
    with pytest.raises(ConfigError, match=pattern):
        load_powertrain(f"fastsim:{name}")


@functools.lru_cache(maxsize=4)
def fastsim_history(name: str, cycle: str):
    veh = fastsim.Vehicle.from_resource(f"{name}.yaml")
    veh.set_save_interval(1)
    sd = fastsim.SimDrive(veh, fastsim.Cycle.from_resource(f"{cycle}.csv"))
    sd.run()
    return sd.to_dataframe()


def scenario(name: str):
    return with_controller(
        default_scenario().replace(powertrain=f"fastsim:{name}", soc_initial=0.6), objectives="energy", soc_ref=0.6
    )


@pytest.mark.parametrize("cycle", ["udds", "hwfet"])
@pytest.mark.parametrize("name", HYBRIDS)
def test_the_road_load_along_the_trace_agrees_with_fastsim(name, cycle):
    df = fastsim_history(name, cycle)
    t, v = df["veh.history.time_seconds"].to_numpy(), df["veh.history.speed_ach_meters_per_second"].to_numpy()
    assert np.allclose(np.diff(t), 1.0)
    assert np.allclose(v, df["cyc.speed_meters_per_second"].to_numpy())  # FASTSim met its trace
    plant = Plant(scenario(name))
    rl = plant.pt.road_load
    u = np.diff(v)
    vp = 0.5 * (v[:-1] + v[1:])  # the midpoint stage rule
    ours = {
        "drag": rl.quadratic_n_per_mps2 * vp**3,
        "rr": rl.constant_n(0.0) * vp,
        "accel": rl.mass_kg * u * vp,
        "whl_inertia": rl.rotating_mass_kg * u * vp,
        "tractive": np.array([plant.wheel_power_kw(a, s, 0.0) * 1000.0 for a, s in zip(u, v[:-1])]),
    }
    for part, power in ours.items():
        theirs = df[f"veh.history.pwr_{part}_watts"].to_numpy()[1:]  # FASTSim's row k: the step k-1 -> k
        positive = np.sum(np.maximum(theirs, 0.0))
        assert np.sum(np.maximum(power, 0.0)) == pytest.approx(positive, rel=1e-3), part
    for part in ("drag", "rr"):
        assert np.sum(ours[part]) == pytest.approx(df[f"veh.history.energy_{part}_joules"].iloc[-1], rel=1e-3)
    aux = df["veh.history.energy_aux_joules"].iloc[-1]
    assert plant.pt.aux_load_w * (len(v) - 1) == pytest.approx(aux, rel=1e-3)


@pytest.mark.parametrize("cycle", ["udds", "hwfet"])
@pytest.mark.parametrize("name", HYBRIDS)
def test_the_motors_electric_power_agrees_with_fastsim_for_the_same_mechanical_power(name, cycle):
    df = fastsim_history(name, cycle)
    em = "veh.pt_type.HEV.em.history."
    mech = df[em + "pwr_mech_prop_out_watts"].to_numpy() / 1000.0
    theirs = df[em + "pwr_elec_prop_in_watts"].to_numpy() / 1000.0
    motor = load_powertrain(f"fastsim:{name}").motor
    ours = motor.electric_kw(mech)
    assert np.sum(mech < -1.0) > 20 and np.sum(mech > 1.0) > 100  # both directions are exercised
    for side in (mech > 0, mech < 0):
        assert np.sum(ours[side]) == pytest.approx(np.sum(theirs[side]), rel=5e-3)


@pytest.mark.parametrize("name", HYBRIDS)
def test_a_fastsim_hybrid_runs_as_a_series_hybrid_with_its_dp(name):
    sc = scenario(name).replace(duration_s=300.0, weights=Weights(0.5, 0.5, 0.0))
    result = run_loop(sc)
    s = result.summary
    assert result.ok and s["fallbacks"] == 0, s.get("message")
    assert s["energy_kpi_message"] == "" and s["dp_gap_pct"] > -0.05  # the DP on the run's own trace
    assert s["aux_energy_kj"] == pytest.approx(load_powertrain(f"fastsim:{name}").aux_load_w * 300 / 1000.0)
    assert s["rms_speed_error_mps"] < 0.2
    assert_plant_limits(result.trajectory, sc)
