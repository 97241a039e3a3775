"""A genset that takes time to answer (``[genset.response]``, FASTSim's ramp): the recursion, the file's errors, the
plant, the controller's horizon and the FASTSim importer."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml

from pareto_shev.config.scenario import default_scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.genset_response import InstantResponse, RampResponse, ramp_response
from pareto_shev.model.files.fastsim_import import fastsim_to_powertrain
from pareto_shev.model.files.powertrain_file import load_powertrain, powertrain_from_data
from pareto_shev.model.plant import Plant, PlantState
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.evaluation import run
from tests.helpers import with_controller

SMALL = Path(__file__).parents[1] / "data" / "fastsim_small_hybrid.yaml"


def recursion(delivered: np.ndarray, on: np.ndarray, lag: float, init: float, pmax: float, dt: float) -> np.ndarray:
    """P_avail,k = min(P_max, max(P_init, P_k-1 + P_max dt / lag)) written out independently (0 while off)."""
    out, before = np.zeros(len(delivered)), 0.0
    for k in range(len(delivered)):
        out[k] = min(pmax, max(init, before + pmax * dt / lag)) if on[k] else 0.0
        before = delivered[k] if on[k] else 0.0
    return out


def test_the_ramp_is_fastsims_recursion_and_its_default_initial_power():
    r = ramp_response(6.1, 54.7)
    assert r.power_init_kw == pytest.approx(54.7 / 6.1)
    assert r.available_kw(0.0, 1.0, 54.7) == pytest.approx(54.7 / 6.1)
    assert r.available_kw(20.0, 1.0, 54.7) == pytest.approx(20.0 + 54.7 / 6.1)
    assert r.available_kw(50.0, 1.0, 54.7) == 54.7
    assert r.available_kw(0.0, 2.0, 54.7) == pytest.approx(2 * 54.7 / 6.1)  # the ramp per step grows with dt
    big = ramp_response(6.1, 54.7, power_init_kw=30.0)
    assert big.available_kw(5.0, 1.0, 54.7) == 30.0  # from rest it may jump to P_init
    assert ramp_response(0.5, 54.7).power_init_kw == 54.7  # P_max x 1 s / lag, at most P_max
    delivered = np.array([3.0, 9.0, 20.0, 0.0, 40.0])
    along = r.available_along(delivered, 1.0, 54.7)
    assert np.allclose(along, recursion(delivered, np.ones(5, bool), 6.1, 54.7 / 6.1, 54.7, 1.0))
    assert InstantResponse().available_kw(0.0, 1.0, 54.7) == 54.7


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("genset.response.ramp_lag_s", 0.0, r"ramp_lag_s: 0.0 is outside \(0"),
        ("genset.response.ramp_lag_s", -1.0, r"ramp_lag_s: -1.0 is outside \(0"),
        ("genset.response.ramp_lag_s", math.nan, "ramp_lag_s: must be a finite number, got nan"),
        ("genset.response.power_init_kw", 0.0, r"power_init_kw: 0.0 is outside \(0"),
        ("genset.response.power_init_kw", math.nan, "power_init_kw: must be a finite number"),
        ("genset.response.power_init_kw", 80.0, "power_init_kw: 80.0 kW is above the genset's power_max_kw"),
        ("genset.response.lag", 6.1, r"\[genset.response\] lag: unknown field"),
    ],
)
def test_a_bad_response_is_one_line_naming_the_field(field, value, message):
    fields = (("genset.response.ramp_lag_s", 6.1), (field, value)) if "lag_s" not in field else ((field, value),)
    with pytest.raises(ConfigError, match=message) as err:
        load_powertrain("ddp_shev", fields)
    assert "\n" not in str(err.value) and "genset.response" in str(err.value)


def test_no_response_is_instant_and_the_shipped_files_have_none():
    for name in ("ddp_shev", "ddp_shev_start_stop"):
        assert isinstance(load_powertrain(name).genset_response, InstantResponse)
    assert isinstance(resolve_case(default_scenario()).powertrain.genset_response, InstantResponse)


def test_the_plant_delivers_at_most_the_ramp_and_the_battery_gives_the_rest():
    sc = default_scenario().replace(powertrain="ddp_shev", powertrain_fields=(("genset.response.ramp_lag_s", 6.1),))
    plant = Plant(sc)
    pmax = plant.pe_max
    state = PlantState(0.0, 15.0, 0.6, engine_power_kw=0.0)
    nxt, rec = plant.step(state, 1.0, 0.0, 0.0)  # the engine asked for everything (battery command 0)
    assert rec.engine_available_kw == pytest.approx(pmax / 6.1)
    assert rec.engine_power_kw <= rec.engine_available_kw + 1e-12
    assert rec.battery_power_kw == pytest.approx(
        plant.electric_demand_kw(rec.accel_mps2, 15.0, 0.0) - rec.engine_power_kw
    )
    assert nxt.engine_power_kw == rec.engine_power_kw
    _, rec2 = plant.step(nxt, 1.0, 0.0, 0.0)
    assert rec2.engine_available_kw == pytest.approx(rec.engine_power_kw + pmax / 6.1)
    instant = Plant(default_scenario().replace(powertrain="ddp_shev"))
    _, rec3 = instant.step(state, 1.0, 0.0, 0.0)
    assert rec3.engine_available_kw == pmax and rec3.engine_power_kw > rec.engine_power_kw


@pytest.mark.parametrize("powertrain", ["ddp_shev", "ddp_shev_start_stop"])
def test_no_step_of_a_closed_loop_delivers_more_than_the_recursion_allows(powertrain):
    """US06's first 150 s with a 6.1 s lag: every step's engine power within P_avail (the recursion recomputed here
    from the trajectory), the trajectory's P_avail that recursion, and the ramp binds somewhere."""
    sc = default_scenario().replace(
        powertrain=powertrain, cycle="US06", duration_s=150.0, powertrain_fields=(("genset.response.ramp_lag_s", 6.1),)
    )
    sc = with_controller(sc, objectives="energy")
    result = run(sc, energy_kpi=False)
    assert result.ok
    tr = result.trajectory.iloc[:-1]
    pe, on = tr.engine_power_kw.to_numpy(float), tr.engine_on.to_numpy(bool)
    pmax = resolve_case(sc).powertrain.genset.power_max_kw
    allowed = recursion(pe, on, 6.1, pmax / 6.1, pmax, 1.0)
    assert np.all(pe <= allowed + 1e-9)
    assert np.allclose(tr.engine_available_kw.to_numpy(float), allowed, rtol=0, atol=1e-12)
    assert np.any(allowed < pmax - 1.0)  # the ramp is below the maximum at some step the engine runs
    rises = np.diff(pe)
    assert rises.max() <= pmax / 6.1 + 1e-9


def test_an_instant_run_records_no_available_power_column():
    sc = default_scenario().replace(powertrain="ddp_shev", duration_s=20.0)
    result = run(with_controller(sc, objectives="energy"), energy_kpi=False)
    assert "engine_available_kw" not in result.trajectory.columns


def test_the_importer_carries_the_fuel_converters_ramp():
    data = yaml.safe_load(SMALL.read_text())
    data_fc = data["pt_type"]["HEV"]["fc"]
    data_fc["pwr_ramp_lag_seconds"] = 6.1
    data_fc["pwr_out_max_init_watts"] = 60000.0 / 6.1
    result = fastsim_to_powertrain(data, "small.yaml", b"raw")
    pt = powertrain_from_data(tomllib.loads(result.toml), Path("small.toml"))
    assert isinstance(pt.genset_response, RampResponse)
    assert pt.genset_response.ramp_lag_s == 6.1
    assert pt.genset_response.power_init_kw == pytest.approx(60.0 / 6.1 * 0.95)  # shaft power x generator eff.
    assert "ramp" not in result.warning
    del data_fc["pwr_ramp_lag_seconds"]
    pt = powertrain_from_data(tomllib.loads(fastsim_to_powertrain(data, "s.yaml", b"raw").toml), Path("s.toml"))
    assert isinstance(pt.genset_response, InstantResponse)


@pytest.mark.parametrize("vehicle", ["2016_TOYOTA_Prius_Two", "2021_Hyundai_Sonata_Hybrid_Blue_thrml"])
def test_fastsims_prius_and_sonata_import_with_their_ramp(vehicle):
    pytest.importorskip("fastsim")
    pt = load_powertrain(f"fastsim:{vehicle}")
    assert isinstance(pt.genset_response, RampResponse) and pt.genset_response.ramp_lag_s == 6.1
    assert pt.genset_response.power_init_kw == pytest.approx(pt.genset.power_max_kw / 6.1, rel=1e-9)


def test_the_exact_problem_bounds_its_engine_powers_by_the_same_recursion():
    """nlp-check's exact problem: one row on P_e,0 (at most P_avail,0 from the measured power) and one per later
    step (the rise at most the ramp); an energy-set plan that meets a steep demand from the engine alone at the
    first step breaks them, the same plan on the instant genset does not."""
    pytest.importorskip("casadi")
    from pareto_shev.control.exact.exact_problem import ExactHorizonProblem
    from pareto_shev.control.interface import observation_at
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.simulation.energy_value import with_energy_price

    def problem(fields):
        sc = default_scenario().replace(powertrain="ddp_shev", powertrain_fields=fields)
        sc = with_energy_price(with_controller(sc, objectives="energy"), load_cycle("US06"))
        return ExactHorizonProblem(sc), sc

    ramped, sc = problem((("genset.response.ramp_lag_s", 6.1),))
    instant, _ = problem(())
    n = sc.controller.horizon_steps
    assert ramped.lbg.size == instant.lbg.size + n
    obs = observation_at(load_cycle("US06"), 0, n, 20.0, 0.0, 0.6, engine_power_kw=0.0)
    accel, battery = np.full(n, 1.0), np.zeros(n)  # the engine gives everything: far above P_init at k = 0
    par_r, par_i = ramped.parameters(obs, sc.weights), instant.parameters(obs, sc.weights)
    assert ramped.max_violation(par_r, accel, battery) > 5.0
    assert instant.max_violation(par_i, accel, battery) < 1e-9


def _dp_case(lag: float | None, current_max_a: float = 150.0):
    fields = [("battery.current_max_a", current_max_a)]
    if lag:
        fields.append(("genset.response.ramp_lag_s", lag))
    return resolve_case(
        default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6, powertrain_fields=tuple(fields))
    )


def test_the_ramped_dp_with_every_power_reachable_is_the_instant_dp():
    """The ramped DP's kernel with a reach that never binds: every state's cost-to-go is the instant DP's."""
    from pareto_shev.control.dp import soc_dp_kernels as kernels
    from pareto_shev.control.dp.soc_dp import DpSettings, _Bounds, battery_rows, dp_backward

    case = _dp_case(None)
    demand = np.array([5.0, 30.0, 45.0, 60.0, 20.0, -10.0, 35.0, 50.0])
    settings = DpSettings(soc_points=301, engine_points=21, soc_final=0.6, soc_final_tolerance=0.01)
    instant = dp_backward(case, demand, settings)
    grid, engine, pt = instant.soc_grid, instant.engine_grid, case.powertrain
    ctg = np.empty((demand.size + 1, engine.size, grid.size))
    ctg[-1] = instant.cost_to_go[-1][None, :]
    b = _Bounds.of(pt.battery, grid, 1.0)
    fuel = pt.genset.fuel_gps(engine) * 1.0
    rows = battery_rows(pt.battery, grid, b)
    every = np.full(engine.size, engine.size - 1)
    step = float(grid[1] - grid[0])
    kernels.ramp_backward_pass(
        grid,
        step,
        demand,
        engine,
        fuel,
        b.lo,
        b.hi,
        *rows,
        b.row,
        1.0,
        pt.battery.capacity_c,
        ctg,
        every,
        instant.wear_terms(),
    )
    assert np.allclose(ctg, instant.cost_to_go[:, None, :], rtol=0, atol=1e-9)


def test_the_ramped_dp_against_brute_force_on_a_short_trace():
    """Six steps, seven engine powers: every sequence the ramp (rounded up to the grid) allows, its exact fuel and
    end SOC; the ramped DP's run is one of them, ends in the window and costs within 0.2 % of the best of them that
    ends there; the instant DP is below both (it is a relaxation)."""
    import itertools

    from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward

    case = _dp_case(12.0)
    pt = case.powertrain
    demand = np.array([8.0, 30.0, 40.0, 40.0, 25.0, 10.0])
    settings = DpSettings(soc_points=2001, engine_points=7, soc_final=0.6, soc_final_tolerance=0.003)
    policy = dp_backward(case, demand, settings)
    fuel_dp, end_dp = policy.forward(demand, 0.6)
    engine, reach, b = policy.engine_grid, policy.reach, pt.battery
    assert reach[0] < engine.size - 1  # the ramp binds from rest
    best = math.inf
    for seq in itertools.product(range(engine.size), repeat=demand.size):
        state, soc, fuel, ok = 0, 0.6, 0.0, True
        for t, j in enumerate(seq):
            lo, hi = b.power_bounds_kw(soc, 1.0)
            pb = demand[t] - engine[j]
            if j > reach[state] or pb > hi + 1e-12:
                ok = False
                break
            pb = max(pb, lo)
            fuel += float(pt.genset.fuel_gps(engine[j]))
            soc -= float(b.current_a(pb, soc)) / b.capacity_c
            state = j
        if ok and abs(soc - 0.6) <= 0.003:
            best = min(best, fuel)
    assert math.isfinite(best)
    assert abs(end_dp - 0.6) <= 0.003 + 1e-9
    assert best - 1e-9 <= fuel_dp <= best * 1.002
    instant = dp_backward(_dp_case(None), demand, settings)
    assert instant.forward(demand, 0.6)[0] <= best + 1e-9


def test_the_ramped_dp_bounds_the_closed_loop_at_its_own_final_soc():
    """On the demands of a closed loop with a 12 s lag at 150 A (US06's first 200 s): the ramped DP, from the run's
    initial to its final SOC, burns no more than the run and no less than the instant DP. On a grid fine enough for a
    200 s segment that swings the SOC by 0.045 (1001 x 241; at the KPI's whole-cycle grid, 501 x 61, the instant DP
    itself is 0.13 % above this run: that grid resolves whole cycles, not such segments)."""
    from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.model.speed_trace import SpeedTrace, electric_demands_kw

    fields = (("battery.current_max_a", 150.0), ("genset.response.ramp_lag_s", 12.0))
    sc = default_scenario().replace(powertrain="ddp_shev", cycle="US06", duration_s=200.0, powertrain_fields=fields)
    result = run(with_controller(sc, objectives="energy"), energy_kpi=False)
    tr = result.trajectory
    cyc = load_cycle("US06").resampled(1.0).truncated(200.0)
    demand = electric_demands_kw(resolve_case(sc), SpeedTrace("run", 1.0, tr.speed_mps.to_numpy(float), cyc.grade, cyc))
    start, end = float(tr.soc.iloc[0]), float(tr.soc.iloc[-1])
    settings = DpSettings(soc_points=1001, engine_points=241, soc_final=end, soc_final_tolerance=0.0005)
    ramped = dp_backward(resolve_case(sc), demand, settings).forward(demand, start)
    instant = dp_backward(resolve_case(sc.replace(powertrain_fields=fields[:1])), demand, settings).forward(
        demand, start
    )
    assert abs(ramped[1] - end) <= 0.0005 + 1e-9
    assert instant[0] - 1e-6 <= ramped[0] <= result.summary["fuel_g"]


def test_the_dp_baseline_drives_a_ramped_genset_within_its_ramp():
    """The DP baseline (``baselines.dp.solve_dp``) on a ramped genset: the plant's powers within the recursion, the
    drive's fuel at least the ramped DP's prediction less its grid error, and above the instant DP's own drive."""
    from pareto_shev.baselines.dp import solve_dp
    from pareto_shev.control.dp.soc_dp import DpSettings
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.model.speed_trace import drivable_trace

    fields = (("battery.current_max_a", 150.0), ("genset.response.ramp_lag_s", 12.0))
    sc = default_scenario().replace(powertrain="ddp_shev", cycle="US06", duration_s=120.0, soc_initial=0.6)
    cyc = load_cycle("US06").resampled(1.0).truncated(120.0)
    trace = drivable_trace(resolve_case(sc.replace(powertrain_fields=fields[:1])), cyc)
    settings = DpSettings(soc_points=401, engine_points=61, soc_final=0.6)
    ramped = solve_dp(sc.replace(powertrain_fields=fields), trace, settings)
    instant = solve_dp(sc.replace(powertrain_fields=fields[:1]), trace, settings)
    tr = ramped.trajectory.iloc[:-1]
    pe, on = tr.engine_power_kw.to_numpy(float), tr.engine_on.to_numpy(bool)
    pmax = resolve_case(sc).powertrain.genset.power_max_kw
    assert np.all(pe <= recursion(pe, on, 12.0, pmax / 12.0, pmax, 1.0) + 1e-9)
    assert not tr.accel_cut.any()
    assert ramped.summary["fuel_g"] > instant.summary["fuel_g"]
    assert abs(ramped.summary["fuel_g"] - ramped.summary["dp_predicted_fuel_g"]) < 0.01 * ramped.summary["fuel_g"]


def test_a_sweep_stores_the_available_power_of_a_ramped_genset():
    """A study's stored trajectory keeps ``engine_available_kw`` for a genset with a response (an independent check
    reads the recursion from the files), and stores no such column for an instant one."""
    from pareto_shev.simulation.trajectory_files import from_npz_bytes
    from pareto_shev.studies.runner import execute_run, make_spec

    for fields, present in (((("genset.response.ramp_lag_s", 6.1),), True), ((), False)):
        sc = default_scenario().replace(powertrain="ddp_shev", duration_s=30.0, powertrain_fields=fields)
        sc = with_controller(sc, objectives="paper")
        record, data = execute_run(make_spec(0, sc, sc.weights, "list", energy_kpi=False))
        assert record["status"] == "ok", record.get("message")
        assert ("engine_available_kw" in from_npz_bytes(data).columns) == present
