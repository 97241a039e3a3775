"""The plant with an engine that may switch off (``model.components.engine_rules``): starts, their fuel, forced
starts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.model.plant import Plant
from pareto_shev.simulation.evaluation import run as run_loop

SC = default_scenario().replace(
    powertrain="ddp_shev_start_stop",
    soc_initial=0.6,
    controller=dataclasses.replace(default_scenario().controller, soc_ref=0.6),
)


def test_off_when_asked_and_the_battery_can_supply_forced_on_when_it_cannot():
    plant = Plant(SC)
    state = plant.initial_state(SC)
    assert not state.engine_on  # e_{-1} = off
    state, rec = plant.step(state, 0.2, 5.0, 0.0, engine_on_cmd=False)
    assert not rec.engine_on and rec.fuel_rate_gps == 0.0 and rec.engine_power_kw == 0.0 and rec.start_fuel_g == 0.0
    assert rec.battery_power_kw == pytest.approx(plant.electric_demand_kw(rec.accel_mps2, 0.0, 0.0), rel=1e-12)
    # 2.5 m/s^2 at 15 m/s asks more than the battery's ~37 kW: the engine starts although the controller said off
    state = dataclasses.replace(state, speed_mps=15.0)
    state, rec = plant.step(state, 2.5, 0.0, 0.0, engine_on_cmd=False)
    assert rec.engine_on and rec.engine_start and rec.engine_forced_start and rec.start_fuel_g == 1.3
    state, rec = plant.step(state, 0.0, 0.0, 0.0, engine_on_cmd=True)
    assert rec.engine_on and not rec.engine_start and rec.start_fuel_g == 0.0  # running on: no second start


def test_the_controller_switches_the_engine_off_and_the_fuel_balance_holds():
    """The MPC on a start-stop powertrain (the DP plans the engine's on/off along the reference): it stops the
    engine, and fuel_g is the engine's fuel rate plus one start fuel a start, exactly."""
    sc = dataclasses.replace(SC, controller=dataclasses.replace(SC.controller, objectives="energy")).replace(
        duration_s=300
    )
    res = run_loop(sc, energy_kpi=False)
    s, traj = res.summary, res.trajectory
    assert res.ok and s["fallbacks"] == 0
    assert 1 <= s["engine_starts"] and s["engine_on_s"] < 300.0 and s["engine_forced_starts"] == 0
    rate = traj.fuel_rate_gps.to_numpy()[:-1] * SC.controller.dt_s
    assert s["fuel_g"] == pytest.approx(float(np.sum(rate)) + 1.3 * s["engine_starts"], rel=0, abs=1e-9)
    off = ~traj.engine_on.iloc[:-1].to_numpy(bool)
    assert (traj.engine_power_kw.iloc[:-1].to_numpy()[off] == 0.0).all() and (rate[off] == 0.0).all()


def test_an_always_on_powertrain_never_starts_or_stops():
    res = run_loop(default_scenario().replace(duration_s=60), energy_kpi=False)
    traj = res.trajectory.iloc[:-1]
    assert traj.engine_on.all() and not traj.engine_start.any() and res.summary["start_fuel_g"] == 0.0


def test_the_baselines_switch_the_engine_off_on_a_start_stop_powertrain():
    """The DP driven on the plant reproduces its own prediction; the thermostat stops the engine above its band."""
    from pareto_shev.baselines.dp import solve_dp
    from pareto_shev.baselines.drive import trace_from_cycle
    from pareto_shev.baselines.rules import Thermostat
    from pareto_shev.control.dp.soc_dp import DpSettings

    sc = SC.replace(duration_s=300)
    trace = trace_from_cycle(sc)
    dp = solve_dp(sc, trace, DpSettings(soc_points=501, engine_points=61, soc_final=0.6))
    assert dp.summary["fuel_g"] == pytest.approx(dp.summary["dp_predicted_fuel_g"], rel=5e-3)
    assert 1 <= dp.summary["engine_starts"] and dp.summary["engine_on_s"] < 300.0
    thermo = Thermostat(soc_low=0.55, soc_high=0.58).run(sc, trace)
    off = ~thermo.trajectory.engine_on.iloc[:-1].to_numpy(bool)
    assert off.any() and (thermo.trajectory.fuel_rate_gps.iloc[:-1].to_numpy()[off] == 0.0).all()


def test_ecms_decides_the_engine_state_where_it_can_stop():
    from pareto_shev.baselines.drive import trace_from_cycle
    from pareto_shev.baselines.rules import Ecms, ecms_battery_power_kw, ecms_decision

    sc = SC.replace(duration_s=200)
    cheap = Ecms(equivalence_factor=1.5).run(sc, trace_from_cycle(sc))  # charge valued low: the battery drives
    assert cheap.summary["engine_on_s"] == 0.0 and cheap.summary["engine_starts"] == 0
    dear = Ecms(equivalence_factor=3.0).run(sc, trace_from_cycle(sc))  # valued high: the engine runs, and stops
    assert 0.0 < dear.summary["engine_on_s"] < 200.0 and dear.summary["engine_starts"] >= 1
    paper = default_scenario()
    for demand, soc in ((12.0, 0.6), (-5.0, 0.5), (30.0, 0.4)):  # an engine that cannot stop: the split as before
        assert ecms_decision(paper, 0.9, demand, soc, False) == (ecms_battery_power_kw(paper, 0.9, demand, soc), True)


def test_the_controller_keeps_the_minimum_times(tmp_path):
    """With minimum on and off times the planner's DP has them as timer states and the engine's age from the plant:
    every engine-on and engine-off period of the run lasts at least that long (but the run's last)."""
    import shutil

    from pareto_shev.model.files.powertrain_file import shipped_path

    text = (
        shipped_path("ddp_shev_start_stop")
        .read_text()
        .replace("min_on_s = 0.0", "min_on_s = 20.0")
        .replace("min_off_s = 0.0", "min_off_s = 10.0")
    )
    for f in shipped_path("ddp_shev").parent.glob("*.csv"):
        shutil.copy(f, tmp_path)
    (tmp_path / "car.toml").write_text(text)
    sc = dataclasses.replace(
        SC, powertrain=str(tmp_path / "car.toml"), controller=dataclasses.replace(SC.controller, objectives="energy")
    ).replace(duration_s=400)
    res = run_loop(sc, energy_kpi=False)
    on = res.trajectory.engine_on.iloc[:-1].to_numpy(bool)
    edges = np.flatnonzero(np.diff(on.astype(int))) + 1
    runs = np.diff(np.concatenate(([0], edges, [on.size])))
    states = on[np.concatenate(([0], edges))]
    assert res.summary["engine_starts"] >= 1
    for length, state in zip(runs[1:-1], states[1:-1]):  # whole periods (not the first nor the last)
        assert length >= (20 if state else 10), (length, state)
