"""Long runs, deselected by default (run with ``pytest -m slow``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import load_sweep

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_default_paper_sweep(tmp_path):
    res = SweepRunner(load_sweep(ROOT / "sweeps" / "paper_udds.toml"), tmp_path, jobs=2).run()
    t = res.table
    assert len(t) == 66 and (t.status == "ok").all()
    front = t[t.is_nondominated]
    assert 3 <= len(front) <= 66
    # the pure-tracking corner tracks best; the a1 = 0 corners do not track at all
    assert t.loc[t.J1.idxmin(), "alpha1"] >= 0.5
    assert t[t.alpha1 == 0].rms_speed_error_mps.min() > 0.2
