"""The answer's sentences on hand-made tables: the numbers they state are the table's."""

from __future__ import annotations

import pandas as pd

from pareto_shev.report.answer import _tracking_sentence


def _run(run_id, a1, rms, fuel_eq, dp_cs):
    return {
        "run_id": run_id,
        "alpha1_nominal": a1,
        "alpha2_nominal": 1 - a1,
        "alpha3_nominal": 0.0,
        "rms_speed_error_mps": rms,
        "fuel_equivalent_g": fuel_eq,
        "dp_fuel_charge_sustaining_g": dp_cs,
    }


def test_tracking_cost_is_split_into_trace_and_energy_management():
    # the best tracker drives a trace whose DP optimum is 1.0 g dearer and loses 7.0 g more in its energy management
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 301.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    text = _tracking_sentence(pool, pool.iloc[1])
    assert "at RMS 0.060 m/s, uses 8.0 g (2.65 %) more" in text
    assert "1.0 g for its closer driving" in text and "7.0 g more energy-management loss" in text


def test_a_negative_part_of_the_split_says_who_does_better_never_a_negative_cost():
    # the best tracker's trace is 2.5 g cheaper at DP, but it loses 10.5 g in energy management: 8.0 g in all
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 297.5), _run("b", 0.05, 0.12, 302.0, 300.0)])
    text = _tracking_sentence(pool, pool.iloc[1])
    assert "its closer driving is itself the more economical by 2.5 g" in text and "10.5 g more energy-man" in text
    assert "-2.5" not in text
    # and the other way round: a dearer trace, managed better
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 311.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    text = _tracking_sentence(pool, pool.iloc[1])
    assert "11.0 g for its closer driving" in text and "its energy management is 3.0 g better" in text
    assert "-3.0" not in text


def test_an_equal_energy_management_is_said_so_not_as_0_0_g_better():
    # both runs at the DP on their own traces: the whole 8.0 g is driving
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 308.02), _run("b", 0.05, 0.12, 302.0, 300.0)])
    text = _tracking_sentence(pool, pool.iloc[1])
    assert "its energy management is as good as the pick's (within 0.05 g)" in text and "0.0 g" not in text


def test_tracking_cost_when_the_pick_tracks_best():
    pool = pd.DataFrame([_run("a", 0.9, 0.06, 300.0, 299.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    assert "tracking closer costs nothing here" in _tracking_sentence(pool, pool.iloc[0])


def test_answer_says_when_the_pick_pulses_and_glides():
    from types import SimpleNamespace

    from pareto_shev.report.answer import answer_sentences

    rows = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 301.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    rows["soc_final"], rows["audit_flags"] = 0.5, None
    rows["glide_reversals_per_km"] = [0.0, 4.2]
    g = SimpleNamespace(ok=rows, front=rows, knee=rows.iloc[0], objectives=("J1", "fuel_equivalent_g"))
    text = answer_sentences(g)
    assert text.startswith("Pick (0.05, 0.95, 0.00):") and "pulses and glides at cruise (4.2 times per km" in text
    rows["glide_reversals_per_km"] = [0.0, 0.5]
    assert "glides" not in answer_sentences(g)


def test_the_physical_figure_has_one_row_per_cycle():
    from types import SimpleNamespace

    from pareto_shev.report.sweep_figures import physical_rows

    groups = [SimpleNamespace(key=k) for k in ("0:udds", "0:wltc3b", "1:udds", "1:wltc3b")]
    rows = physical_rows(groups)
    assert [[g.key for g in r] for r in rows] == [["0:udds", "1:udds"], ["0:wltc3b", "1:wltc3b"]]
    many = [SimpleNamespace(key=f"{i}:udds") for i in range(5)]
    assert [len(r) for r in physical_rows(many)] == [3, 2]


def test_the_answer_table_shows_engine_use_only_where_an_engine_started():
    from types import SimpleNamespace

    from pareto_shev.report.answer import answer_table

    rows = pd.DataFrame([_run("a", 0.9, 0.06, 310.0, 301.0), _run("b", 0.05, 0.12, 302.0, 300.0)])
    rows["soc_final"], rows["audit_flags"], rows["dp_gap_pct"], rows["steps"], rows["J1"] = 0.5, None, 1.0, 1000, 1.0
    rows["engine_starts"], rows["engine_starts_per_km"], rows["engine_on_s"] = 0, 0.0, 1000.0
    g = SimpleNamespace(ok=rows, front=rows, knee=rows.iloc[0], objectives=("J1", "fuel_equivalent_g"))
    assert "engine starts per km" not in answer_table(g).columns
    rows["engine_starts"], rows["engine_starts_per_km"], rows["engine_on_s"] = [1, 3], [0.08, 0.25], [1000.0, 400.0]
    rows["engine_energy_kj"] = [9000.0, 6000.0]
    table = answer_table(g)
    pick = table[table.run == "pick"].iloc[0]
    assert pick["engine starts per km"] == 0.25 and pick["engine on [% of time]"] == 40.0
    from pareto_shev.report.answer import answer_sentences

    assert (
        "Its engine starts 3 times (0.25 per km) and runs 40 % of the time at 15.0 kW on average while on."
        in answer_sentences(g)
    )  # 6000 kJ over 400 s
    rows["engine_starts"] = [3, 1]
    assert "Its engine starts once (0.25 per km)" in answer_sentences(g)


def test_the_run_viewer_bands_the_engine_on_periods():
    from pareto_shev.report.run_viewer import engine_on_periods

    traj = pd.DataFrame(
        {
            "time_s": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
            "engine_on": pd.array([False, True, True, False, True, pd.NA], dtype="boolean"),
        }
    )
    assert engine_on_periods(traj) == [[1.0, 3.0], [4.0, 5.0]]
    traj["engine_on"] = pd.array([True] * 5 + [pd.NA], dtype="boolean")
    assert engine_on_periods(traj) is None  # always on: no band
    assert engine_on_periods(traj.drop(columns="engine_on")) is None


def test_the_answer_says_what_start_stop_is_worth_only_where_the_engine_can_stop():
    from pareto_shev.report.answer import start_stop_sentence

    text = start_stop_sentence({"fuel_charge_sustaining_g": 262.16, "fuel_always_on_g": 396.9})
    assert text == (
        " Start-stop is worth 134.7 g (33.9 %) on this cycle: the DP optimum with the engine always on "
        "is 396.9 g, with start-stop 262.2 g."
    )
    assert start_stop_sentence({"fuel_charge_sustaining_g": 396.9, "fuel_always_on_g": 396.9}) == ""
    # an engine that burns nothing at zero power (FASTSim's Prius): the start at t = 0 is all start-stop adds
    text = start_stop_sentence({"fuel_charge_sustaining_g": 314.95, "fuel_always_on_g": 313.65})
    assert (
        text.startswith(
            " Start-stop saves nothing on this cycle: the DP optimum with start-stop (314.9 g) is 1.3 g "
            "above the one with the engine always on (313.6 g)"
        )
        and " -" not in text
    )
    assert start_stop_sentence(None) == "" and start_stop_sentence({"fuel_charge_sustaining_g": 1.0}) == ""


def test_the_report_shows_each_number_to_the_digits_that_mean_something():
    import pandas as pd

    from pareto_shev.report.answer import display_number, display_table

    assert display_number(-0.003, 2) == "0.00"  # a gap below 0.005 %: "0.00", not "-0.003" or "-0.00"
    assert display_number(-0.007221, 2) == "-0.01"
    assert display_number(0.1292, 2) == "0.13" and display_number(-0.129, 2) == "-0.13"
    assert display_number(float("nan"), 1) == "" and display_number(None, 1) == ""
    table = pd.DataFrame(
        {"weights (a1, a2, a3)": ["(0.10, 0.90, 0.00)"], "DP gap [%]": [-0.002825], "fuel_equivalent_g [g]": [234.4123]}
    )
    shown = display_table(table)
    assert shown.loc[0, "DP gap [%]"] == "0.00" and shown.loc[0, "fuel_equivalent_g [g]"] == "234.4"
    assert table.loc[0, "DP gap [%]"] == -0.002825  # the table itself keeps its numbers
