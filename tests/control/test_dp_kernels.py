"""The compiled DP (``control.dp.soc_dp_kernels``) against the numpy formulation it replaced
(``control.dp.soc_dp._backward_stage``, ``DpPolicy.forward_numpy``), for a battery that does not depend on the SOC
and for one that does: the backward pass to rounding (it interpolates with one weight per row and engine
power), the forward pass to the last bit."""

from __future__ import annotations

import numpy as np
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp import soc_dp as dp
from pareto_shev.control.dp.soc_dp_kernels import interp
from pareto_shev.model.scenario_powertrain import powertrain_of
from pareto_shev.model.speed_trace import check_drivable, drivable_trace
from pareto_shev.simulation.inputs import prepare_cycle


@pytest.mark.parametrize(("powertrain", "soc"), [("paper", 0.55), ("ddp_shev", 0.6)])
def test_compiled_dp_equals_numpy(powertrain, soc):
    sc = default_scenario().replace(powertrain=powertrain, soc_initial=soc, duration_s=400)
    demand = check_drivable(sc, drivable_trace(sc, prepare_cycle(sc)))
    policy = dp.dp_backward(sc, demand, dp.DpSettings(soc_points=401, engine_points=21, soc_final=soc))
    pt = powertrain_of(sc)
    b, grid, engine = pt.battery, policy.soc_grid, policy.engine_grid
    bounds = dp._Bounds.of(b, grid, 1.0)
    fuel = pt.genset.fuel_gps(engine[None, :]) * 1.0
    ctg = np.empty_like(policy.cost_to_go)
    ctg[-1] = policy.cost_to_go[-1]
    for t in range(len(demand) - 1, -1, -1):
        cost = dp._backward_stage(grid, float(demand[t]), engine, fuel, ctg[t + 1], bounds, b, 1.0, b.capacity_c)
        ctg[t] = np.minimum(cost.min(axis=1), dp.INFEASIBLE_G)
    real = ctg < 1e4  # grams of fuel; the rest is the terminal penalty's region (up to 1e9)
    assert real.sum() > ctg.size // 4
    assert np.abs(ctg - policy.cost_to_go)[real].max() < 1e-9
    assert np.allclose(ctg, policy.cost_to_go, rtol=1e-11, atol=0)
    assert not np.array_equal(ctg[:-1], 0 * ctg[:-1])  # a real cost-to-go, not zeros
    for start in (soc, soc - 0.01, soc + 0.01):
        assert policy.forward(demand, start) == policy.forward_numpy(demand, start)


def test_interp_is_numpys():
    rng = np.random.default_rng(0)
    xp = np.linspace(0.3, 0.8, 101)
    fp = rng.normal(size=101)
    xs = np.concatenate([rng.uniform(0.2, 0.9, 2000), xp, [0.3, 0.8, 0.2, 0.9]])
    ours = np.array([interp(x, xp, fp, xp[1] - xp[0]) for x in xs])
    assert np.array_equal(ours, np.interp(xs, xp, fp))
