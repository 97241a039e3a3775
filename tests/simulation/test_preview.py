"""What the controller knows of the reference (``controller.preview``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import load_cycle
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.energy_value import priced_case
from pareto_shev.simulation.evaluation import run

START_STOP = {"powertrain": "ddp_shev_start_stop", "soc_initial": 0.6, "controller": {"objectives": "energy"}}


def _scenario(preview, base=None, **controller):
    d = dict(base or {})
    d["controller"] = {**d.get("controller", {}), "preview": preview, **controller}
    return scenario_from_dict(d)


def _windows(scenario, duration):
    seen = []
    run(
        scenario.replace(duration_s=duration), energy_kpi=False, on_step=lambda t, o, d, r: seen.append(o.ref_speed_mps)
    )
    return seen


def test_constant_and_decay_previews_predict_from_the_past_only():
    v = load_cycle("udds").speed_mps
    const = _windows(_scenario("constant"), 60)
    for t in (0, 17, 40):
        np.testing.assert_array_equal(const[t], np.full(11, v[t]))
    decay = _windows(_scenario("decay", preview_decay_s=4.0), 60)
    for t in (1, 25, 45):
        lead = np.arange(11.0)
        expect = np.maximum(v[t] + (v[t] - v[t - 1]) * 4.0 * (1 - np.exp(-lead / 4.0)), 0.0)
        np.testing.assert_allclose(decay[t], expect, rtol=0, atol=1e-12)


def test_the_noisy_preview_is_the_cycle_plus_a_seeded_walk_growing_with_the_root_of_the_lead():
    v = load_cycle("udds").speed_mps
    sc = _scenario("noisy", preview_noise_mps=0.3, preview_seed=2)
    a, b = _windows(sc, 400), _windows(sc, 400)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    inside = a[: 400 - 10]  # windows that end inside the 400 s run (past its end the last sample is held)
    err = np.array([w - v[t : t + 11] for t, w in enumerate(inside)])
    positive = np.array([v[t : t + 11] for t in range(len(inside))]) > 3.0  # away from the clip at 0
    assert np.all(err[:, 0] == 0.0)
    for k in (1, 4, 10):
        std = np.std(err[positive[:, k], k])
        assert std == pytest.approx(0.3 * math.sqrt(k), rel=0.15)
    other = _windows(_scenario("noisy", preview_noise_mps=0.3, preview_seed=3), 400)
    assert not np.array_equal(other[5], a[5])


@pytest.mark.parametrize("preview", ["constant", "decay", "noisy"])
def test_nothing_beyond_the_horizon_reaches_a_controller_without_exact_preview(preview):
    """The energy set on the start-stop powertrain (a calibrated price, an engine plan): the first 50 steps of a run
    over 70 s and over 160 s of UDDS are the same when the preview is not exact (and differ when it is: the cycle's
    DP prices the charge and values the engine's state)."""

    def head(sc, duration):
        return run(sc.replace(duration_s=duration), energy_kpi=False).trajectory.drop(columns="solve_time_s").iloc[:50]

    sc = _scenario(preview, START_STOP)
    pd_short, pd_long = head(sc, 70), head(sc, 160)
    assert pd_short.equals(pd_long)
    exact = _scenario("exact", START_STOP)
    assert not head(exact, 70).equals(head(exact, 160))


def test_the_price_of_charge_without_the_cycle_is_the_powertrains_j1711_price():
    sc = _scenario("constant", START_STOP).replace(duration_s=100.0)
    price = priced_case(sc).scenario.controller.set_settings("energy").energy_price_g_per_soc
    pt = resolve_case(sc).powertrain
    assert price == pt.j1711_price_g_per_soc(pt.battery.charge_valuation.cycle_soc(sc.controller.soc_ref))
    exact = priced_case(_scenario("exact", START_STOP).replace(duration_s=100.0))
    assert exact.scenario.controller.set_settings("energy").energy_price_g_per_soc != price


def test_a_dp_plan_needs_the_cycle():
    sc = _scenario("constant", START_STOP, engine_onoff="dp-plan").replace(duration_s=30.0)
    with pytest.raises(ConfigError, match=r"^controller\.engine_onoff: 'dp-plan'"):
        run(sc, energy_kpi=False)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[controller]\npreview = 'psychic'\n", "controller.preview"),
        ("[controller]\npreview = 'decay'\npreview_decay_s = -2.0\n", "controller.preview_decay_s"),
        ("[controller]\npreview_noise_mps = -0.1\n", "controller.preview_noise_mps"),
        ("[controller]\npreview_seed = -3\n", "controller.preview_seed"),
    ],
)
def test_bad_preview_input_exits_2_naming_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = CliRunner().invoke(app, ["run", "--scenario", str(path), "--duration", "10", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and field in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output
