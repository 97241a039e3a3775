"""The engine-state DP with a wear price (``control.dp.engine_dp``): brute force over every on/off sequence and grid
power with the wear priced (``test_engine_dp.brute_force``), the compiled passes against their numpy references,
and a start-stop run above its Lagrangian bound (``simulation.wear_bound``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.control.dp.dp_terminal import PricedSoc, SocWindow
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.model.scenario_powertrain import powertrain_of
from tests.control.test_engine_dp import SC, WINDOW_401, brute_force, edited

PRICE = 3e6  # g per unit of life: 3 g/ppm, a price that moves the optimum (docs/battery-life.md)


@pytest.mark.parametrize("demand", [[20.0, 80.0, 20.0, 80.0], [5.0, 60.0, 60.0, -20.0], [-10.0, 10.0, 45.0, 0.0]])
def test_the_priced_engine_dp_finds_the_brute_force_optimum(demand):
    demand = np.array(demand)
    settings = DpSettings(
        soc_points=4001, engine_points=6, soc_final=0.6, terminal=SocWindow(0.3), wear_price_g_per_life=PRICE
    )
    policy = dp_backward(SC, demand, settings)
    cost, _ = policy.forward(demand, SC.soc_initial)
    expected = brute_force(SC, demand, policy.engine_grid, wear_price=PRICE)
    assert cost == pytest.approx(expected, rel=1e-6, abs=1e-6)
    unpriced = dp_backward(SC, demand, dataclasses.replace(settings, wear_price_g_per_life=0.0))
    assert cost > unpriced.forward(demand, SC.soc_initial)[0]  # the price is in the cost, not beside it


@pytest.mark.parametrize("times", [None, (3.0, 2.0)])
def test_the_priced_compiled_passes_equal_their_numpy_references(tmp_path, times):
    from pareto_shev.control.dp.engine_dp import engine_dp_backward, engine_dp_backward_numpy, engine_dp_backward_timed

    sc = SC
    reference = engine_dp_backward_numpy
    if times is not None:
        sc = edited(tmp_path, "min_on_s = 0.0\nmin_off_s = 0.0", f"min_on_s = {times[0]}\nmin_off_s = {times[1]}")
        reference = engine_dp_backward_timed
    pt = powertrain_of(sc)
    demand = np.random.default_rng(11).uniform(-30.0, 70.0, 120)
    grid = np.linspace(pt.battery.soc_min, pt.battery.soc_max, 301)
    for end in (SocWindow(0.01), PricedSoc()):
        terminal = end.cost_g(grid, sc.soc_initial, pt)
        fast = engine_dp_backward(sc, pt, demand, grid, 21, terminal, sc.soc_initial, end, PRICE)
        if times is None:
            ref = reference(sc, pt, demand, grid, 21, terminal, sc.soc_initial, PRICE)
        else:
            ref = reference(sc, pt, demand, grid, 21, terminal, sc.soc_initial, None, PRICE)
        np.testing.assert_allclose(fast.cost_to_go, ref.cost_to_go, rtol=1e-12, atol=1e-9)
        plain = engine_dp_backward(sc, pt, demand, grid, 21, terminal, sc.soc_initial, end)
        assert (fast.cost_to_go[:, 0] > plain.cost_to_go[:, 0]).any()
    policy = dp_backward(sc, demand, dataclasses.replace(WINDOW_401, wear_price_g_per_life=PRICE))
    for soc in (0.55, 0.6):
        fast_run, ref_run = policy.forward_detail(demand, soc), policy.forward_detail_numpy(demand, soc)
        assert fast_run["engine_starts"] == ref_run["engine_starts"]
        assert fast_run["fuel_g"] == pytest.approx(ref_run["fuel_g"], rel=1e-12)
        assert fast_run["soc_final"] == pytest.approx(ref_run["soc_final"], abs=1e-12)


@pytest.mark.parametrize("price", [pytest.param(0.0, marks=pytest.mark.slow), 1.0])
def test_a_start_stop_run_is_not_below_its_wear_bound(price):
    """The Lagrangian bound (the DP's least fuel at the run's wear) on the start-stop powertrain, whose engine-state
    DP now carries the wear: a run's fuel is not below it by more than 0.1 %."""
    import pareto_shev as ps
    from pareto_shev.simulation.wear_bound import wear_bound

    sc = scenario_from_dict(
        {
            "powertrain": "ddp_shev_start_stop",
            "duration_s": 150,
            "soc_initial": 0.6,
            "weights": [0.2, 0.8, 0.0],
            "controller": {"objectives": "energy", "soc_ref": 0.6, "energy": {"wear_price_g_per_ppm": price}},
        }
    )
    result = ps.run(sc)
    bound = wear_bound(sc, result.trajectory)
    assert bound.bound_g >= bound.per_price[0.0] - 1e-9
    assert bound.above_bound_pct >= -0.1, bound
    assert bound.fuel_g == pytest.approx(result.summary["fuel_g"], rel=1e-12)
