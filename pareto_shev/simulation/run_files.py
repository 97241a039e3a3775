"""Writing one run's results, ``trajectory.csv`` and ``summary.json`` (a results directory's runs are read
through ``studies.results_dir``)."""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pareto_shev.errors import ConfigError
from pareto_shev.files import write_text, write_with
from pareto_shev.simulation.closed_loop import RunResult


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON atomically (``pareto_shev.files``: a failed write names the file and leaves no temporary), NaN as
    null."""
    write_text(path, json.dumps(_json_safe(data), indent=2, sort_keys=False) + "\n")


@contextlib.contextmanager
def writing_folder(folder: str | Path, field: str = "out") -> Iterator[Path]:
    """:func:`check_writable` for the block's writes into ``folder``: a block that fails removes the folders it
    created (those still empty), so a failed command leaves no empty output directory behind."""
    folder = Path(folder)
    created = [p for p in (folder, *folder.parents) if not os.path.lexists(p)]
    check_writable(folder, field)
    try:
        yield folder
    except BaseException:
        for p in created:  # the deepest first
            with contextlib.suppress(OSError):
                p.rmdir()
        raise


def check_writable(folder: str | Path, field: str = "out") -> None:
    """Create ``folder`` and write a file into it, or raise a :class:`ConfigError` naming ``field`` and the folder."""
    folder = Path(folder)
    probe = folder / f".write-test.{os.getpid()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ConfigError(f"{field}: cannot write to {str(folder)!r} ({why})") from None


def write_run(result: RunResult, out_dir: Path) -> dict[str, Path]:
    """Write ``trajectory.csv`` and ``summary.json`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    traj_path = out_dir / "trajectory.csv"
    write_with(traj_path, lambda tmp: result.trajectory.to_csv(tmp, index=False, float_format="%.9g"))
    summary_path = out_dir / "summary.json"
    write_json(summary_path, result.summary)
    return {"trajectory": traj_path, "summary": summary_path}
