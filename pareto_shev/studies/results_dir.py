"""The results directory: the only code that reads and writes ``results.csv``, ``sweep.json`` and ``runs/``.

Layout::

    results.csv          one row per run (objectives, KPIs, weights, status, front membership)
    sweep.json           the definition as run, normalisation scales, timings, versions
    runs/<run_id>.json   one record per finished run (written the moment it finishes)
    runs/<run_id>.trajectory.csv.gz   its trajectory (compact)

Every writer goes through a temporary file and a rename, so a killed process leaves either the
old file or the new one, never a torn one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from pareto_shev.config.scenario import Scenario, scenario_from_dict
from pareto_shev.errors import ConfigError
from pareto_shev.simulation.run_files import write_json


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


class ResultsDir:
    """One results directory (it need not exist yet; readers say so clearly when a file is missing)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.runs = self.path / "runs"

    # --- runs -------------------------------------------------------------------------------
    def record_path(self, run_id: str) -> Path:
        return self.runs / f"{run_id}.json"

    def trajectory_path(self, run_id: str) -> Path:
        return self.runs / f"{run_id}.trajectory.csv.gz"

    def load_record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or None when it is missing or torn (then it runs again)."""
        p = self.record_path(run_id)
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text())
        except json.JSONDecodeError:
            return None

    def store(self, record: dict[str, Any], trajectory_gz: bytes | None) -> None:
        """Store one finished run: its compressed trajectory first, then the record that marks it done."""
        self.runs.mkdir(parents=True, exist_ok=True)
        if trajectory_gz is not None:
            tp = self.trajectory_path(record["run_id"])
            tmp = tp.with_suffix(".tmp")
            tmp.write_bytes(trajectory_gz)
            tmp.replace(tp)
        write_json(self.record_path(record["run_id"]), record)

    def read_trajectory(self, run_id: str) -> pd.DataFrame:
        """The compact trajectory of one run."""
        p = self.trajectory_path(run_id)
        if not p.is_file():
            raise ConfigError(f"run_id: no trajectory for {run_id!r} in {str(self.path)!r}")
        return pd.read_csv(p, dtype={"solver_status": str})

    # --- the table and the metadata ---------------------------------------------------------
    def load_results(self) -> pd.DataFrame:
        """``results.csv`` as a table."""
        p = self.path / "results.csv"
        if not p.is_file():
            raise ConfigError(f"results: no results.csv in {str(self.path)!r} (run `pareto-shev sweep` first)")
        return pd.read_csv(p, dtype={"run_id": str, "message": str}, keep_default_na=True)

    def write_results(self, table: pd.DataFrame) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        tmp = self.path / "results.csv.tmp"
        table.to_csv(tmp, index=False, float_format="%.10g")
        out = self.path / "results.csv"
        tmp.replace(out)
        return out

    def meta(self) -> dict[str, Any]:
        """``sweep.json`` ({} when absent)."""
        return self.read_json("sweep.json") or {}

    def write_meta(self, meta: dict[str, Any]) -> None:
        self.write_json("sweep.json", meta)

    def group_scenarios(self) -> dict[str, Scenario]:
        """The scenario of every front, by "GROUP:CYCLE" key."""
        return {key: scenario_from_dict(d) for key, d in self.meta().get("group_scenarios", {}).items()}

    def group_labels(self) -> dict[str, str]:
        """A readable label per front: the cycle and the scenario values that define its group."""
        groups = self.meta().get("groups", [{}])
        labels = {}
        for key in self.meta().get("group_scenarios", {}):
            g, cycle = parse_group_key(key)
            values = groups[g] if g < len(groups) else {}
            extra = ", ".join(f"{k} = {v}" for k, v in values.items())
            labels[key] = cycle + (f" ({extra})" if extra else "")
        return labels

    # --- other documents --------------------------------------------------------------------
    def read_json(self, name: str) -> dict[str, Any] | None:
        p = self.path / name
        return json.loads(p.read_text()) if p.is_file() else None

    def write_json(self, name: str, doc: dict[str, Any]) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        write_json(self.path / name, doc)
        return self.path / name

    def read_csv(self, name: str) -> pd.DataFrame | None:
        p = self.path / name
        return pd.read_csv(p) if p.is_file() else None

    def write_csv(self, name: str, table: pd.DataFrame, float_format: str = "%.10g") -> Path:
        p = self.path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        table.to_csv(tmp, index=False, float_format=float_format)
        tmp.replace(p)
        return p


def load_results(results_dir: str | Path) -> pd.DataFrame:
    """Read ``results.csv`` from a sweep's results directory."""
    return ResultsDir(results_dir).load_results()


def read_trajectory(results_dir: str | Path, run_id: str) -> pd.DataFrame:
    """The compact trajectory of one run of a sweep."""
    return ResultsDir(results_dir).read_trajectory(run_id)
