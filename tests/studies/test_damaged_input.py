"""Damaged or odd input never gives a traceback or a wrong answer with exit 0.

Each case of the issue's corpus: one line on stderr naming the file or field, exit 2 for bad input
and 1 for a failure; or, where the truth is still on disk (the run records), the answer rebuilt from
it with a one-line warning.
"""

from __future__ import annotations

import gzip
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.simulation.trajectory_files import from_npz_bytes
from pareto_shev.studies.results_dir import ResultsDir
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict
from pareto_shev.studies.tune import aggregate_kpi

runner = CliRunner()
TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 40, "weights": {"source": "lattice", "step": 0.5}}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "tiny"
    SweepRunner(sweep_from_dict(TINY), out, jobs=1, energy_kpi=False).run()
    return out


@pytest.fixture
def sweep_dir(made, tmp_path):
    out = tmp_path / "tiny"
    shutil.copytree(made, out)
    return out


def one_line(result) -> str:
    """The error: exactly one line starting "error: ", and no traceback."""
    err = result.stderr.strip()
    assert "Traceback" not in err and isinstance(result.exception, SystemExit | None), err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and len(err.splitlines()) <= 2, err
    return lines[0]


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


TABLE_DAMAGE = {
    "random bytes": lambda p: p.write_bytes(np.random.default_rng(0).bytes(4000)),
    "another table": lambda p: p.write_text("hello,world\n1,2\n"),
    "cut to 700 bytes": lambda p: p.write_bytes(p.read_bytes()[:700]),
    "cut mid-row": lambda p: p.write_bytes(p.read_bytes()[: int(len(p.read_bytes()) * 0.7)]),
    "emptied": lambda p: p.write_bytes(b""),
}


@pytest.mark.parametrize("damage", TABLE_DAMAGE)
def test_a_damaged_results_table_is_rebuilt_from_the_records(sweep_dir, damage):
    whole = pd.read_csv(sweep_dir / "results.csv")
    TABLE_DAMAGE[damage](sweep_dir / "results.csv")
    r = cli("pareto", sweep_dir, "--objectives", "J1,J2")
    assert r.exit_code == 0, r.output
    assert r.stderr.count("warning:") == 1 and "rebuilt from runs/ (6 records)" in r.stderr
    rebuilt = pd.read_csv(sweep_dir / "results.csv")  # written back whole
    cols = ["run_id", "J1", "J2", "is_nondominated"]
    pd.testing.assert_frame_equal(
        rebuilt[cols].sort_values("run_id").reset_index(drop=True),
        whole[cols].sort_values("run_id").reset_index(drop=True),
    )


@pytest.mark.parametrize("command", ["report", "pareto", "tune", "baselines"])
def test_a_damaged_table_without_the_list_of_runs_is_one_line_naming_it(sweep_dir, command, tmp_path):
    (sweep_dir / "results.csv").write_bytes(np.random.default_rng(1).bytes(3000))
    (sweep_dir / "sweep.json").unlink()
    extra = {"report": ["--out", tmp_path / "rep"], "tune": ["--minimise", "fuel_g"]}.get(command, [])
    r = cli(command, sweep_dir, *extra)
    assert r.exit_code == 2
    assert "results.csv" in one_line(r)


def test_a_damaged_sweep_json_is_one_line_naming_it(sweep_dir, tmp_path):
    (sweep_dir / "sweep.json").write_text("{not json")
    r = cli("report", sweep_dir, "--out", tmp_path / "rep")
    assert r.exit_code == 2 and "sweep.json" in one_line(r)


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_bytes(np.random.default_rng(2).bytes(500)),
        lambda p: p.write_text(json.dumps({"run_id": p.stem})),
        lambda p: p.write_text("[1, 2]"),
    ],
    ids=["random bytes", "only its id", "not an object"],
)
def test_a_damaged_record_is_run_again_and_counted(sweep_dir, damage):
    victim = sorted((sweep_dir / "runs").glob("*.json"))[2]
    before = json.loads(victim.read_text())
    damage(victim)
    meta = SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run().meta
    assert meta["runs_executed_this_call"] == 1 and meta["runs_rerun_damaged"] == 1 and meta["runs_reused"] == 5
    after = json.loads(victim.read_text())
    assert after["J1"] == before["J1"] and after["status"] == "ok"


def test_a_damaged_or_missing_trajectory_is_named_by_the_report_and_run_again_by_the_sweep(sweep_dir, tmp_path):
    table = pd.read_csv(sweep_dir / "results.csv")
    knee = table[table.is_nondominated].run_id.iloc[0]
    path = sweep_dir / "runs" / f"{knee}.trajectory.npz"
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) // 2])  # truncated (a gzip's EOFError once read as "Aborted!")
    r = cli("report", sweep_dir, "--out", tmp_path / "rep")
    assert r.exit_code == 2 and path.name in one_line(r) and "Aborted" not in r.output
    path.unlink()
    r = cli("report", sweep_dir, "--out", tmp_path / "rep")
    assert r.exit_code == 2 and "missing" in one_line(r) and path.name in one_line(r)
    meta = SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run().meta
    assert meta["runs_rerun_damaged"] == 1
    again, before = (from_npz_bytes(b).drop(columns="solve_time_s") for b in (path.read_bytes(), whole))
    pd.testing.assert_frame_equal(again, before)
    assert cli("report", sweep_dir, "--out", tmp_path / "rep").exit_code == 0


def test_an_older_directory_with_csv_gz_trajectories_is_still_read(sweep_dir, tmp_path):
    rd = ResultsDir(sweep_dir)
    run_id = pd.read_csv(sweep_dir / "results.csv").run_id.iloc[0]
    frame = rd.read_trajectory(run_id)
    (sweep_dir / "runs" / f"{run_id}.trajectory.npz").unlink()
    legacy = sweep_dir / "runs" / f"{run_id}.trajectory.csv.gz"
    legacy.write_bytes(gzip.compress(frame.to_csv(index=False, float_format="%.7g").encode()))
    old = rd.read_trajectory(run_id)
    assert list(old.columns) == list(frame.columns)
    np.testing.assert_allclose(old.speed_mps, frame.speed_mps, rtol=1e-6)
    assert rd.load_record(run_id) is not None  # a legacy trajectory counts as present
    assert cli("report", sweep_dir, "--out", tmp_path / "rep").exit_code == 0


def test_trajectories_are_stored_in_full_precision(sweep_dir):
    rd = ResultsDir(sweep_dir)
    run_id = pd.read_csv(sweep_dir / "results.csv").run_id.iloc[0]
    rec = rd.load_record(run_id)
    traj = rd.read_trajectory(run_id)
    fuel = float(np.sum(traj.fuel_rate_gps.iloc[:-1]) * 1.0)
    assert fuel == rec["fuel_g"]  # to the bit: no text formatting in between


def test_cycles_above_the_speed_limit_are_an_error_naming_the_row(tmp_path):
    t = np.arange(30.0)
    whole = tmp_path / "fast.csv"
    pd.DataFrame({"time_s": t, "speed_mps": np.full(30, 200.0)}).to_csv(whole, index=False)
    spike = tmp_path / "spike.csv"
    v = np.full(30, 10.0)
    v[17] = 200.0
    pd.DataFrame({"time_s": t, "speed_mps": v}).to_csv(spike, index=False)
    for path, row in ((whole, 1), (spike, 18)):
        r = cli("run", "--cycle", path, "--out", tmp_path / "o", "--no-figures")
        needle = f"row {row}: speed_mps 200 exceeds the powertrain's top speed (vehicle.speed_max_mps) 40"
        assert r.exit_code == 2 and needle in one_line(r)
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'cycles = ["{spike}"]\n[weights]\nsource = "list"\ntriples = [[1, 0, 0]]\n')
    r = cli("sweep", sweep, "--out", tmp_path / "so")
    assert r.exit_code == 2 and "sweep.cycles[0]" in one_line(r) and not (tmp_path / "so").exists()
    # driving it anyway is explicit, and the audit says so
    scen = tmp_path / "anyway.toml"
    scen.write_text("drive_overspeed_cycle = true\nduration_s = 20\n")
    r = cli("run", "--scenario", scen, "--cycle", spike, "--out", tmp_path / "o", "--no-figures")
    assert r.exit_code == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert "overspeed_cycle" in summary["audit_flags"]


def test_a_cycle_file_with_a_huge_header_is_refused_before_it_is_read(tmp_path, monkeypatch):
    path = tmp_path / "wide.csv"
    path.write_text(",".join(f"c{i}" for i in range(200_000)) + "\n" + ",".join("0" * 200_000) + "\n")

    def no_table(*args, **kwargs):
        raise AssertionError("the file was handed to pandas")

    monkeypatch.setattr(pd, "read_csv", no_table)
    r = cli("run", "--cycle", path, "--out", tmp_path / "o")
    assert r.exit_code == 2 and "row 1: at least" in one_line(r) and "more than the 64 allowed" in one_line(r)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--minimise", "audit_flags"], "'audit_flags' is not a number"),
        (["--minimise", "fuel_g", "--subject-to", "audit_flags<=1"], "'audit_flags' is not a number"),
        (["--minimise", "fuel_g", "--cycles", ""], "cycles: give at least one cycle name"),
        (["--minimise", "fuel_g", "--cycles", "udds,,hwfet"], "cycles[1]: empty cycle name"),
    ],
)
def test_tune_refuses_bad_input_before_any_run(sweep_dir, args, needle):
    before = len(list((sweep_dir / "runs").glob("*.json")))
    r = cli("tune", sweep_dir, *args, "--budget", "2", "--jobs", "1")
    assert r.exit_code == 2 and needle in one_line(r)
    assert len(list((sweep_dir / "runs").glob("*.json"))) == before


def test_tune_worst_and_mean_count_a_failed_cycle():
    assert np.isnan(aggregate_kpi([300.0, float("nan")], "worst"))  # max([ok, nan]) was ok
    assert np.isnan(aggregate_kpi([float("nan"), 300.0], "mean"))
    assert aggregate_kpi([300.0, 310.0], "worst") == 310.0 and aggregate_kpi([300.0, 310.0], "mean") == 305.0


def test_an_unwritable_output_is_an_error_before_any_closed_loop(sweep_dir, tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nduration_s = 10\n[weights]\nsource = "list"\ntriples = [[1, 0, 0]]\n')
    import pareto_shev.studies.runner as runner_module

    def no_closed_loop(*args, **kwargs):
        raise AssertionError("a closed loop ran before the output was checked")

    monkeypatch.setattr(runner_module, "run", no_closed_loop)
    r = cli("sweep", sweep, "--out", blocker / "out", "--refine", "2", "--jobs", "1")
    assert r.exit_code == 2 and "out: cannot write to" in one_line(r)
    monkeypatch.undo()
    r = cli("report", sweep_dir, "--out", blocker / "rep")
    assert r.exit_code == 2 and "cannot write to" in one_line(r)
    r = cli("run", "--duration", "5", "--out", blocker / "run")
    assert r.exit_code == 2 and "cannot write to" in one_line(r)


def test_tune_on_an_unwritable_directory_runs_nothing(sweep_dir, monkeypatch):
    calls = []
    monkeypatch.setattr(
        ResultsDir,
        "check_writable",
        lambda self: (_ for _ in ()).throw(
            __import__("pareto_shev").ConfigError("out: cannot write to 'x' (Read-only file system)")
        ),
    )
    monkeypatch.setattr("pareto_shev.studies.executor.execute_run", lambda spec: calls.append(spec))
    r = cli("tune", sweep_dir, "--minimise", "fuel_g", "--budget", "2", "--jobs", "1")
    assert r.exit_code == 2 and "cannot write" in one_line(r) and not calls


SWEEP_SCRIPT = """
import sys
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict
d = sweep_from_dict({"name": "k", "cycles": ["udds"], "duration_s": float(sys.argv[2]),
                     "weights": {"source": "lattice", "step": float(sys.argv[4]) if len(sys.argv) > 4 else 0.25}})
m = SweepRunner(d, sys.argv[1], jobs=int(sys.argv[3]), energy_kpi=False,
                waiting=lambda msg: print("WAIT", msg, file=sys.stderr, flush=True)).run().meta
print(m["runs_executed_this_call"], m["runs_reused"])
"""


def _children(pid: int) -> set[int]:
    out = set()
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                stat = (p / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(p.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_workers_do_not_outlive_a_killed_sweep(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-c", SWEEP_SCRIPT, str(tmp_path / "k"), "400", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    workers: set[int] = set()
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.2)
        workers = _children(proc.pid)
    assert len(workers) >= 2, "the sweep never started its workers"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 120  # a generous wait for them to go: the test is that they go, not how fast
    while time.monotonic() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.2)
    alive = []
    for w in workers:
        try:
            state = Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(w)
    assert not alive, f"workers {alive} outlived the killed sweep"


def test_two_sweeps_on_one_directory_do_the_work_once(tmp_path):
    out = tmp_path / "k"
    first = subprocess.Popen(
        [sys.executable, "-c", SWEEP_SCRIPT, str(out), "120", "1", "0.1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not ((out / ".lock").is_file() and (out / ".lock").read_text()):
        time.sleep(0.05)
    second = subprocess.run(
        [sys.executable, "-c", SWEEP_SCRIPT, str(out), "120", "1", "0.1"], capture_output=True, text=True, timeout=300
    )
    first_out, _ = first.communicate(timeout=300)
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert first_out.split() == ["66", "0"]
    assert second.stdout.split() == ["0", "66"] and "WAIT waiting for pid" in second.stderr


def test_dask_scheduler_errors_are_one_line_and_bounded_in_time(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from pareto_shev.studies import executor

    monkeypatch.setattr(executor, "SCHEDULER_TIMEOUT_S", 2.0)
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nduration_s = 10\n[weights]\nsource = "list"\ntriples = [[1, 0, 0]]\n')
    r = cli("sweep", sweep, "--out", tmp_path / "o", "--backend", "dask", "--scheduler", "tcp://127.0.0.1:9")
    assert r.exit_code == 1 and "no Dask scheduler answered at tcp://127.0.0.1:9 within 2 s" in one_line(r)
    r = cli("sweep", sweep, "--out", tmp_path / "o", "--backend", "dask", "--scheduler", "nonsense")
    assert r.exit_code == 2 and "scheduler:" in one_line(r)


def test_dask_cluster_without_workers_or_with_one_thread(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from pareto_shev.studies import executor

    monkeypatch.setattr(executor, "SCHEDULER_TIMEOUT_S", 2.0)
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nduration_s = 10\n[weights]\nsource = "list"\ntriples = [[1, 0, 0]]\n')
    empty = distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    try:
        r = cli("sweep", sweep, "--out", tmp_path / "o", "--backend", "dask", "--scheduler", empty.scheduler_address)
        assert r.exit_code == 1 and "no worker joined" in one_line(r)
    finally:
        empty.close()
    single = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        r = cli("sweep", sweep, "--out", tmp_path / "o1", "--backend", "dask", "--scheduler", single.scheduler_address)
    finally:
        single.close()
    assert r.exit_code == 0, r.output
    assert "warning: dask: the cluster has 1 worker thread" in r.stderr


def test_dask_losing_every_worker_mid_sweep_is_an_error_and_keeps_the_finished_runs(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from pareto_shev.studies import executor

    monkeypatch.setattr(executor, "WORKER_LOSS_TIMEOUT_S", 2.0)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    lost = []

    def progress(done, total, eta, stage):
        if not lost:  # after the first stored run, the cluster loses its only worker for good
            lost.append(done)
            cluster.scale(0)

    d = sweep_from_dict({**TINY, "duration_s": 40})
    try:
        with pytest.raises(executor.ExecutionError, match="every worker left the cluster"):
            SweepRunner(
                d,
                tmp_path / "o",
                backend="dask",
                scheduler=cluster.scheduler_address,
                progress=progress,
                energy_kpi=False,
            ).run()
    finally:
        cluster.close()
    assert len(list((tmp_path / "o" / "runs").glob("*.json"))) >= 1
