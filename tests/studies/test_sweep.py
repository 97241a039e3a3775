from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pareto_shev.analysis.fronts import pareto_front
from pareto_shev.cli import app
from pareto_shev.errors import ConfigError
from pareto_shev.studies.results_dir import ResultsDir, load_results
from pareto_shev.studies.runner import execute_run
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import (
    default_sweep,
    load_sweep,
    simplex_lattice,
    simplex_random,
    sweep_from_dict,
)

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()
TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 40, "weights": {"source": "lattice", "step": 0.5}}


def test_lattice_and_random_weights():
    lat = simplex_lattice(0.1)
    assert len(lat) == 66
    # every point of the 0.1 lattice, each once: the k_i of a_i = k_i / 10 are the 66 ways to split 10
    ks = {tuple(round(10 * a) for a in w.as_tuple()) for w in lat}
    assert ks == {(i, j, 10 - i - j) for i in range(11) for j in range(11 - i)}
    assert {w.as_tuple() for w in lat} >= {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.5, 0.5, 0.0)}
    r1, r2 = simplex_random(30, seed=3), simplex_random(30, seed=3)
    assert r1 == r2 and len({w.as_tuple() for w in r1}) == 30
    with pytest.raises(ConfigError, match="weights.step"):
        simplex_lattice(0.3)


def test_shipped_definitions_parse_and_default_matches():
    d = load_sweep(ROOT / "sweeps" / "default.toml")
    ref = default_sweep()
    assert d.name == ref.name and d.weights == ref.weights and d.cycles == ref.cycles
    assert d.adaptive == ref.adaptive and d.groups() == ref.groups() == [
        {"controller.objectives": "paper"},
        {"controller.objectives": "energy"},
    ]
    h = load_sweep(ROOT / "sweeps" / "horizon_and_cycles.toml")
    assert len(h.groups()) == 2 and h.cycles == ("udds", "us06")
    for p in (ROOT / "sweeps").glob("*.toml"):
        load_sweep(p)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"cycles": []}, "sweep.cycles"),
        ({"colour": 1}, "sweep.colour: unknown field"),
        ({"weights": {"source": "magic"}}, "sweep.weights.source"),
        ({"weights": {"source": "list", "triples": [[1, 2]]}}, "sweep.weights.triples[0]"),
        ({"weights": {"source": "lattice", "count": 3}}, "sweep.weights.count"),
        ({"scenario": {"vehicle": {"mass_kg": [1000, -1]}}}, "vehicle.mass_kg"),
        ({"normalisation": "zscore"}, "sweep.normalisation"),
        ({"cycles": ["nope"]}, "cycle"),
    ],
)
def test_bad_definitions_name_the_field(data, needle):
    with pytest.raises(ConfigError) as exc:
        sweep_from_dict(data)
    assert needle in str(exc.value)


def test_product_of_listed_fields():
    d = sweep_from_dict({**TINY, "scenario": {"soc_initial": [0.6, 0.7], "controller": {"horizon_steps": [5, 8]}}})
    groups = d.groups()
    assert len(groups) == 4
    sc = d.scenario_for(groups[3], "udds")
    assert sc.soc_initial == 0.7 and sc.controller.horizon_steps == 8


def test_sweep_end_to_end_resume_and_jobs(tmp_path):
    d = sweep_from_dict(TINY)
    a = SweepRunner(d, tmp_path / "a", jobs=1).run()
    assert len(a.table) == 6 and (a.table.status == "ok").all()
    assert a.table.is_nondominated.any()
    b = SweepRunner(d, tmp_path / "b", jobs=2).run()
    cols = ["run_id", "J1", "J2", "fuel_g", "soc_final"]
    pd.testing.assert_frame_equal(
        a.table[cols].sort_values("run_id").reset_index(drop=True),
        b.table[cols].sort_values("run_id").reset_index(drop=True),
    )
    again = SweepRunner(d, tmp_path / "a", jobs=1)
    res = again.run()
    assert res.meta["runs_executed_this_call"] == 0
    for rid in a.table.run_id:
        assert (tmp_path / "a" / "runs" / f"{rid}.trajectory.npz").exists()
    meta = json.loads((tmp_path / "a" / "sweep.json").read_text())
    assert meta["fronts"]["0:udds"]["front_size"] >= 1


def completed_runs(out) -> int:
    """Runs the results directory counts as done (a record it loads, its trajectory whole), as a resume does:
    not files named ``*.json``, which a write in progress also makes (its hidden temporary)."""
    results = ResultsDir(out)
    if not results.runs.is_dir():
        return 0
    return sum(1 for rec in results.stored_records() if results.load_record(rec["run_id"]) is not None)


def kill_mid_sweep(definition: dict, out, after_runs: int, timeout_s: float = 120.0) -> int:
    """Run the sweep of ``definition`` into ``out`` in another process and kill it once ``after_runs`` runs are
    done; the runs done then."""
    code = (
        "from pareto_shev.studies.sweep import SweepRunner; "
        "from pareto_shev.studies.sweep_definition import sweep_from_dict;"
        f"SweepRunner(sweep_from_dict({definition!r}), __import__('pathlib').Path({str(out)!r}), jobs=1).run()"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + timeout_s
    while time.time() < deadline and completed_runs(out) < after_runs:
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    return completed_runs(out)


def test_interrupted_sweep_resumes_to_the_same_table(tmp_path):
    definition = {**TINY, "weights": {"source": "lattice", "step": 0.25}}  # 15 runs
    d = sweep_from_dict(definition)
    full = SweepRunner(d, tmp_path / "full", jobs=1).run().table
    out = tmp_path / "killed"
    done_before = kill_mid_sweep(definition, out, 4)
    assert 0 < done_before < 15, "the kill should land mid-sweep"
    res = SweepRunner(d, out, jobs=1).run()
    assert res.meta["runs_executed_this_call"] == 15 - done_before
    cols = ["run_id", "J1", "J2", "is_nondominated", "front_rank"]
    pd.testing.assert_frame_equal(
        res.table[cols].sort_values("run_id").reset_index(drop=True),
        full[cols].sort_values("run_id").reset_index(drop=True),
    )


def test_failed_run_is_recorded_and_sweep_goes_on(tmp_path, monkeypatch):
    import pareto_shev.studies.runner as cl
    from pareto_shev.errors import SolverError

    real = cl.run

    def flaky(case, **kwargs):  # the worker hands run its resolved case
        if case.scenario.weights.as_tuple() == (0.5, 0.5, 0.0):
            raise SolverError("synthetic failure")
        return real(case, **kwargs)

    monkeypatch.setattr(cl, "run", flaky)
    res = SweepRunner(sweep_from_dict(TINY), tmp_path, jobs=1).run()
    failed = res.table[res.table.status == "failed"]
    assert len(failed) == 1 and "synthetic failure" in failed.message.iloc[0]
    assert not failed.is_nondominated.iloc[0] and failed.front_rank.iloc[0] == -1
    assert (res.table.status == "ok").sum() == 5
    assert res.meta["runs_failed"] == 1
    # the failure is recorded on disk: a re-run does not repeat it unless asked
    monkeypatch.setattr(cl, "run", real)
    assert SweepRunner(sweep_from_dict(TINY), tmp_path, jobs=1).run().meta["runs_executed_this_call"] == 0
    retry = SweepRunner(sweep_from_dict(TINY), tmp_path, jobs=1, retry_failed=True).run()
    assert retry.meta["runs_executed_this_call"] == 1 and retry.meta["runs_failed"] == 0


def test_refinement_adds_runs_in_gaps(tmp_path):
    d = sweep_from_dict(TINY)
    res = SweepRunner(d, tmp_path, jobs=1).run(refine=3)
    refined = res.table[res.table.source == "refine"]
    assert 1 <= len(refined) <= 3
    assert len(res.table) == 6 + len(refined)


def test_normalisation_by_corners_changes_effective_weights(tmp_path):
    d = sweep_from_dict({**TINY, "normalisation": "corners"})
    res = SweepRunner(d, tmp_path, jobs=1).run()
    meta = res.meta
    scale = meta["normalisation_scales"]["0:udds"]
    assert set(scale) == {"J_m", "J_f", "J_b"}
    mid = res.table[(res.table.alpha1_nominal == 0.5) & (res.table.alpha2_nominal == 0.5)].iloc[0]
    expect = np.array([0.5 / scale["J_m"], 0.5 / scale["J_f"], 0.0])
    np.testing.assert_allclose([mid.alpha1, mid.alpha2, mid.alpha3], expect / expect.sum(), rtol=1e-9)


def test_cli_sweep_and_pareto(tmp_path):
    defn = tmp_path / "tiny.toml"
    defn.write_text('name = "tiny"\ncycles = ["udds"]\nduration_s = 30\n[weights]\nsource = "lattice"\nstep = 0.5\n')
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(defn), "--out", str(out), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    table = load_results(out)
    assert len(table) == 6
    res = runner.invoke(app, ["pareto", str(out), "--objectives", "rms_speed_error_mps,fuel_corrected_g"])
    assert res.exit_code == 0, res.output
    front = pd.read_csv(out / "front.csv")
    expected = pareto_front(table, ("rms_speed_error_mps", "fuel_corrected_g"))
    assert sorted(front.run_id) == sorted(expected.run_id)
    bad = runner.invoke(app, ["pareto", str(out), "--objectives", "nope"])
    assert bad.exit_code == 2 and "nope" in bad.output
    bad = runner.invoke(app, ["sweep", str(tmp_path / "missing.toml")])
    assert bad.exit_code == 2
    bad = runner.invoke(app, ["sweep", str(defn), "--jobs", "0", "--out", str(out)])
    assert bad.exit_code == 2 and "jobs" in bad.output


def test_execute_run_records_trajectory():
    d = sweep_from_dict(TINY)
    runner_ = SweepRunner(d, Path("/nonexistent"), jobs=1)
    spec = runner_._spec(0, d.scenario_for({}, "udds"), d.weights[0], "grid")
    record, traj = execute_run(spec)
    assert record["status"] == "ok" and traj is not None and record["run_id"] == spec.run_id


def test_admissible_table_in_a_sweep_definition(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\n[admissible]\nrms_above_best_mps = -1\n')
    res = CliRunner().invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "admissible.rms_above_best_mps: must be a number >= 0" in res.output
    bad.write_text('name = "b"\n[admissible]\ncolour = 1\n')
    res = CliRunner().invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "admissible.colour: unknown field" in res.output
    d = sweep_from_dict({**TINY, "admissible": {"rms_max_mps": 0.05}})
    out = SweepRunner(d, tmp_path / "s", jobs=1).run()
    assert out.meta["admissible"]["rms_max_mps"] == 0.05
    t = out.table[out.table.status == "ok"]
    assert (t.is_admissible == (t.rms_speed_error_mps <= 0.05)).all()
    assert not (t.is_nondominated & ~t.is_admissible).any()


ADAPTIVE = {"name": "adaptive", "cycles": ["udds"], "duration_s": 60, "weights": {"source": "adaptive", "budget": 16}}


def test_adaptive_sweep_places_weights_in_rounds_and_resumes(tmp_path):
    res = SweepRunner(sweep_from_dict(ADAPTIVE), tmp_path, jobs=1).run()
    t = res.table
    assert len(t) <= 16 and (t.source == "adaptive").sum() == len(t) - 13
    assert len({(a, b, c) for a, b, c in zip(t.alpha1_nominal, t.alpha2_nominal, t.alpha3_nominal)}) == len(t)
    meta = res.meta["adaptive"]
    assert meta["rounds"][0]["runs"]["0:udds"] == 13 and meta["stop_reason"]["0:udds"]
    assert meta["rounds"][-1]["runs"]["0:udds"] == len(t)
    assert meta["refine_on"] == "both" and meta["extend"] is True
    again = SweepRunner(sweep_from_dict(ADAPTIVE), tmp_path, jobs=1).run()
    assert again.meta["runs_executed_this_call"] == 0 and again.table.run_id.tolist() == t.run_id.tolist()
    from pareto_shev.report.html_report import build_report

    page = build_report(tmp_path, tmp_path / "rep").read_text()
    assert 'id="exploration"' in page and "Stopped: " in page and 'src="exploration.png"' in page


def test_adaptive_bad_input(tmp_path):
    with pytest.raises(ConfigError, match="sweep.weights.budget: must be an integer >= the start design's 13 runs"):
        sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "budget": 5}})
    with pytest.raises(ConfigError, match="sweep.weights.rule: must be one of"):
        sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "rule": "guess"}})
    with pytest.raises(ConfigError, match="sweep.weights.refine_on: must be one of P1, physical, both, got 'J3'"):
        sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "refine_on": "J3"}})
    with pytest.raises(ConfigError, match="sweep.weights.extend: must be true or false, got 'yes'"):
        sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "extend": "yes"}})
    with pytest.raises(ConfigError, match="sweep.weights.step: not a field of source 'adaptive'"):
        sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "step": 0.1}})


def test_refinement_skips_a_jump_of_the_front_between_equal_weights():
    import numpy as np

    from pareto_shev.config.scenario import default_scenario
    from pareto_shev.config.weights import Weights
    from pareto_shev.studies.refinement import propose
    from pareto_shev.studies.runner import make_spec

    sc = default_scenario()

    def make(g, scenario, w):
        return make_spec(g, scenario.replace(weights=w), w, "adaptive")

    ws = [Weights(0.164382, 0.594713, 0.240905), Weights(0.164383, 0.594715, 0.240902), Weights(0.03, 0.0, 0.97)]
    specs = [make(0, sc, w) for w in ws]
    z = np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])
    # the largest gap (0.9) lies between the two nearly equal triples: a jump, skipped; the next one is split
    front = {"specs": specs, "z": z, "span": np.ones(2), "gaps": np.array([0.9, 0.7])}
    out = propose([(0, sc)], specs, {}, make, rule="log_midpoint", fronts={(0, sc.cycle): [front]}, per_group=2)
    assert len(out) == 1 and out[0][0] == 0.7
    w = out[0][1].nominal
    assert 0.03 < w.alpha1 < 0.164 and w.alpha3 > 0.24


def test_adaptive_sweep_resumes_from_any_subset_of_its_runs(tmp_path):
    """As after kill -9 (runs are stored one file each, as they finish): whatever subset survived, the
    resumed adaptive sweep replays its deterministic rounds, runs only what is missing, same table."""
    import shutil

    d = sweep_from_dict({**ADAPTIVE, "weights": {"source": "adaptive", "budget": 18}})
    full = SweepRunner(d, tmp_path / "full", jobs=2).run().table
    assert len(full) == 18
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "full" / "runs", killed / "runs")
    lost = [full.run_id.iloc[i] for i in (2, 14, 16)]  # one start run, two refined ones, out of order
    for f in (killed / "runs").iterdir():
        if f.name.split(".")[0] in lost:
            f.unlink()
    res = SweepRunner(d, killed, jobs=2).run()
    assert res.meta["runs_executed_this_call"] == 3
    cols = ["run_id", "source", "alpha1_nominal", "J1", "J2", "is_nondominated", "front_rank"]
    pd.testing.assert_frame_equal(res.table[cols], full[cols])


def test_an_adaptive_sweep_shows_one_count_over_its_whole_budget(tmp_path):
    d = sweep_from_dict(
        {"name": "ad", "cycles": ["udds"], "duration_s": 30, "weights": {"source": "adaptive", "budget": 16}}
    )
    seen = []
    SweepRunner(d, tmp_path / "ad", jobs=1, energy_kpi=False, progress=lambda *a: seen.append(a)).run()
    totals = {total for _, total, _, stage in seen if stage not in ("done",)}
    assert totals == {16}  # one bar: the whole budget from the first run on, not a bar per round
    done = [n for n, *_ in seen]
    assert done == sorted(done) and done[-1] == seen[-1][1]  # the count ends where the sweep stopped
    stages = [s for *_, s in seen]
    assert stages[0] == "grid" and any(s.startswith("round ") for s in stages) and stages[-1] == "done"
