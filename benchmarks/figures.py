"""The headline figures the README and the docs quote, in one file: ``docs/figures.json``.

A benchmark or study that measures a quoted figure records it here (``--record``); the prose quotes it as
``2.7x<!--fig:NAME-->`` and ``tests/test_docs_figures.py`` holds every quote to the file, so a figure changes in
one place and a stale quote fails the tests.
"""

from __future__ import annotations

import datetime
import json
from pathlib import Path

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures.json"


def load() -> dict[str, dict]:
    """Every recorded figure: name -> {value, unit, what, by, measured}."""
    return json.loads(FIGURES.read_text()) if FIGURES.exists() else {}


def record(name: str, value: float, unit: str, what: str, by: str) -> None:
    """Record (or replace) one figure, dated today, in ``docs/figures.json``."""
    figures = load()
    figures[name] = {
        "value": value,
        "unit": unit,
        "what": what,
        "by": by,
        "measured": datetime.date.today().isoformat(),
    }
    FIGURES.write_text(json.dumps(dict(sorted(figures.items())), indent=2) + "\n")
