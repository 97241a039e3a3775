"""Nothing outside the tool's own files is touched, nothing damaged is taken as a result.

Each case is one of the issue's: a record whose run id walks out of ``runs/``, records of the wrong
types, a deleted table, a full disk. (The cache's own cases are in ``tests/test_cache.py``; the
powertrain file's in ``tests/model/test_powertrain_file.py``.)
"""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from pareto_shev.cli import app
from pareto_shev.studies.results_dir import ResultsDir, ResultsError
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

runner = CliRunner()
TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 30, "weights": {"source": "lattice", "step": 0.5}}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("safety") / "tiny"
    SweepRunner(sweep_from_dict(TINY), out, jobs=1, energy_kpi=False).run()
    return out


@pytest.fixture
def sweep_dir(made, tmp_path):
    out = tmp_path / "deep" / "er" / "tiny"
    shutil.copytree(made, out)
    return out


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


def no_traceback(result) -> None:
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit | None), result.output


def test_prune_never_deletes_outside_runs(sweep_dir, tmp_path):
    victims = [sweep_dir.parent / "victim.json", sweep_dir.parent / "victim.trajectory.npz", sweep_dir / "notes.json"]
    for v in victims:
        v.write_text("mine")
    hostile = {"../../victim": "x.json", "../notes": "y.json", "0123456789abcdef": "0123456789abcdee.json"}
    for run_id, name in hostile.items():
        (sweep_dir / "runs" / name).write_text(json.dumps({"run_id": run_id, "code": "0000", "status": "ok"}))
    SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run()
    assert ResultsDir(sweep_dir).prune() == 0
    assert all(v.read_text() == "mine" for v in victims)
    assert all((sweep_dir / "runs" / name).exists() for name in hostile.values())  # not records: left alone


def test_prune_deletes_the_runs_of_other_code(sweep_dir):
    rd = ResultsDir(sweep_dir)
    rec_path = sorted((sweep_dir / "runs").glob("*.json"))[0]
    rec = json.loads(rec_path.read_text())
    rec["code"] = "0" * 16
    rec_path.write_text(json.dumps(rec))
    assert rd.prune() == 1
    assert not rec_path.exists() and not (sweep_dir / "runs" / f"{rec['run_id']}.trajectory.npz").exists()
    assert len(list((sweep_dir / "runs").glob("*.json"))) == 5


def test_paths_are_made_only_from_run_ids(sweep_dir):
    rd = ResultsDir(sweep_dir)
    for bad in ("../../victim", "/etc/passwd", "0123456789ABCDEF", "", 7):
        with pytest.raises(ResultsError, match="run_id"):
            rd.record_path(bad)
        assert rd.load_record(bad) is None


BAD_FIELDS = {
    "group as text": ("group", "zero"),
    "group negative": ("group", -1),
    "group a float": ("group", 0.5),
    "fuel as text": ("fuel_equivalent_g", "abc"),
    "J1 as text": ("J1", "1.5"),
    "J2 infinite": ("J2", float("inf")),
    "fuel a bool": ("fuel_g", True),
    "alpha1 missing": ("alpha1", None),
    "cycle a number": ("cycle", 3),
    "audit flags a number": ("audit_flags", 1),
}


@pytest.mark.parametrize("case", BAD_FIELDS)
def test_a_record_of_the_wrong_types_is_damaged_and_run_again(sweep_dir, case):
    key, value = BAD_FIELDS[case]
    victim = sorted((sweep_dir / "runs").glob("*.json"))[1]
    before = json.loads(victim.read_text())
    victim.write_text(json.dumps({**before, key: value}))
    assert ResultsDir(sweep_dir).load_record(victim.stem) is None
    meta = SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run().meta
    assert meta["runs_executed_this_call"] == 1 and meta["runs_rerun_damaged"] == 1
    after = json.loads(victim.read_text())
    assert after[key] == before[key] and after["J1"] == before["J1"]
    table = pd.read_csv(sweep_dir / "results.csv")
    assert pd.api.types.is_float_dtype(table["fuel_equivalent_g"]) or table["fuel_equivalent_g"].isna().all()


def test_a_record_of_another_group_is_not_taken_for_this_one(sweep_dir):
    victim = sorted((sweep_dir / "runs").glob("*.json"))[0]
    victim.write_text(json.dumps({**json.loads(victim.read_text()), "group": 3}))
    meta = SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run().meta
    assert meta["runs_rerun_damaged"] == 1 and json.loads(victim.read_text())["group"] == 0


def test_a_table_with_text_in_a_number_column_is_rebuilt_by_report(sweep_dir, tmp_path):
    table = pd.read_csv(sweep_dir / "results.csv")
    table["J1"] = table["J1"].astype(object)
    table.loc[0, "J1"] = "abc"
    table.to_csv(sweep_dir / "results.csv", index=False)
    r = cli("report", sweep_dir, "--out", tmp_path / "rep")
    no_traceback(r)
    assert r.exit_code == 0 and "column J1 is not numbers" in r.output and "rebuilt from runs/" in r.output


def test_report_rebuilds_a_deleted_table_as_sweep_does(sweep_dir, tmp_path):
    whole = pd.read_csv(sweep_dir / "results.csv")
    (sweep_dir / "results.csv").unlink()
    r = cli("report", sweep_dir, "--out", tmp_path / "rep")
    no_traceback(r)
    assert r.exit_code == 0, r.output
    assert "results.csv: missing; rebuilt from runs/ (6 records)" in r.output
    rebuilt = pd.read_csv(sweep_dir / "results.csv")
    assert sorted(rebuilt.run_id) == sorted(whole.run_id)


def _disk_full_after(nbytes: int):
    """A ``DataFrame.to_csv`` that writes ``nbytes`` then fails as a full disk does."""

    def to_csv(self, path, *args, **kwargs):
        Path(path).write_bytes(b"x" * nbytes)
        raise OSError(errno.ENOSPC, "No space left on device")

    return to_csv


def test_a_full_disk_names_the_file_and_leaves_no_temporary(sweep_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(pd.DataFrame, "to_csv", _disk_full_after(100))
    (sweep_dir / "results.csv").unlink()
    r = cli("pareto", sweep_dir, "--objectives", "J1,J2")
    no_traceback(r)
    # the rebuilt table could not be written back (the answer is still made from it), its front can't be either
    assert r.exit_code == 1 and f"error: No space left on device: {sweep_dir / 'front.csv'}" in r.output
    assert not [p for p in sweep_dir.iterdir() if "tmp" in p.name]
    out = tmp_path / "run"
    r = cli("run", "--duration", "5", "--out", out, "--no-figures")
    no_traceback(r)
    assert r.exit_code == 1 and f"No space left on device: {out / 'trajectory.csv'}" in r.output
    assert not out.exists()  # the failed run removed the folder it made (and so no temporary is left in it)


def test_a_full_disk_while_storing_a_run_leaves_no_temporary(sweep_dir, monkeypatch):
    victim = sorted((sweep_dir / "runs").glob("*.json"))[0]
    victim.unlink()

    write_bytes = Path.write_bytes

    def full(self, data):
        if "trajectory" not in self.name:
            return write_bytes(self, data)
        write_bytes(self, data[:10])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(OSError) as info:
        SweepRunner(sweep_from_dict(TINY), sweep_dir, jobs=1, energy_kpi=False).run()
    assert info.value.filename == str(sweep_dir / "runs" / f"{victim.stem}.trajectory.npz")
    assert not [p for p in (sweep_dir / "runs").iterdir() if "tmp" in p.name]
