"""The exact problem on a tabulated motor map, solved one pattern of map cells at a time
(``control.exact.exact_cells``): against brute force on a two-step horizon (its optimum, and the gap of a move held
off it on purpose), and at a state of a closed loop where the optimum holds the motor's torque on a grid line
of the map and IPOPT on the interpolants stops short."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("casadi")

from scipy.optimize import minimize  # noqa: E402

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.config.weights import Weights  # noqa: E402
from pareto_shev.control.exact import exact_cells  # noqa: E402
from pareto_shev.control.exact.exact_problem import ExactHorizonNlp  # noqa: E402
from pareto_shev.control.interface import Observation  # noqa: E402
from pareto_shev.model.components.road_load import road_force_n  # noqa: E402
from pareto_shev.model.components.vehicle import speed_factor  # noqa: E402
from pareto_shev.model.scenario_powertrain import resolve_case  # noqa: E402
from pareto_shev.simulation.energy_value import with_energy_price  # noqa: E402
from pareto_shev.simulation.evaluation import run  # noqa: E402
from pareto_shev.studies.nlp_check import applied_move_gap  # noqa: E402


def ddp_scenario(objectives: str, weights: Weights, **controller):
    sc = default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6, weights=weights)
    sc = sc.replace(controller=replace(sc.controller, soc_ref=0.6, objectives=objectives, **controller))
    return with_energy_price(sc)


def brute_minimum(cost, lows, highs, counts, keep: int = 5) -> float:
    """The least of ``cost`` over a grid, polished by Nelder-Mead from the ``keep`` best grid points (no IPOPT,
    no cells: the map read by its interpolation directly)."""
    axes = [np.linspace(lo, hi, m) for lo, hi, m in zip(lows, highs, counts)]
    values = sorted((cost(np.array(z)), z) for z in itertools.product(*axes))
    polished = [
        minimize(
            cost,
            np.array(z),
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-15, "maxiter": 5000, "adaptive": True},
        ).fun
        for _, z in values[:keep]
    ]
    return min(polished + [values[0][0]])


@pytest.mark.parametrize(
    "objectives,weights", [("energy", Weights(0.5, 0.5, 0.0)), ("paper", Weights(0.33, 0.33, 0.34))]
)
def test_two_step_optimum_and_a_held_off_moves_gap_match_brute_force(objectives, weights):
    sc = ddp_scenario(objectives, weights, horizon_steps=2)
    obs = Observation(
        speed_mps=11.0, position_error_m=0.5, soc=0.6, ref_speed_mps=np.array([11.0, 11.5, 12.0]), grade=np.zeros(3)
    )
    nlp = ExactHorizonNlp(sc, obs, sc.weights)

    def cost(z: np.ndarray) -> float:
        u, pb = z[:2], z[2:]
        return nlp.cost(u, pb) if nlp.max_violation(u, pb) <= 1e-9 else 1e9

    j_star = brute_minimum(cost, [-0.6, -0.6, -20.0, -20.0], [1.0, 1.0, 20.0, 20.0], [9, 9, 17, 17])
    plan = (np.array([0.2, 0.2]), np.array([0.0, 0.0]))
    applied = (0.2 + 0.35, -6.0)  # well off the optimum on purpose
    record = applied_move_gap(sc, obs, sc.weights, applied, plan)
    assert record.converged and record.status.startswith("Solve_Succeeded"), record.status
    assert record.cost_optimal <= j_star + 1e-9 * abs(j_star)  # never above what brute force finds
    assert record.cost_optimal == pytest.approx(j_star, rel=1e-7, abs=1e-12)
    pinned = brute_minimum(
        lambda z: cost(np.array([applied[0], z[0], applied[1], z[1]])), [-0.6, -20.0], [1.0, 20.0], [21, 31]
    )
    assert record.cost_applied == pytest.approx(pinned, rel=1e-8, abs=1e-12)
    expected = (pinned - j_star) / abs(j_star)
    assert expected > 1e-2  # the check sees a move this far off, and says by how much
    assert record.relative_gap == pytest.approx(expected, rel=1e-6)
    assert record.optimum_source == "ipopt"


def motor_torques(sc, obs, accel: np.ndarray) -> np.ndarray:
    """The motor torque of each step of a plan [N m] (motoring; generating: the motor's share of braking)."""
    pt, c = resolve_case(sc).powertrain, sc.controller
    kappa, v, out = speed_factor(c.wheel_power_speed, c.dt_s), obs.speed_mps, []
    c0 = pt.road_load.constant_n(obs.grade[: c.horizon_steps])
    for k, u in enumerate(accel):
        vp = v + kappa * u
        pw = road_force_n(pt.road_load, u, vp, c0[k]) * vp
        mech = pw / pt.driveline_efficiency if pw >= 0 else pt.motor_brake_share * pt.driveline_efficiency * pw
        out.append(mech / (vp * pt.final_drive_ratio / pt.wheel_radius_m))
        v += c.dt_s * u
    return np.array(out)


@pytest.fixture(scope="module")
def cruise_state():
    """UDDS t = 255 s on ddp_shev (energy set, 0.5/0.5/0): a cruise where the exact optimum holds the torque on
    the map's 30 N m grid line."""
    sc = ddp_scenario("energy", Weights(0.5, 0.5, 0.0)).replace(duration_s=256)
    captured = {}

    def grab(t, obs, decision, rec):
        if t == 255:
            captured["state"] = (obs, (decision.plan_accel.copy(), decision.plan_battery_kw.copy()))

    run(sc, on_step=grab, energy_kpi=False)
    return sc, *captured["state"]


def test_on_a_grid_line_the_cells_converge_where_ipopt_on_the_interpolants_stops_short(cruise_state):
    sc, obs, plan = cruise_state
    nlp = ExactHorizonNlp(sc, obs, sc.weights)
    cells = nlp.solve([plan])
    on_interpolants = nlp.problem.solve(nlp.par, [plan])
    assert cells.success and cells.status == "Solve_Succeeded" and cells.patterns > 1
    # IPOPT on the interpolants, from the same start: no answer, or one far above
    assert not on_interpolants.success or cells.cost < on_interpolants.cost - 1e-3 * abs(cells.cost)
    assert nlp.max_violation(cells.accel, cells.battery_kw) <= 1e-6
    grid = np.asarray(resolve_case(sc).powertrain.motor.efficiency.y)
    torques = motor_torques(sc, obs, cells.accel)
    on_line = np.min(np.abs(torques[:, None] - grid[None, 1:]), axis=1) < 1e-6  # on a grid line, torque 0 aside
    assert on_line.any(), torques


def test_a_search_stopped_before_it_ends_is_not_claimed(cruise_state, monkeypatch):
    sc, obs, plan = cruise_state
    monkeypatch.setattr(exact_cells, "MAX_MOVES", 0)
    record = applied_move_gap(sc, obs, sc.weights, (float(plan[0][0]), float(plan[1][0])), plan)
    assert not record.converged and "cell search stopped unfinished" in record.status
    assert np.isnan(record.relative_gap) and np.isnan(record.gap_g)


def test_charging_at_rest_the_split_is_the_exact_optimums():
    # ddp_shev, UDDS t = 152 s: standing, the engine charging; the split between engine and battery is flat in
    # cost, so any error of the QP's model at the plan moves it (a fixed 1e-5 g/kW^2 on top of the genset's own
    # curvature did by 0.023 kW here, 0.1 kW at launches; without the current's SOC slope 1.3e-3 kW remained);
    # the controller's move is within 1e-3 kW of the exact optimum's (8e-5 kW measured)
    sc = ddp_scenario("energy", Weights(0.5, 0.5, 0.0)).replace(duration_s=153)
    captured = {}

    def grab(t, obs, decision, rec):
        if t == 152:
            captured["state"] = (obs, decision)

    run(sc, on_step=grab, energy_kpi=False)
    obs, decision = captured["state"]
    assert decision.battery_power_kw < -1.0 and abs(obs.speed_mps) < 1e-9
    plan = (decision.plan_accel.copy(), decision.plan_battery_kw.copy())
    record = applied_move_gap(sc, obs, sc.weights, (decision.accel_mps2, decision.battery_power_kw), plan)
    assert record.converged, record.status
    assert abs(record.battery_applied_kw - record.battery_optimal_kw) < 1e-3, record
