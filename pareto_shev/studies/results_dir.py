"""The results directory: the only code that reads and writes ``results.csv``, ``sweep.json`` and ``runs/``.

Layout::

    results.csv          one row per run (objectives, KPIs, weights, status, front membership)
    sweep.json           the definition as run, its run ids, normalisation scales, timings, versions
    runs/<run_id>.json   one record per finished run (written the moment it finishes): the truth
    runs/<run_id>.trajectory.npz      its trajectory (``simulation.trajectory_files``; directories
                                      written before hold ``.trajectory.csv.gz``, still read)
    .lock                held by the sweep or tuning that is writing into the directory

Every writer goes through a temporary file and a rename, so a killed process leaves either the
old file or the new one, never a torn one. Every reader validates what it reads: a damaged
``results.csv`` (unreadable, columns missing, rows missing against ``sweep.json``) is rebuilt from
the records with a one-line warning; a damaged record reads as absent (the run is run again, and
counted); a damaged or missing trajectory is a :class:`ResultsError` naming the file.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import json
import math
import os
import re
import time
import warnings
import zipfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.analysis.admissible import AdmissibleRule
from pareto_shev.analysis.fronts import add_front_columns
from pareto_shev.cache import code_fingerprint
from pareto_shev.config.scenario import Scenario, scenario_from_dict
from pareto_shev.errors import ConfigError
from pareto_shev.files import write_bytes, write_with
from pareto_shev.simulation.run_files import check_writable, write_json
from pareto_shev.simulation.summary import NUMERIC_KPIS, RESULT_KPIS, RUN_OUTCOME, TEXT_KPIS
from pareto_shev.simulation.trajectory_files import check_npz_bytes, from_npz_bytes

RUN_IDENTITY = (
    "run_id",
    "group",
    "cycle",
    "objective_set",
    "source",
    "alpha1_nominal",
    "alpha2_nominal",
    "alpha3_nominal",
    "alpha1",
    "alpha2",
    "alpha3",
)
RESULT_COLUMNS = RUN_IDENTITY + RESULT_KPIS + RUN_OUTCOME
"""The leading columns of ``results.csv``; the varied scenario fields and the front columns follow."""
REQUIRED_COLUMNS = ("run_id", "group", "cycle", "status")
RUN_STATUSES = ("ok", "failed")
TRAJECTORY_REQUIRED = ("time_s", "speed_mps", "ref_speed_mps", "soc")


class ResultsError(ConfigError):
    """A file of a results directory is missing or damaged (the message names it)."""


class ResultsWarning(UserWarning):
    """Something of a results directory was repaired (the message says what)."""


def group_key(group: int, cycle: str) -> str:
    """The key "GROUP:CYCLE" of one front."""
    return f"{int(group)}:{cycle}"


def parse_group_key(key: str) -> tuple[int, str]:
    """(group, cycle) from "GROUP:CYCLE"."""
    group, _, cycle = str(key).partition(":")
    try:
        return int(group), cycle
    except ValueError:
        raise ConfigError(f"group: expected GROUP:CYCLE such as 0:udds, got {key!r}") from None


RUN_ID = re.compile(r"^[0-9a-f]{16}$")
"""A run id as ``studies.runner`` makes it; a path is only ever built from an id that matches."""
IDENTITY_TEXT = ("cycle", "source", "objective_set")
IDENTITY_NUMBERS = ("alpha1_nominal", "alpha2_nominal", "alpha3_nominal", "alpha1", "alpha2", "alpha3")


def is_run_id(value: Any) -> bool:
    """Whether ``value`` is a run id (16 lowercase hex digits), the only names files of ``runs/`` are built from."""
    return isinstance(value, str) and RUN_ID.match(value) is not None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number_problem(rec: dict[str, Any], key: str, *, nullable: bool) -> str | None:
    value = rec.get(key)
    if value is None and nullable:
        return None
    if not _is_number(value):
        return f"{key} is not a number ({value!r})"
    if math.isnan(value) and nullable:
        return None
    if not math.isfinite(value):
        return f"{key} is not finite ({value!r})"
    return None


def record_problem(rec: Any, run_id: str) -> str | None:
    """Why ``rec`` is not a complete, well-typed record of run ``run_id`` (None when it is one).

    The schema: the identity fields (``RUN_IDENTITY``) with their types (``group`` a whole number >= 0,
    weights finite numbers), a status of ``RUN_STATUSES``; a successful run has every ``RESULT_KPIS`` field,
    the numeric ones finite numbers or null (NaN: not computed), the text ones text or null.
    """
    if not isinstance(rec, dict):
        return "not a JSON object"
    if rec.get("run_id") != run_id:
        return f"its run_id is {rec.get('run_id')!r}"
    status = rec.get("status")
    if status not in RUN_STATUSES:
        return f"no valid status ({status!r})"
    group = rec.get("group")
    if not isinstance(group, int) or isinstance(group, bool) or group < 0:
        return f"group is not a whole number >= 0 ({group!r})"
    for key in IDENTITY_TEXT:
        if not isinstance(rec.get(key), str) or not rec[key]:
            return f"{key} is not text ({rec.get(key)!r})"
    for key in IDENTITY_NUMBERS:
        if (why := _number_problem(rec, key, nullable=False)) is not None:
            return why
    if rec.get("message") is not None and not isinstance(rec["message"], str):
        return f"message is not text ({rec['message']!r})"
    if status == "ok":
        missing = [k for k in RESULT_KPIS if k not in rec]
        if missing:
            return f"fields missing ({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''})"
        for key in NUMERIC_KPIS:
            if (why := _number_problem(rec, key, nullable=True)) is not None:
                return why
        for key in TEXT_KPIS:
            if rec[key] is not None and not isinstance(rec[key], str):
                return f"{key} is not text ({rec[key]!r})"
    return None


def results_table(records: list[dict[str, Any]], groups: list[dict[str, Any]], rule: AdmissibleRule) -> pd.DataFrame:
    """The results table of ``records`` (one row each, in order): the columns of ``RESULT_COLUMNS``, then the
    varied scenario fields of each run's group, then the front columns (``analysis.fronts``)."""
    rows = []
    for rec in records:
        row = dict(rec)
        g = row.get("group")
        if isinstance(g, (int, np.integer)) and 0 <= int(g) < len(groups):
            row.update(groups[int(g)])
        rows.append(row)
    table = pd.DataFrame(rows)
    for col in RESULT_COLUMNS:
        if col not in table.columns:
            table[col] = np.nan
    extra = [c for c in table.columns if c not in RESULT_COLUMNS]
    table = table[list(RESULT_COLUMNS) + extra]
    return add_front_columns(table, rule=rule)


class ResultsDir:
    """One results directory (it need not exist yet; readers say so clearly when a file is missing).

    Attributes
    ----------
    damaged : run id -> why its stored record was not taken (it is run again).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.runs = self.path / "runs"
        self.damaged: dict[str, str] = {}

    # --- runs -------------------------------------------------------------------------------
    def record_path(self, run_id: str) -> Path:
        """``runs/RUN_ID.json``.

        Raises
        ------
        ResultsError
            When ``run_id`` is not a run id (:func:`is_run_id`): no path is made from other text.
        """
        return self.runs / f"{_checked_run_id(run_id)}.json"

    def trajectory_path(self, run_id: str) -> Path:
        """Where the run's trajectory is: the npz, or an older directory's csv.gz when only that exists."""
        npz = self.runs / f"{_checked_run_id(run_id)}.trajectory.npz"
        legacy = self.runs / f"{run_id}.trajectory.csv.gz"
        return legacy if legacy.is_file() and not npz.is_file() else npz

    def load_record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or None when it is missing or damaged (then it runs again).

        A record is damaged when it is not JSON, lacks a field a finished run has, or (for a successful
        run) its trajectory is missing or unreadable; why is kept in :attr:`damaged`.
        """
        if not is_run_id(run_id):
            self.damaged[str(run_id)] = f"not a run id ({run_id!r})"
            return None
        p = self.record_path(run_id)
        if not p.exists():
            return None
        try:
            rec = json.loads(p.read_bytes())
        except (ValueError, OSError) as exc:
            self.damaged[run_id] = f"unreadable ({type(exc).__name__})"
            return None
        problem = record_problem(rec, run_id)
        if problem is None and rec["status"] == "ok":
            problem = self._trajectory_problem(run_id)
        if problem is not None:
            self.damaged[run_id] = problem
            return None
        self.damaged.pop(run_id, None)
        return rec

    def store(self, record: dict[str, Any], trajectory_gz: bytes | None) -> None:
        """Store one finished run: its compressed trajectory first, then the record that marks it done."""
        self.runs.mkdir(parents=True, exist_ok=True)
        if trajectory_gz is not None:
            write_bytes(self.runs / f"{_checked_run_id(record['run_id'])}.trajectory.npz", trajectory_gz)
        write_json(self.record_path(record["run_id"]), record)
        self.damaged.pop(record["run_id"], None)

    def _trajectory_problem(self, run_id: str) -> str | None:
        p = self.trajectory_path(run_id)
        if not p.is_file():
            return f"its trajectory {p.name} is missing"
        if p.suffix == ".npz":
            why = check_npz_bytes(p.read_bytes())
            return None if why is None else f"its trajectory {p.name} is damaged ({why})"
        try:
            gzip.decompress(p.read_bytes())
        except (OSError, EOFError, zlib.error) as exc:
            return f"its trajectory {p.name} is damaged ({type(exc).__name__})"
        return None

    def read_trajectory(self, run_id: str) -> pd.DataFrame:
        """The compact trajectory of one run.

        Raises
        ------
        ResultsError
            Naming the file, when it is missing or damaged (``pareto-shev sweep`` on the same definition
            runs such a run again).
        """
        p = self.trajectory_path(run_id)
        hint = "run the sweep again to recompute it"
        if not p.is_file():
            raise ResultsError(f"{p}: the trajectory of run {run_id} is missing; {hint}")
        try:
            if p.suffix == ".npz":
                frame = from_npz_bytes(p.read_bytes())
            else:
                frame = pd.read_csv(io.BytesIO(gzip.decompress(p.read_bytes())), dtype={"solver_status": str})
        except (
            OSError,
            EOFError,
            zlib.error,
            ValueError,
            UnicodeDecodeError,
            pd.errors.ParserError,
            zipfile.BadZipFile,
            KeyError,
        ) as exc:
            raise ResultsError(f"{p}: damaged trajectory ({type(exc).__name__}); {hint}") from None
        missing = [c for c in TRAJECTORY_REQUIRED if c not in frame.columns]
        if missing or frame.empty:
            raise ResultsError(
                f"{p}: damaged trajectory (columns {', '.join(missing) or 'present'}, {len(frame)} rows); {hint}"
            )
        return frame

    def stored_records(self) -> Iterator[dict[str, Any]]:
        """Every readable record in ``runs/``: files named ``RUN_ID.json`` whose ``run_id`` is that name (other
        files, and damaged records, are skipped)."""
        if not self.runs.is_dir():
            return
        for p in sorted(self.runs.glob("*.json")):
            if not is_run_id(p.stem) or p.is_symlink():
                continue
            try:
                rec = json.loads(p.read_bytes())
            except (ValueError, OSError):
                continue
            if isinstance(rec, dict) and rec.get("run_id") == p.stem:
                yield rec

    def prune(self) -> int:
        """Delete the records (and trajectories) of runs made by other code than this; returns how many.

        Only files of ``runs/`` named after a run id whose record says so are deleted: a record's content
        never names a file to delete.
        """
        mine = code_fingerprint()
        removed = 0
        for rec in list(self.stored_records()):
            run_id = rec["run_id"]
            if rec.get("code") == mine:
                continue
            for name in (f"{run_id}.json", f"{run_id}.trajectory.npz", f"{run_id}.trajectory.csv.gz"):
                with contextlib.suppress(FileNotFoundError):
                    (self.runs / name).unlink()
            removed += 1
        return removed

    # --- the table and the metadata ---------------------------------------------------------
    def load_results(self) -> pd.DataFrame:
        """``results.csv`` as a table, checked against ``sweep.json``; rebuilt from the records when damaged.

        Raises
        ------
        ResultsError
            When there is no table, or it is damaged and ``sweep.json`` does not list the runs to rebuild it from.
        """
        p = self.path / "results.csv"
        meta = self.meta()
        if not p.is_file() and not meta.get("run_ids"):
            raise ResultsError(f"results: no results.csv in {str(self.path)!r} (run `pareto-shev sweep` first)")
        if p.is_file():
            table, problem = _read_table(p)
            if problem is None:
                problem = _table_mismatch(table, meta)
        else:
            table, problem = pd.DataFrame(), "missing"
        if problem is None:
            return table
        ids = meta.get("run_ids")
        if not isinstance(ids, list) or not ids:
            raise ResultsError(f"{p}: {problem}, and sweep.json lists no runs to rebuild it from; run the sweep again")
        table = self.rebuild_results(ids, meta)
        missing = int((table.status == "missing").sum())
        note = f"; {missing} runs have no valid record: run the sweep again to recompute them" if missing else ""
        warnings.warn(
            f"{p}: {problem}; rebuilt from runs/ ({len(table) - missing} records){note}", ResultsWarning, stacklevel=2
        )
        return table

    def rebuild_results(self, run_ids: list[str], meta: dict[str, Any] | None = None) -> pd.DataFrame:
        """The results table from the records of ``run_ids`` (the truth), written to ``results.csv``."""
        meta = self.meta() if meta is None else meta
        records = [self.load_record(r) or {"run_id": r, "status": "missing"} for r in run_ids]
        rule = AdmissibleRule.from_dict(meta.get("admissible") or {})
        table = results_table(records, meta.get("groups") or [{}], rule)
        with contextlib.suppress(OSError):
            self.write_results(table)
        return table

    def write_results(self, table: pd.DataFrame) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        return write_with(self.path / "results.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.10g"))

    def meta(self) -> dict[str, Any]:
        """``sweep.json`` ({} when absent; a damaged one is a :class:`ResultsError`)."""
        return self.read_json("sweep.json") or {}

    def write_meta(self, meta: dict[str, Any]) -> None:
        self.write_json("sweep.json", meta)

    def group_scenarios(self) -> dict[str, Scenario]:
        """The scenario of every front, by "GROUP:CYCLE" key."""
        out = {}
        for key, d in self.meta().get("group_scenarios", {}).items():
            try:
                out[key] = scenario_from_dict(d)
            except (ConfigError, AttributeError, TypeError) as exc:
                raise ResultsError(f"{self.path / 'sweep.json'}: group_scenarios.{key}: {exc}") from None
        return out

    def group_labels(self) -> dict[str, str]:
        """A readable label per front: the cycle and the scenario values that define its group."""
        groups = self.meta().get("groups", [{}])
        labels = {}
        for key in self.meta().get("group_scenarios", {}):
            g, cycle = parse_group_key(key)
            values = groups[g] if g < len(groups) else {}
            extra = ", ".join(f"{k.removeprefix('powertrain_fields.')} = {v}" for k, v in values.items())
            labels[key] = cycle + (f" ({extra})" if extra else "")
        return labels

    # --- writing safely ---------------------------------------------------------------------
    def check_writable(self) -> None:
        """Fail now, naming the directory, when results cannot be written there (before any closed loop runs)."""
        check_writable(self.runs)

    @contextlib.contextmanager
    def lock(self, waiting: Callable[[str], None] | None = None) -> Iterator[None]:
        """Hold the directory's lock file while writing into it; a second writer waits for the first.

        ``waiting(message)`` is called once when another process holds the lock.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no coordination
            yield
            return
        self.path.mkdir(parents=True, exist_ok=True)
        with (self.path / ".lock").open("a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                if waiting is not None:
                    waiting(f"waiting for {holder} to finish writing into {self.path}")
                fcntl.flock(fh, fcntl.LOCK_EX)
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()} since {time.strftime('%H:%M:%S')}")
            fh.flush()
            try:
                yield
            finally:
                fh.seek(0)
                fh.truncate()
                fcntl.flock(fh, fcntl.LOCK_UN)

    # --- other documents --------------------------------------------------------------------
    def read_json(self, name: str) -> dict[str, Any] | None:
        """A JSON document of the directory (None when absent; damaged: a :class:`ResultsError`)."""
        p = self.path / name
        if not p.is_file():
            return None
        try:
            doc = json.loads(p.read_bytes())
        except (ValueError, OSError) as exc:
            raise ResultsError(f"{p}: damaged ({type(exc).__name__}); delete it and run again") from None
        if not isinstance(doc, dict):
            raise ResultsError(f"{p}: damaged (not a JSON object); delete it and run again")
        return doc

    def write_json(self, name: str, doc: dict[str, Any]) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        write_json(self.path / name, doc)
        return self.path / name

    def read_csv(self, name: str) -> pd.DataFrame | None:
        p = self.path / name
        if not p.is_file():
            return None
        frame, problem = _read_table(p, required=())
        if problem is not None:
            raise ResultsError(f"{p}: {problem}; delete it and run again")
        return frame

    def write_csv(self, name: str, table: pd.DataFrame, float_format: str = "%.10g") -> Path:
        p = self.path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return write_with(p, lambda tmp: table.to_csv(tmp, index=False, float_format=float_format))


def _checked_run_id(run_id: Any) -> str:
    if not is_run_id(run_id):
        raise ResultsError(f"run_id: not a run id (16 hex digits), got {run_id!r}")
    return run_id


def _read_table(p: Path, required: tuple[str, ...] = REQUIRED_COLUMNS) -> tuple[pd.DataFrame, str | None]:
    """The CSV at ``p`` and why it is damaged (None when it reads as a table with the ``required`` columns)."""
    try:
        table = pd.read_csv(
            p,
            dtype={"run_id": str, "message": str, "audit_flags": str, "energy_kpi_message": str},
            keep_default_na=True,
        )
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError, ValueError, OSError) as exc:
        return pd.DataFrame(), f"damaged ({type(exc).__name__})"
    missing = [c for c in required if c not in table.columns]
    if missing:
        return table, f"damaged (columns missing: {', '.join(missing)})"
    if "group" in required and not pd.api.types.is_integer_dtype(table["group"]):
        return table, "damaged (column group is not whole numbers)"
    if "group" in required:
        numeric = [c for c in NUMERIC_KPIS + IDENTITY_NUMBERS if c in table.columns]
        bad = [c for c in numeric if not pd.api.types.is_numeric_dtype(table[c])]
        if bad:
            return table, f"damaged (column {bad[0]} is not numbers)"
    return table, None


def _table_mismatch(table: pd.DataFrame, meta: dict[str, Any]) -> str | None:
    """Why ``table`` is not the whole table ``meta`` describes (None when it is)."""
    ids = meta.get("run_ids")
    if isinstance(ids, list):
        have = table["run_id"].astype(str).tolist()
        if sorted(have) != sorted(map(str, ids)):
            return f"incomplete ({len(have)} of {len(ids)} runs of sweep.json)"
    elif isinstance(meta.get("runs_total"), int) and len(table) != meta["runs_total"]:
        return f"incomplete ({len(table)} of {meta['runs_total']} runs of sweep.json)"
    bad = ~table["status"].isin(RUN_STATUSES + ("missing",))
    if bad.any():
        return f"damaged (row {int(np.flatnonzero(bad.to_numpy())[0]) + 2} has status {table['status'][bad].iloc[0]!r})"
    return None


def load_results(results_dir: str | Path) -> pd.DataFrame:
    """Read ``results.csv`` from a sweep's results directory (validated; see :meth:`ResultsDir.load_results`)."""
    return ResultsDir(results_dir).load_results()


def read_trajectory(results_dir: str | Path, run_id: str) -> pd.DataFrame:
    """The compact trajectory of one run of a sweep."""
    return ResultsDir(results_dir).read_trajectory(run_id)
