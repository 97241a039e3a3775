"""The battery's charge valuation (``model.components.charge_valuation``) against optima known in closed form: F(own)
and F(sustaining) where each battery says they are evaluated, brought to their targets from off-target ends."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery import ConstantBattery, TabulatedBattery
from pareto_shev.model.components.charge_valuation import ByChargeDrawn, ByLevel
from pareto_shev.model.files.powertrain_file import load_powertrain


@dataclass
class KnownOptimum:
    """An optimum to ``target`` whose forward pass ends ``offset`` beyond it; F(s0 -> sT) = base(s0) - price(s0)
    (s0 - sT) + curvature (s0 - sT)^2 (linear in sT for curvature 0: every correction by the co-state exact)."""

    target: float
    offset: float
    base: object
    price: object
    curvature: float = 0.0
    floor: float = -math.inf  # a start below it cannot be driven
    start: float = math.nan

    def fuel(self, s0: float, st: float) -> float:
        d = s0 - st
        return self.base(s0) - self.price(s0) * d + self.curvature * d * d

    def forward(self, soc_start: float) -> tuple[float, float]:
        if soc_start < self.floor:
            raise ConfigError(f"cannot drive from {soc_start}")
        self.start = soc_start
        end = self.target + self.offset
        return self.fuel(soc_start, end), end

    def end_price(self, end_soc: float) -> float:
        return self.price(self.start) - 2 * self.curvature * (self.start - end_soc)  # dF/dsT


def solver(**known):
    calls = []

    def solve(target: float) -> KnownOptimum:
        calls.append(target)
        return KnownOptimum(target, **known)

    return solve, calls


@given(d=st.floats(-0.15, 0.15), offset=st.floats(-0.003, 0.003), price=st.floats(100.0, 2000.0))
@settings(max_examples=60, deadline=None)
def test_by_charge_drawn_gives_both_optima_of_a_level_free_battery(d, offset, price):
    """F depends on the charge drawn alone: F(own) = F(d), F(sustaining) = F(0), whatever levels it is evaluated at
    and wherever the passes end; one backward pass for both."""
    solve, calls = solver(offset=offset, base=lambda s0: 300.0, price=lambda s0: price)
    own, sustain = ByChargeDrawn(0.4, 0.8).optimum_fuel_g(solve, 0.62, 0.62 - d)
    assert own == pytest.approx(300.0 - price * d, rel=1e-12, abs=1e-9)
    assert sustain == pytest.approx(300.0, rel=1e-12)
    assert calls == [pytest.approx(0.6 - d / 2)]


def test_by_charge_drawn_sustains_at_mid_where_mid_minus_half_the_charge_cannot_be_driven():
    solve, calls = solver(offset=0.001, base=lambda s0: 250.0, price=lambda s0: 900.0, floor=0.55)
    own, sustain = ByChargeDrawn(0.4, 0.8).optimum_fuel_g(solve, 0.7, 0.5)  # tau = 0.5: below the floor
    assert calls == [pytest.approx(0.5), pytest.approx(0.6)]
    assert own == pytest.approx(250.0 - 900.0 * 0.2, rel=1e-12)
    assert sustain == pytest.approx(250.0, rel=1e-12)


@given(
    soc0=st.floats(0.45, 0.75),
    soc_t=st.floats(0.45, 0.75),
    offset=st.floats(-0.003, 0.003),
    curvature=st.floats(0.0, 500.0),
)
@settings(max_examples=60, deadline=None)
def test_by_level_holds_the_sustaining_optimum_at_the_runs_start(soc0, soc_t, offset, curvature):
    """F depends on the level: F(own) = F(SOC(0) -> SOC(T)), F(sustaining) = F(SOC(0) -> SOC(0)) (a backward pass to
    each); the local co-state brings each end to its target (exact for a quadratic F: the price at the end
    is the secant's only to first order, so the tolerance is curvature x offset^2)."""
    base, price = (lambda s0: 200.0 + 80.0 * s0), (lambda s0: 700.0 + 300.0 * s0)
    solve, calls = solver(offset=offset, base=base, price=price, curvature=curvature)
    own, sustain = ByLevel(0.4, 0.8).optimum_fuel_g(solve, soc0, soc_t)
    exact = KnownOptimum(0.0, 0.0, base, price, curvature)
    tol = curvature * offset**2 + 1e-9
    assert own == pytest.approx(exact.fuel(soc0, soc_t), abs=tol)
    assert sustain == pytest.approx(exact.fuel(soc0, soc0), abs=tol)
    assert calls == ([soc_t] if abs(soc0 - soc_t) <= 1e-12 else [soc_t, soc0])


def test_each_battery_declares_its_valuation_and_cycle_level():
    paper, ddp = (load_powertrain(name).battery for name in ("paper", "ddp_shev"))
    assert isinstance(paper, ConstantBattery) and isinstance(ddp, TabulatedBattery)
    assert paper.charge_valuation == ByChargeDrawn(paper.soc_min, paper.soc_max)
    assert ddp.charge_valuation == ByLevel(ddp.soc_min, ddp.soc_max)
    assert paper.charge_valuation.cycle_soc(0.3) == pytest.approx(0.5 * (paper.soc_min + paper.soc_max))
    assert ddp.charge_valuation.cycle_soc(0.6) == 0.6
    assert ddp.charge_valuation.cycle_soc(0.0) == pytest.approx(ddp.soc_min + 0.03)
    assert ddp.charge_valuation.cycle_soc(1.0) == pytest.approx(ddp.soc_max - 0.03)
