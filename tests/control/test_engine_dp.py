"""The DP with the engine's state (``control.dp.engine_dp``) against brute force, and the always-on DP unchanged."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp.dp_terminal import PricedSoc, SocWindow
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.model.scenario_powertrain import powertrain_of

WINDOW_401 = DpSettings(soc_points=401, engine_points=21, soc_final=0.6, terminal=SocWindow())
"""A window end (the passes' arithmetic is what these tests compare, whatever the end)."""
SC = default_scenario().replace(
    powertrain="ddp_shev_start_stop",
    soc_initial=0.6,
    controller=dataclasses.replace(default_scenario().controller, soc_ref=0.6),
)


def brute_force(sc, demand, engine_grid, end_cost=lambda soc: 0.0, wear_price: float = 0.0):
    """The least fuel (+ ``end_cost`` of the final SOC, + ``wear_price`` times each step's wear) over every engine
    on/off sequence and every grid power, exact currents, e_{-1} = off."""
    pt, dt = powertrain_of(sc), sc.controller.dt_s
    b, start, life = pt.battery, pt.engine.start_fuel_g, pt.battery_life
    options = [None, *engine_grid]  # None: engine off
    best = np.inf
    for seq in itertools.product(options, repeat=len(demand)):
        soc, fuel, before_on, ok = sc.soc_initial, 0.0, False, True
        for d, p in zip(demand, seq):
            lo, hi = b.power_bounds_kw(soc, dt)
            pe = 0.0 if p is None else p
            if d - pe > hi + 1e-12:
                ok = False
                break
            pb = min(max(d - pe, lo), hi)
            if p is not None:
                fuel += float(pt.genset.fuel_gps(p)) * dt + (0.0 if before_on else start)
            current = b.current_a(pb, soc)
            if wear_price > 0:
                fuel += wear_price * float(life.step_wear(np.array([float(current)]), dt, b.capacity_c / 3600.0)[0])
            soc -= current * dt / b.capacity_c
            before_on = p is not None
        if ok and b.soc_min <= soc <= b.soc_max:
            best = min(best, fuel + end_cost(soc))
    return best


@pytest.mark.parametrize("demand", [[20.0, 80.0, 20.0, 80.0], [5.0, 60.0, 60.0, -20.0], [-10.0, 10.0, 45.0, 0.0]])
def test_the_engine_dp_finds_the_brute_force_optimum(demand):
    demand = np.array(demand)
    settings = DpSettings(soc_points=4001, engine_points=6, soc_final=0.6, terminal=SocWindow(0.3))
    policy = dp_backward(SC, demand, settings)
    fuel, _ = policy.forward(demand, SC.soc_initial)
    assert fuel == pytest.approx(brute_force(SC, demand, policy.engine_grid), rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("end", [PricedSoc(), PricedSoc(stiffness_g_per_soc2=3e4, price_g_per_soc=900.0)])
@pytest.mark.parametrize("demand", [[20.0, 80.0, 20.0, 80.0], [5.0, 60.0, 60.0, -20.0], [-10.0, 10.0, 45.0, 0.0]])
def test_a_priced_end_is_the_brute_force_optimum_of_fuel_plus_its_price(demand, end):
    """The engine-state DP's own end (the final charge priced, no window) against brute force over every sequence,
    fuel plus the end's cost; and the default is that end."""
    demand = np.array(demand)
    policy = dp_backward(SC, demand, DpSettings(soc_points=4001, engine_points=6, soc_final=0.6, terminal=end))
    assert dp_backward(SC, demand, DpSettings(soc_points=11, engine_points=2, soc_final=0.6)).end == PricedSoc()
    d = policy.forward_detail(demand, SC.soc_initial)

    def end_cost(soc: float) -> float:
        return float(end.cost_g(np.array([soc]), 0.6, policy.pt)[0])

    total = d["fuel_g"] + end_cost(d["soc_final"])
    assert total == pytest.approx(brute_force(SC, demand, policy.engine_grid, end_cost), rel=1e-6, abs=1e-5)


def test_a_priced_end_brings_the_fuel_to_its_target_with_the_slope_at_the_end():
    """``end_price`` (lambda + 2 c (target - end)) brings the optimum's fuel at its own end to the fuel at the
    target: the priced DP's value at 0.6 equals a window DP's held at 0.6 +- 1e-4 (on a grid fine enough for so
    narrow a window), on 300 s of UDDS."""
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.model.speed_trace import check_drivable, drivable_trace

    demand = check_drivable(SC, drivable_trace(SC, load_cycle("udds")))[:300]
    priced = dp_backward(SC, demand, DpSettings(soc_points=2001, engine_points=61, soc_final=0.6))
    fuel, end = priced.forward(demand, 0.6)
    bound = len(demand) * float(priced.pt.genset.fuel_gps(priced.pt.genset.power_max_kw))
    at_target = fuel + priced.end_price(end, bound) * (0.6 - end)
    window = dp_backward(
        SC, demand, DpSettings(soc_points=6001, engine_points=61, soc_final=0.6, terminal=SocWindow(1e-4))
    )
    w_fuel, w_end = window.forward(demand, 0.6)
    assert abs(end - 0.6) > 5e-4  # the price moved the end, so the correction is exercised
    assert at_target == pytest.approx(w_fuel + 800.0 * (0.6 - w_end), rel=5e-4)


def edited(tmp_path, old, new):
    """The shipped ddp_shev_start_stop with one line edited, as a scenario."""
    from pareto_shev.model.files.powertrain_file import shipped_path

    text = shipped_path("ddp_shev_start_stop").read_text()
    assert old in text
    for f in shipped_path("ddp_shev").parent.glob("*.csv"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "car.toml").write_text(text.replace(old, new))
    return SC.replace(powertrain=str(tmp_path / "car.toml"))


def test_a_start_costs_its_fuel_and_staying_on_can_be_cheaper(tmp_path):
    """Between two demands the battery cannot supply, idling (0.18 g/s) beats stopping and restarting (1.3 g);
    with starts free the engine stops in between."""
    demand = np.array([80.0, 10.0, 80.0])
    settings = DpSettings(soc_points=4001, engine_points=12, soc_final=0.6, terminal=SocWindow(0.3))
    detail = dp_backward(SC, demand, settings).forward_detail(demand, 0.6)
    assert detail["engine_starts"] == 1 and detail["engine_on_s"] == 3.0
    free = edited(tmp_path, "start_fuel_g = 1.3", "start_fuel_g = 0.0")
    detail = dp_backward(free, demand, settings).forward_detail(demand, 0.6)
    assert detail["engine_starts"] == 2 and detail["engine_on_s"] == 2.0


def brute_force_timed(sc, demand, engine_grid, min_on, min_off):
    """As :func:`brute_force`, with minimum times in steps: a running engine younger than ``min_on`` cannot stop; a
    stopped one younger than ``min_off`` starts only where the battery alone cannot supply the step (forced)."""
    pt, dt = powertrain_of(sc), sc.controller.dt_s
    b, start = pt.battery, pt.engine.start_fuel_g
    best = np.inf
    for seq in itertools.product([None, *engine_grid], repeat=len(demand)):
        soc, fuel, on, age, ok = sc.soc_initial, 0.0, False, 10**6, True
        for d, p in zip(demand, seq):
            lo, hi = b.power_bounds_kw(soc, dt)
            want_on = p is not None
            if on and not want_on and age < min_on:
                ok = False
            if not on and want_on and age < min_off and d <= hi + 1e-12:
                ok = False
            pe = 0.0 if p is None else p
            if not ok or d - pe > hi + 1e-12:
                ok = False
                break
            pb = min(max(d - pe, lo), hi)
            if want_on:
                fuel += float(pt.genset.fuel_gps(p)) * dt + (0.0 if on else start)
            soc -= b.current_a(pb, soc) * dt / b.capacity_c
            age = age + 1 if want_on == on else 1
            on = want_on
        if ok and b.soc_min <= soc <= b.soc_max:
            best = min(best, fuel)
    return best


@pytest.mark.parametrize(("min_on_s", "min_off_s"), [(3.0, 0.0), (0.0, 2.0), (2.0, 3.0)])
def test_minimum_times_as_timer_states_find_the_brute_force_optimum(tmp_path, min_on_s, min_off_s):
    sc = edited(tmp_path, "min_on_s = 0.0\nmin_off_s = 0.0", f"min_on_s = {min_on_s}\nmin_off_s = {min_off_s}")
    settings = DpSettings(soc_points=4001, engine_points=5, soc_final=0.6, terminal=SocWindow(0.3))
    for demand in ([80.0, 10.0, 10.0, 80.0, 5.0], [5.0, 60.0, 0.0, 60.0, -10.0]):
        demand = np.array(demand)
        policy = dp_backward(sc, demand, settings)
        fuel, _ = policy.forward(demand, sc.soc_initial)
        expected = brute_force_timed(sc, demand, policy.engine_grid, int(min_on_s), int(min_off_s))
        assert fuel == pytest.approx(expected, rel=1e-6, abs=1e-6), demand


@pytest.mark.parametrize("powertrain", ["ddp_shev_start_stop", "paper_start_stop"])
def test_the_compiled_engine_dp_equals_its_numpy_reference(powertrain, tmp_path):
    from pareto_shev.control.dp.engine_dp import engine_dp_backward_numpy
    from pareto_shev.model.files.powertrain_file import shipped_path

    sc = SC
    if powertrain == "paper_start_stop":  # the paper's constant battery and affine genset, with start-stop
        text = (
            shipped_path("paper")
            .read_text()
            .replace("\n[battery]\n", "\n[genset.start_stop]\nstart_fuel_g = 0.7\n\n[battery]\n", 1)
        )
        (tmp_path / "p.toml").write_text(text)
        sc = default_scenario().replace(
            powertrain=str(tmp_path / "p.toml"),
            controller=dataclasses.replace(default_scenario().controller, power_balance="physical"),
        )
    _assert_backward_passes_agree(sc, engine_dp_backward_numpy, seed=3)


def _assert_backward_passes_agree(sc, reference, seed: int) -> None:
    """The compiled backward pass against ``reference`` on random demands, to the last bit, with a window end and
    with the priced one (negative end costs above the target: the pass's pruning by a lower bound must hold)."""
    from pareto_shev.control.dp.engine_dp import engine_dp_backward

    pt = powertrain_of(sc)
    demand = np.random.default_rng(seed).uniform(-30.0, 70.0, 120)
    grid = np.linspace(pt.battery.soc_min, pt.battery.soc_max, 301)
    for end in (SocWindow(0.01), PricedSoc()):
        terminal = end.cost_g(grid, sc.soc_initial, pt)
        fast = engine_dp_backward(sc, pt, demand, grid, 21, terminal, sc.soc_initial)
        ref = reference(sc, pt, demand, grid, 21, terminal, sc.soc_initial)
        assert fast.states == ref.states and fast.engine_before == ref.engine_before
        np.testing.assert_array_equal(fast.cost_to_go, ref.cost_to_go)


@pytest.mark.parametrize("powertrain", ["ddp_shev_start_stop", "paper_start_stop"])
def test_the_compiled_forward_pass_is_the_numpy_one_to_the_last_bit(powertrain, tmp_path):
    """The two-state forward pass (the KPI's, the planner's) against ``forward_detail_numpy`` on a whole UDDS, from
    three SOCs, on an OCV(SOC) battery and on the paper's constant one (its file with a start-stop table); and a
    trace the policy cannot finish raises the same one-line error."""
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.model.files.powertrain_file import shipped_path
    from pareto_shev.model.speed_trace import check_drivable, drivable_trace

    if powertrain == "paper_start_stop":
        path = tmp_path / "paper_ss.toml"
        path.write_text(shipped_path("paper").read_text() + "\n[genset.start_stop]\nstart_fuel_g = 0.4\n")
        sc = SC.replace(powertrain=str(path), soc_initial=0.6)
    else:
        sc = SC
    demand = check_drivable(sc, drivable_trace(sc, load_cycle("udds")))
    _assert_forward_passes_agree(dp_backward(sc, demand, WINDOW_401), demand)


def _assert_forward_passes_agree(policy, demand: np.ndarray) -> None:
    """``forward_detail`` (compiled) equals ``forward_detail_numpy`` from three SOCs, the engine starts at least
    once, and a trace the policy cannot finish raises the same one-line error from both."""
    from pareto_shev.errors import ConfigError

    for soc in (0.55, 0.6, 0.65):
        fast, ref = policy.forward_detail(demand, soc), policy.forward_detail_numpy(demand, soc)
        assert fast == ref
    assert ref["engine_starts"] >= 1
    with pytest.raises(ConfigError, match="no feasible split at t = ") as fast_error:
        policy.forward_detail(demand + 500.0, 0.6)
    with pytest.raises(ConfigError) as ref_error:
        policy.forward_detail_numpy(demand + 500.0, 0.6)
    assert str(fast_error.value) == str(ref_error.value)


@pytest.mark.parametrize(("min_on_s", "min_off_s"), [(3.0, 0.0), (0.0, 2.0), (2.0, 3.0), (5.0, 3.0)])
def test_the_compiled_timed_pass_equals_its_numpy_reference(tmp_path, min_on_s, min_off_s):
    """With minimum times (timer states), the compiled backward pass against the numpy one, to the last bit."""
    from pareto_shev.control.dp.engine_dp import EngineStates, engine_dp_backward_timed

    sc = edited(tmp_path, "min_on_s = 0.0\nmin_off_s = 0.0", f"min_on_s = {min_on_s}\nmin_off_s = {min_off_s}")
    assert EngineStates.of(powertrain_of(sc).engine, 1.0).count > 2
    _assert_backward_passes_agree(sc, engine_dp_backward_timed, seed=5)


@pytest.mark.parametrize(("min_on_s", "min_off_s"), [(3.0, 0.0), (0.0, 2.0), (5.0, 3.0)])
def test_the_compiled_timed_forward_pass_is_the_numpy_one_to_the_last_bit(tmp_path, min_on_s, min_off_s):
    """With minimum times, ``forward_detail`` (compiled) against ``forward_detail_numpy`` on a whole UDDS from three
    SOCs and both initial engine states; a trace it cannot finish raises the same one-line error."""
    from pareto_shev.model.cycles import load_cycle
    from pareto_shev.model.speed_trace import check_drivable, drivable_trace

    sc = edited(tmp_path, "min_on_s = 0.0\nmin_off_s = 0.0", f"min_on_s = {min_on_s}\nmin_off_s = {min_off_s}")
    demand = check_drivable(sc, drivable_trace(sc, load_cycle("udds")))
    # and a demand the battery alone cannot meet every 9 s, nothing between: a young engine would rather stop
    bursts = np.tile(np.concatenate(([60.0], np.zeros(8))), 30)
    bursty = dp_backward(sc, bursts, WINDOW_401)
    assert bursty.forward_detail(bursts, 0.6) == bursty.forward_detail_numpy(bursts, 0.6)
    for engine_on in (False, True):
        s = sc.replace(engine_on_initial=engine_on)
        policy = dp_backward(s, demand, WINDOW_401)
        assert policy.states.count > 2
        _assert_forward_passes_agree(policy, demand)
