"""The paper's Table 1, read from its one source: the shipped powertrain file ``model/powertrain_data/paper.toml``.

The scenario's ``[vehicle]``, ``[engine]`` and ``[battery]`` tables (``config.parameters``) take their defaults from
this file, so that a scenario's tables are edits of it and ``powertrain = "paper"`` with no edits is that file's
powertrain (a test holds the two equal). Read once, at import; the file ships with the package.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

PAPER_FILE = Path(__file__).resolve().parents[1] / "model" / "powertrain_data" / "paper.toml"

with PAPER_FILE.open("rb") as _fh:
    _PAPER: dict[str, Any] = tomllib.load(_fh)


def paper_number(table: str, field: str) -> float:
    """The number ``field`` of the paper file's ``[table]``."""
    return float(_PAPER[table][field])
