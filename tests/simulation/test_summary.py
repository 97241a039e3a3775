"""The run summary's one registry: what closed_loop_summary produces is exactly what it lists."""

from __future__ import annotations

from pareto_shev.simulation.summary import RESULT_KPIS, SUMMARY_NAMES, unit_of
from pareto_shev.studies.results_dir import RESULT_COLUMNS

NON_SCALAR = {"cycle", "weights", "scenario", "powertrain", "status", "message", "wall_time_s", "versions"}


def test_summary_keys_are_the_registry(udds_segment_run):
    scalars = set(udds_segment_run.summary) - NON_SCALAR
    assert scalars == set(SUMMARY_NAMES)
    assert set(RESULT_KPIS) <= set(SUMMARY_NAMES)
    assert all(c in RESULT_COLUMNS for c in RESULT_KPIS)
    assert unit_of("fuel_g") == "g" and unit_of("not_a_field") == ""


def test_the_summary_records_the_powertrain_that_ran(udds_segment_run):
    """summary.json of a ddp_shev run holds ddp_shev's numbers, not the paper's tables that do not apply to it."""
    from pareto_shev.config.scenario import default_scenario
    from pareto_shev.simulation.objectives import closed_loop_summary

    traj = udds_segment_run.trajectory
    paper = udds_segment_run.summary
    assert paper["powertrain"]["name"] == "paper" and paper["scenario"]["battery"]["capacity_ah"] == 23.4
    sc = default_scenario().replace(powertrain="ddp_shev", soc_initial=0.6)
    doc = closed_loop_summary(traj, sc, cycle_name="udds")
    pt = doc["powertrain"]
    assert pt["name"] == "ddp_shev" and pt["road_load"]["mass_kg"] == 1200 and pt["battery"]["capacity_ah"] == 21.6
    assert pt["motor"]["model"] == "MappedMotor" and pt["battery"]["current_max_a"] == 216.0
    assert not {"vehicle", "engine", "battery"} & set(doc["scenario"])
    assert len(pt["content_sha256"]) == 64 and pt["content_sha256"] != paper["powertrain"]["content_sha256"]
