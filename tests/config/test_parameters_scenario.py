from __future__ import annotations

import pytest

from pareto_shev.config.scenario import default_scenario, load_scenario, scenario_from_dict
from pareto_shev.config.weights import Weights
from pareto_shev.errors import ConfigError


def test_defaults_are_the_paper():
    sc = default_scenario()
    assert sc.vehicle.mass_kg == 1405
    assert sc.battery.capacity_ah == 23.4
    assert sc.controller.horizon_steps == 10
    assert sc.controller.dt_s == 1.0
    assert sc.soc_initial == 0.66
    assert sc.controller.soc_ref == 0.5
    assert sc.cycle == "udds"
    assert sc.weights.as_tuple() == pytest.approx((1 / 3, 1 / 3, 1 / 3))


def test_overrides_from_toml(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(
        'cycle = "us06"\nsoc_initial = 0.6\n[vehicle]\nmass_kg = 1500\n[weights]\nalpha1 = 2\nalpha2 = 1\nalpha3 = 1\n'
    )
    sc = load_scenario(p)
    assert sc.cycle == "us06" and sc.vehicle.mass_kg == 1500.0 and sc.soc_initial == 0.6
    assert sc.weights.alpha1 == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        ({"vehicle": {"mass_kg": -3}}, "vehicle.mass_kg"),
        ({"vehicle": {"mas_kg": 1}}, "vehicle.mas_kg: unknown field"),
        ({"battery": {"soc_min": 0.9}}, "battery.soc_min"),
        ({"controller": {"horizon_steps": 0}}, "controller.horizon_steps"),
        ({"controller": {"horizon_steps": 2.5}}, "controller.horizon_steps"),
        ({"weights": {"alpha1": -1, "alpha2": 1, "alpha3": 1}}, "weights.alpha1"),
        ({"weights": [0, 0, 0]}, "weights"),
        ({"weights": {"alpha1": 1}}, "missing alpha2, alpha3"),
        ({"soc_initial": 0.95}, "soc_initial"),
        ({"colour": "red"}, "colour: unknown scenario field"),
        ({"controller": {"power_balance": "magic"}}, "controller.power_balance"),
    ],
)
def test_bad_values_name_the_field(overrides, needle):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(overrides)
    msg = str(exc.value)
    assert needle in msg
    assert "\n" not in msg


def test_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("cycle = \n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(p)
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_weights_parse_and_normalise():
    assert Weights.parse("1,1,2").as_tuple() == pytest.approx((0.25, 0.25, 0.5))
    with pytest.raises(ConfigError, match="weights"):
        Weights.parse("1,2")
    with pytest.raises(ConfigError, match="alpha2"):
        Weights(1, float("nan"), 1)


def test_scenario_toml_round_trip(tmp_path):
    from typer.testing import CliRunner

    from pareto_shev.cli import app
    from pareto_shev.config.scenario import scenario_to_toml

    energy = {"soc_floor_weight": 50, "price_feedback_per_soc": 0.5}
    sc = scenario_from_dict(
        {"cycle": "us06", "vehicle": {"mass_kg": 1500}, "weights": [1, 2, 1], "controller": {"energy": energy}}
    )
    p = tmp_path / "s.toml"
    p.write_text(scenario_to_toml(sc))
    assert "[controller.energy]" in p.read_text() and load_scenario(p) == sc
    assert sc.controller.set_settings("energy").soc_floor_weight == 50.0
    res = CliRunner().invoke(app, ["scenario", "--cycle", "hwfet"])
    assert res.exit_code == 0 and 'cycle = "hwfet"' in res.output and "[battery]" in res.output


def test_the_energy_sets_settings_are_its_own_table(tmp_path):
    """``[controller.energy]`` holds the energy set's settings; given as fields of ``[controller]`` (where they used to
    be) they are refused naming the table; the defaults given explicitly are the same scenario as none given."""
    p = tmp_path / "e.toml"
    p.write_text('[controller]\nobjectives = "energy"\n[controller.energy]\nenergy_price_g_per_soc = 900.0\n')
    own = load_scenario(p).controller.set_settings("energy")
    assert own.energy_price_g_per_soc == 900.0 and own.effort_weight_min == 0.1
    p.write_text('[controller]\nobjectives = "energy"\neffort_weight_min = 0.2\n')
    with pytest.raises(
        ConfigError,
        match=r"controller.effort_weight_min: a setting of the energy objective set: "
        r"give it in \[controller.energy\]",
    ):
        load_scenario(p)
    defaults = {"energy_price_g_per_soc": 0.0, "effort_weight_min": 0.1, "soc_floor_weight": 1e4}
    assert scenario_from_dict({"controller": {"energy": defaults}}) == default_scenario()
    with pytest.raises(ConfigError, match="controller.energy: must be a table of fields, got 3"):
        scenario_from_dict({"controller": {"energy": 3}})


def test_small_weights_print_with_significant_digits():
    from pareto_shev.config.weights import format_weights

    assert format_weights(0.90, 0.0, 0.10) == "(0.90, 0.00, 0.10)"
    assert format_weights(0.0033333, 0.99666, 0.0) == "(0.0033, 1.00, 0.00)"
    assert format_weights(0.0173, 0.2457, 0.737) == "(0.017, 0.25, 0.74)"


def test_a_field_that_may_be_none_is_read_from_a_file_as_its_type():
    """``controller.energy.price_feedback_per_soc`` (float | None): a file's integer becomes a float, a string is
    refused naming the field."""
    from pareto_shev.config.scenario import scenario_from_dict

    sc = scenario_from_dict({"controller": {"energy": {"price_feedback_per_soc": 1}}})
    k = sc.controller.set_settings("energy").price_feedback_per_soc
    assert k == 1.0 and isinstance(k, float)
    with pytest.raises(ConfigError, match="controller.energy.price_feedback_per_soc: must be a number, got 'x'"):
        scenario_from_dict({"controller": {"energy": {"price_feedback_per_soc": "x"}}})
