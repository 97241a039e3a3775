"""The docs quote their headline figures from one file (``docs/figures.json``, written by the benchmarks and
studies that measure them, ``benchmarks/figures.py``): every quote ``VALUE<!--fig:NAME-->`` in the README and
``docs/`` is the recorded figure to the digits it shows, every figure is quoted, and no page reads as a lab diary."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
QUOTE = re.compile(r"(-?\d+(?:\.\d+)?)\s?([^\s<\d]{0,4})<!--fig:([a-z0-9_]+)-->")
DIARY = re.compile(r"this round|\(later\)|the round's|as it always stood|stay as they were", re.IGNORECASE)


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def figures() -> dict[str, dict]:
    return json.loads((ROOT / "docs" / "figures.json").read_text())


def quote_problems(text: str, recorded: dict[str, dict]) -> list[str]:
    """Each quote that names no recorded figure, or shows another value or unit than the recorded one."""
    problems = []
    for m in QUOTE.finditer(text):
        shown, unit, name = m.group(1), m.group(2), m.group(3)
        fig = recorded.get(name)
        if fig is None:
            problems.append(f"{name}: not in docs/figures.json")
            continue
        decimals = len(shown.split(".")[1]) if "." in shown else 0
        if f"{fig['value']:.{decimals}f}" != shown or unit != fig["unit"]:
            problems.append(f"{name}: quoted {shown}{unit}, recorded {fig['value']}{fig['unit']}")
    return problems


def test_every_quote_is_the_recorded_figure():
    recorded = figures()
    problems = [f"{p.name}: {why}" for p in pages() for why in quote_problems(p.read_text(), recorded)]
    assert not problems, problems


def test_every_recorded_figure_is_quoted_and_says_where_it_comes_from():
    recorded = figures()
    quoted = {m.group(3) for p in pages() for m in QUOTE.finditer(p.read_text())}
    assert set(recorded) <= quoted, sorted(set(recorded) - quoted)
    for name, fig in recorded.items():
        assert fig["by"] and fig["what"] and re.fullmatch(r"\d{4}-\d\d-\d\d", fig["measured"]), name
        assert (ROOT / fig["by"].split()[0]).is_file(), f"{name}: {fig['by']} does not exist"


@pytest.mark.parametrize(
    ("text", "fails"),
    [
        ("about 2.7x<!--fig:ratio--> a step", False),
        ("about 2.8x<!--fig:ratio--> a step", True),
        ("about 2.7 g<!--fig:ratio--> a step", True),
        ("about 3x<!--fig:ratio--> a step", False),
        ("about 2.7x<!--fig:other--> a step", True),
    ],
)
def test_the_quote_check_can_fail(text, fails):
    recorded = {"ratio": {"value": 2.69, "unit": "x"}}
    assert bool(quote_problems(text, recorded)) is fails


def test_no_page_reads_as_a_lab_diary():
    marks = [f"{p.name}: {m.group(0)!r}" for p in pages() for m in DIARY.finditer(p.read_text())]
    assert not marks, marks
