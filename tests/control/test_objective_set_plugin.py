"""A third objective set, defined here and registered through the public API, without touching the package:
tracking and fuel only (a1 J_m + a2 J_f, no SOC term), run through ``run``, a small sweep, ``pareto`` and
``report``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import pareto_shev as ps
from pareto_shev.cli import app
from pareto_shev.control.horizon.horizon_problem import step_blocks
from pareto_shev.control.horizon.step_layout import WEIGHT_1, WEIGHT_2
from pareto_shev.control.objective_sets import EFFORT_WEIGHT


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackScale:
    """The set's own setting (``[controller.tracking_fuel]``): a factor on Q, the weight of the tracking errors [-]."""

    track_scale: float = 1.0


class TrackingAndFuel(ps.PaperObjectives):
    """a1 J_m + a2 J_f, Q scaled by its own setting: the paper's P2 without its SOC term (its P1 pair is J1 against
    the fuel term)."""

    name = "tracking_fuel"
    p1 = ("J1", "J_f")
    default_settings = TrackScale()

    def build(self, parts, ev_at_k):
        c, idx, p = parts.scenario.controller, parts.index, parts.p
        b = parts.blocks
        balance = [b["pe"] + b["pb"] == parts.wheel_line]
        q = c.set_settings(self.name).track_scale
        errors = [(idx("es"), q * c.q_position_per_m2, 1.0, 0.0), (idx("ev"), q * c.q_speed_per_mps2, 1.0, 0.0)]
        j_m = parts.quadratic([*errors, (idx("u"), c.s_accel, 1.0, 0.0)])
        fuel = parts.pt.genset.convex_fuel().mass_squared_term(parts, p[WEIGHT_2], c.r_fuel_per_g2, c.dt_s)
        return p[WEIGHT_1] * j_m + fuel, balance

    def exact_cost(self, ca, scenario, pt, w, extra, step):
        c = scenario.controller
        fuel = c.dt_s * pt.genset.casadi_fuel(ca, step["pe"])
        track = c.set_settings(self.name).track_scale * step["track"]
        return w[0] * (track + c.s_accel * step["u"] ** 2) + w[1] * c.r_fuel_per_g2 * fuel**2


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
    assert paper.summary["soc_final"] > mine.summary["soc_final"] + 0.005, (
        paper.summary["soc_final"],
        mine.summary["soc_final"],
    )
    assert np.isfinite(mine.summary["fuel_equivalent_g"])


def test_a_registered_objective_set_goes_through_sweep_pareto_and_report(registered, tmp_path):
    d = ps.sweep_from_dict(
        {
            "name": "plugin",
            "cycles": ["udds"],
            "duration_s": 60,
            "weights": {"source": "lattice", "step": 0.5},
            "scenario": {"controller": {"objectives": registered}},
        }
    )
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


def test_a_registered_objective_set_reads_its_own_settings_from_a_scenario(registered):
    """``[controller.tracking_fuel]`` holds the set's own dataclass: read from a file's table, bad values refused
    naming the field, no other scenario changed by the registration, and the setting reaches the controller."""
    base = {"duration_s": 120, "soc_initial": 0.45, "weights": [0.3, 0.6, 0.1]}
    plain = ps.scenario_from_dict({**base, "controller": {"objectives": registered}})
    heavy = ps.scenario_from_dict(
        {**base, "controller": {"objectives": registered, "tracking_fuel": {"track_scale": 20}}}
    )
    assert heavy.controller.set_settings(registered) == TrackScale(track_scale=20.0)
    assert plain.controller.objective_settings == () and ps.default_scenario().controller.objective_settings == ()
    assert heavy.to_dict()["controller"]["tracking_fuel"] == {"track_scale": 20.0}
    # a scenario of another set never names this one (a process without the registration must read it back)
    assert "tracking_fuel" not in ps.default_scenario().to_dict()["controller"]
    assert ps.scenario_from_dict(ps.default_scenario().to_dict()) == ps.default_scenario()
    for bad, match in (
        ({"track_scale": "x"}, "controller.tracking_fuel.track_scale: must be a number"),
        ({"scale": 2.0}, "controller.tracking_fuel.scale: unknown field"),
    ):
        with pytest.raises(ps.ConfigError, match=match):
            ps.scenario_from_dict({"controller": {"objectives": registered, "tracking_fuel": bad}})
    loose, tight = ps.run(plain), ps.run(heavy)
    assert loose.ok and tight.ok
    # a dearer tracking error is tracked more closely
    rms = (tight.summary["rms_speed_error_mps"], loose.summary["rms_speed_error_mps"])
    assert rms[0] < 0.7 * rms[1], rms


def test_a_subclass_of_the_energy_set_under_its_own_name_reads_its_own_settings():
    """A set subclassing the energy set and registered under another name gets ``[controller.NAME]`` and reads it,
    not the energy set's table."""
    from pareto_shev.control.objective_sets import OBJECTIVE_SETS

    class EnergyCopy(ps.EnergyObjectives):
        name = "energy_copy"

    if "energy_copy" not in OBJECTIVE_SETS:
        ps.register_objective_set(EnergyCopy())
    copy = OBJECTIVE_SETS["energy_copy"]
    sc = ps.scenario_from_dict(
        {
            "weights": [0.3, 0.6, 0.1],
            "controller": {"objectives": "energy_copy", "energy_copy": {"effort_weight_min": 0.6}},
        }
    )
    energy = dataclasses.replace(sc.controller.set_settings("energy"), effort_weight_min=0.2)  # the other set's table
    sc = sc.replace(controller=sc.controller.with_set_settings("energy", energy))
    assert copy.settings(sc).effort_weight_min == 0.6
    values = ps.StepValues(step_blocks(sc), sc.controller.horizon_steps)
    copy.set_weights(values, sc.weights, sc)
    assert values[EFFORT_WEIGHT] == pytest.approx(0.6 + sc.controller.regularisation, rel=1e-12)


def test_registration_checks_every_member_the_protocol_declares():
    """The check reads the Protocol: a member it declares and the object lacks (``prices_onoff``, which the engine
    planner reads) is refused by name, before the set can reach a run."""
    from pareto_shev.control.objective_sets import ObjectiveSet, protocol_members

    members = protocol_members(ObjectiveSet)
    assert {"prices_onoff", "engine_step_costs", "calibrate", "p1"} <= set(members)

    class NoOnOff:
        def __init__(self) -> None:
            self.name = "no_onoff_declared"
            for m in members:
                if m not in ("name", "prices_onoff"):
                    setattr(self, m, None)

    with pytest.raises(ps.ConfigError, match="objective set no_onoff_declared: missing prices_onoff"):
        ps.register_objective_set(NoOnOff())
