"""A third objective set, defined here and registered through the public API, without touching the package:
tracking and fuel only (a1 J_m + a2 J_f, no SOC term), run through ``run``, a small sweep, ``pareto`` and
``report``."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import pareto_shev as ps
from pareto_shev.cli import app


class TrackingAndFuel(ps.PaperObjectives):
    """a1 J_m + a2 J_f: the paper's P2 without its SOC term (its P1 pair is J1 against the fuel term)."""

    name = "tracking_fuel"
    p1 = ("J1", "J_f")

    def build(self, parts, ev_at_k):
        c, idx, p = parts.scenario.controller, parts.index, parts.p
        b = parts.blocks
        balance = [b["pe"] + b["pb"] == parts.wheel_line]
        j_m = parts.quadratic([(idx("es"), c.q_position_per_m2, 1.0, 0.0), (idx("ev"), c.q_speed_per_mps2, 1.0, 0.0),
                               (idx("u"), c.s_accel, 1.0, 0.0)])  # fmt: skip
        fuel = parts.pt.genset.convex_fuel().mass_squared_term(parts, p["w2"], c.r_fuel_per_g2, c.dt_s)
        return p["w1"] * j_m + fuel, balance

    def exact_cost(self, ca, scenario, pt, w, extra, step):
        c = scenario.controller
        fuel = c.dt_s * pt.genset.casadi_fuel(ca, step["pe"])
        return w[0] * (step["track"] + c.s_accel * step["u"] ** 2) + w[1] * c.r_fuel_per_g2 * fuel**2


@pytest.fixture(scope="module")
def registered():
    from pareto_shev.control.objective_sets import OBJECTIVE_SETS

    if "tracking_fuel" not in OBJECTIVE_SETS:
        ps.register_objective_set(TrackingAndFuel())
    return "tracking_fuel"


def test_a_registered_objective_set_runs_and_differs_from_the_paper_set(registered):
    import dataclasses

    base = ps.default_scenario().replace(duration_s=120, soc_initial=0.45, weights=ps.Weights(0.1, 0.1, 0.8))
    sc = base.replace(controller=dataclasses.replace(base.controller, objectives=registered))
    mine, paper = ps.run(sc), ps.run(base)
    assert mine.ok and mine.summary["fallbacks"] == 0
    # the paper set's J_b pulls the SOC from 0.45 toward SOC_r = 0.5; without it nothing does
    assert paper.summary["soc_final"] > mine.summary["soc_final"] + 0.005, (paper.summary["soc_final"],
                                                                             mine.summary["soc_final"])
    assert np.isfinite(mine.summary["fuel_equivalent_g"])


def test_a_registered_objective_set_goes_through_sweep_pareto_and_report(registered, tmp_path):
    d = ps.sweep_from_dict({
        "name": "plugin", "cycles": ["udds"], "duration_s": 60, "weights": {"source": "lattice", "step": 0.5},
        "scenario": {"controller": {"objectives": registered}},
    })  # fmt: skip
    out = tmp_path / "plugin"
    res = ps.SweepRunner(d, out, jobs=1).run()
    assert (res.table.objective_set == registered).all() and (res.table.status == "ok").all()
    assert res.meta["fronts"]["0:udds"]["objectives"] == ["J1", "J_f"]
    r = CliRunner().invoke(app, ["pareto", str(out)])
    assert r.exit_code == 0, r.output
    front = pd.read_csv(out / "front.csv")
    assert len(front) >= 1
    page = ps.build_report(out, tmp_path / "rep").read_text()
    assert "J_f" in page
