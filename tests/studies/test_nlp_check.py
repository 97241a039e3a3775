"""The convexified controller against an independent solution of the ORIGINAL nonconvex P2.

IPOPT (casadi) solves the exact horizon problem (bilinear wheel power, exact battery current,
exact piecewise drivetrain) from several starts; the applied move's relative cost gap is
(J with u(0), P_b(0) pinned to the applied move - J*) / J*. The gap computation itself is checked
against brute force on a one-step horizon, where J* is a minimum over two numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from scipy.optimize import minimize  # noqa: E402

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.config.weights import Weights  # noqa: E402
from pareto_shev.control.interface import Observation  # noqa: E402
from pareto_shev.errors import ConfigError  # noqa: E402
from pareto_shev.model.cycles import load_cycle  # noqa: E402
from pareto_shev.studies.nlp_check import applied_move_gap, check_times, gap_study  # noqa: E402
from tests.helpers import with_controller  # noqa: E402


def launch_times(name: str, until: int) -> list[int]:
    c = load_cycle(name)
    return [t for t in range(1, min(c.steps, until)) if c.speed_mps[t] == 0 and c.speed_mps[t + 1] > 0]


@pytest.mark.parametrize("objectives", ["paper", "energy"])
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_applied_move_gap_below_1e_3(cycle, objectives):
    launches = launch_times(cycle, 210)
    times = sorted(set(launches + [t + 1 for t in launches] + [t + 2 for t in launches] + list(range(15, 210, 23))))
    sc = with_controller(default_scenario().replace(cycle=cycle, duration_s=240), objectives=objectives)
    records = gap_study(sc, times)
    assert len(records) == len(times)
    assert all(r.converged for r in records), [(r.t, r.status) for r in records if not r.converged]
    worst = max(records, key=lambda r: r.relative_gap)
    assert worst.relative_gap <= 1e-3, worst


@pytest.mark.parametrize(
    "weights",
    [
        pytest.param((0.2, 0.8, 0.0), marks=pytest.mark.slow),  # whole US06: every weighting in make test-slow
        pytest.param((0.05, 0.5, 0.45), marks=pytest.mark.slow),
        pytest.param((0.5, 0.5, 0.0), marks=pytest.mark.slow),
    ],
)
def test_energy_set_on_whole_us06_applies_the_optimum_of_its_own_problem(weights):
    """The states of the whole run a user makes (25 spread over US06, and the hard ones t = 111, 396, 469,
    477 s: braking at the current limit), at the weights where it was 4.2 % off."""
    sc = with_controller(default_scenario().replace(cycle="us06", weights=Weights(*weights)), objectives="energy")
    times = sorted(set(check_times(load_cycle("us06").speed_mps, 25)) | {111, 396, 469, 477})
    records = gap_study(sc, times)
    assert {r.t for r in records} == set(times)  # late states come from the whole run, not a truncated one
    assert all(r.converged for r in records), [(r.t, r.status) for r in records if not r.converged]
    worst = max(records, key=lambda r: r.relative_gap)
    assert worst.relative_gap <= 1e-3, worst
    assert max(r.gap_g for r in records) <= 0.01  # below 10 mg of fuel a step, whatever the cost's sign


def _exact_one_step_cost(sc, obs: Observation, w: Weights, u: float, pb: float) -> float:
    """The paper set's exact cost of a one-step plan, written out from the paper's formulas (independent of
    the casadi model): inf where a limit is broken."""
    veh, eng, bat, c = sc.vehicle, sc.engine, sc.battery, sc.controller
    eps, dt = c.regularisation, c.dt_s
    vp = obs.speed_mps + 0.5 * dt * u
    force = veh.mass_kg * u + veh.drag_coeff_n_per_mps2 * vp**2 + veh.mass_kg * veh.gravity_mps2 * veh.rolling_coeff
    pw = force * vp / 1000.0
    eta = veh.driveline_efficiency * veh.motor_efficiency
    elec = max(pw / eta if pw >= 0 else pw * eta, bat.power_min_kw)
    pe = elec - pb
    v1 = obs.speed_mps + dt * u
    disc = bat.open_circuit_voltage_v**2 - 4000.0 * bat.resistance_ohm * pb
    if not (0 <= pe <= eng.power_max_kw and bat.power_min_kw <= pb <= bat.power_max_kw and v1 >= 0 and disc > 0):
        return math.inf
    current = (bat.open_circuit_voltage_v - math.sqrt(disc)) / (2 * bat.resistance_ohm)
    soc1 = obs.soc - dt * current / bat.capacity_c
    es1 = obs.position_error_m + dt * (obs.speed_mps - obs.ref_speed_mps[0])
    track = c.q_position_per_m2 * es1**2 + c.q_speed_per_mps2 * (v1 - obs.ref_speed_mps[1]) ** 2
    fuel = dt * (eng.fuel_alpha_gps_per_kw * pe + eng.fuel_beta_gps)
    return (
        (w.alpha1 + eps) * (track + c.s_accel * u**2)
        + (w.alpha2 + eps) * c.r_fuel_per_g2 * fuel**2
        + (w.alpha3 + eps) * c.p_soc * (soc1 - c.soc_ref) ** 2
    )


def test_the_gap_of_a_known_instance_matches_brute_force():
    """With N = 1 the pinned problem has no freedom left: its cost is J(applied), and J* is the minimum of a
    function of two numbers, found here by a grid and a polish, without IPOPT."""
    sc = with_controller(default_scenario(), horizon_steps=1)
    w = Weights(0.4, 0.3, 0.3)
    obs = Observation(
        speed_mps=9.0, position_error_m=-1.5, soc=0.62, ref_speed_mps=np.array([9.5, 10.5]), grade=np.zeros(2)
    )
    b = sc.battery
    us, pbs = np.linspace(-3, 3, 241), np.linspace(b.power_min_kw, b.power_max_kw, 241)
    grid = np.array([[_exact_one_step_cost(sc, obs, w, u, p) for p in pbs] for u in us])
    i, j = np.unravel_index(np.argmin(grid), grid.shape)
    best = minimize(
        lambda x: _exact_one_step_cost(sc, obs, w, *x),
        [us[i], pbs[j]],
        method="Nelder-Mead",
        options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000},
    )
    j_star = best.fun
    for applied in [(float(best.x[0]), float(best.x[1])), (float(best.x[0]) + 0.4, float(best.x[1]) - 3.0)]:
        plan = (np.array([applied[0]]), np.array([applied[1]]))
        record = applied_move_gap(sc, obs, w, applied, plan)
        expected = (_exact_one_step_cost(sc, obs, w, *applied) - j_star) / abs(j_star)
        assert record.cost_optimal == pytest.approx(j_star, rel=1e-6)
        assert record.relative_gap == pytest.approx(expected, rel=1e-4, abs=1e-7)
    assert expected > 1e-3  # the second move is clearly worse, and the check says by how much


def test_nlp_check_command():
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    res = CliRunner().invoke(app, ["nlp-check", "--count", "3", "--duration", "60"])
    assert res.exit_code == 0, res.output
    assert "max relative cost gap" in res.output and "states" in res.output
    assert "first moves within" in res.output and "beyond 1e-3 at" in res.output


def test_the_move_summary_names_the_states_beyond_the_tolerance():
    from pareto_shev.studies.nlp_check import GapRecord, move_summary

    def record(t, du, dp, converged=True):
        return GapRecord(
            t=t,
            speed_mps=1.0,
            cost_optimal=1.0,
            cost_applied=1.0,
            relative_gap=0.0,
            absolute_gap=0.0,
            gap_g=0.0,
            accel_applied=0.5 + du,
            accel_optimal=0.5,
            battery_applied_kw=3.0 - dp,
            battery_optimal_kw=3.0,
            nlp_time_s=0.0,
            converged=converged,
        )

    summary = move_summary(
        [record(1, 2e-4, 5e-4), record(2, 0.0, 0.02), record(3, 4e-3, 0.0), record(4, 0.5, 0.5, converged=False)]
    )
    assert summary.states == 3 and summary.beyond == (2, 3)
    assert summary.max_accel_mps2 == pytest.approx(4e-3) and summary.max_battery_kw == pytest.approx(0.02)


def test_a_stalled_solve_is_reported_as_stalled_never_as_a_gap(monkeypatch):
    """IPOPT stopping short on the free problem: no gap is claimed (NaN), its status is kept, and the command's
    summary counts the state as stalled instead of folding it into the largest gap."""
    import dataclasses

    from pareto_shev.control.exact.exact_problem import ExactHorizonNlp
    from pareto_shev.studies.nlp_check import gap_summary

    real = ExactHorizonNlp.solve

    def stalled(self, starts, fix_first=None):
        sol = real(self, starts, fix_first)
        if fix_first is not None:
            return sol
        return dataclasses.replace(sol, cost=sol.cost + 1.0, success=False, status="Maximum_Iterations_Exceeded")

    sc = with_controller(default_scenario(), horizon_steps=1)
    w = Weights(0.4, 0.3, 0.3)
    obs = Observation(
        speed_mps=9.0, position_error_m=-1.5, soc=0.62, ref_speed_mps=np.array([9.5, 10.5]), grade=np.zeros(2)
    )
    monkeypatch.setattr(ExactHorizonNlp, "solve", stalled)
    record = applied_move_gap(sc, obs, w, (0.3, 5.0), (np.array([0.3]), np.array([5.0])))
    assert not record.converged and record.status == "Maximum_Iterations_Exceeded"
    assert np.isnan(record.relative_gap) and np.isnan(record.absolute_gap) and np.isnan(record.gap_g)
    # the stalled free solve ended above the applied plan, which (N = 1: nothing left free) is the lowest cost found
    assert record.optimum_source == "controller plan"
    ok = dataclasses.replace(record, converged=True, relative_gap=2e-4, optimum_source="ipopt")
    text = gap_summary([ok, record])
    assert "max relative cost gap 2.00e-04" in text and "stalled at 1 (no gap claimed there)" in text
    assert "where the optimal cost is" not in text  # a cost of its size: the ratio stands alone
    tiny = dataclasses.replace(ok, t=5, relative_gap=0.1, cost_optimal=6e-9, absolute_gap=6e-10)
    text = gap_summary([ok, tiny])
    assert "max relative cost gap 1.00e-01" in text and "at t = 5 s, where the optimal cost is 6.0e-09" in text


def test_on_a_start_stop_powertrain_the_exact_problem_is_solved_at_the_controllers_engine_pattern():
    """The controller's plan and IPOPT's optimum share the engine pattern: off steps give no engine power (the
    battery meets the whole demand), and the record carries the pattern; the gaps at converged states are small."""
    from pareto_shev.model.plant import Plant

    sc = with_controller(
        default_scenario().replace(
            powertrain="ddp_shev_start_stop", soc_initial=0.6, duration_s=170.0, weights=Weights(0.5, 0.5, 0.0)
        ),
        objectives="energy",
        soc_ref=0.6,
    )
    records = gap_study(sc, [29, 140])
    assert [len(r.engine_pattern) for r in records] == [sc.controller.horizon_steps] * 2
    assert sorted(r.engine_pattern[0] for r in records) == ["0", "1"]  # one state off, one running
    for r in records:
        if r.converged:
            assert r.relative_gap < 1e-3, r
    # an all-off pattern: IPOPT's first battery power is the whole electric demand of its first move
    from pareto_shev.simulation.energy_value import with_energy_price

    priced = with_energy_price(sc)
    obs = Observation(
        speed_mps=8.0, position_error_m=0.0, soc=0.6, ref_speed_mps=np.linspace(8.0, 9.0, 11), grade=np.zeros(11)
    )
    off = np.zeros(10)
    free = applied_move_gap(
        priced, obs, priced.weights, (0.1, 5.0), (np.full(10, 0.1), np.full(10, 5.0)), engine_on=off
    )
    assert free.converged and free.engine_pattern == "0" * 10
    demand = Plant(priced).electric_demand_kw(free.accel_optimal, 8.0, 0.0)
    assert free.battery_optimal_kw == pytest.approx(demand, abs=1e-5)
    on = applied_move_gap(
        priced, obs, priced.weights, (0.1, 5.0), (np.full(10, 0.1), np.full(10, 5.0)), engine_on=np.ones(10)
    )
    assert on.battery_optimal_kw < demand - 1.0  # with the engine allowed, it supplies part of the demand


def test_seeded_states_are_distinct_reproducible_and_within_the_run():
    speed = load_cycle("udds").speed_mps
    a, b = check_times(speed, 25, seed=7), check_times(speed, 25, seed=7)
    assert a == b and len(set(a)) == 25 and a == sorted(a)
    assert 0 <= a[0] and a[-1] < len(speed) - 1
    assert check_times(speed, 25, seed=8) != a
    assert max(check_times(speed, 10, until=100, seed=1)) < 100
    with pytest.raises(ConfigError, match="count: must be a whole number of states from 1 to the 100 steps"):
        check_times(speed, 200, until=100, seed=1)
    with pytest.raises(ConfigError, match="seed: must be a non-negative integer, got -1"):
        check_times(speed, 5, seed=-1)


def test_a_negative_seed_is_one_line_and_exit_2():
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    result = CliRunner().invoke(app, ["nlp-check", "--seed", "-1", "--duration", "30", "--count", "3"])
    assert result.exit_code == 2, result.output
    assert "seed: must be a non-negative integer, got -1" in result.output
    assert "Traceback" not in result.output
