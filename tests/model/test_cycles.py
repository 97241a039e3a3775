from __future__ import annotations

import numpy as np
import pytest

from pareto_shev.errors import CycleError
from pareto_shev.model.cycles import SHIPPED_CYCLES, load_cycle

# duration, distance and top speed from the provenance note shipped with the cycles
EXPECTED = {
    "udds": (1369, 11.99, 25.35),
    "hwfet": (765, 16.51, 26.78),
    "us06": (600, 12.89, 35.90),
    "wltc3b": (1800, 23.27, 36.47),
}


@pytest.mark.parametrize("name", SHIPPED_CYCLES)
def test_shipped_cycles_match_provenance(name):
    c = load_cycle(name)
    duration, km, vmax = EXPECTED[name]
    assert c.steps == duration
    assert c.ref_position_m[-1] / 1000 == pytest.approx(km, abs=0.01)
    assert c.speed_mps.max() == pytest.approx(vmax, abs=0.01)


def test_reference_is_euler_consistent_and_held_past_end():
    c = load_cycle("udds")
    s = c.ref_position_m
    np.testing.assert_allclose(np.diff(s), c.speed_mps[:-1] * c.dt_s)
    vd, _ = c.reference_window(c.steps - 2, 10)
    assert len(vd) == 11 and np.all(vd[2:] == c.speed_mps[-1])


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("time_s,speed\n0,1\n1,2\n", "missing column 'speed_mps'"),
        ("time_s,speed_mps\n0,1\n1,-2\n", "row 2: negative speed_mps"),
        ("time_s,speed_mps\n0,1\n2,2\n3,1\n", "row 3: time_s is not uniform"),
        ("time_s,speed_mps\n0,1\n1,2\n1,1\n", "row 3: time_s does not increase"),
        ("time_s,speed_mps\n0,1\n1,nan\n", "row 2: column 'speed_mps' is not a finite number"),
        ("time_s,speed_mps\n0,1\n1,abc\n", "row 2: column 'speed_mps'"),
    ],
)
def test_bad_csv_names_the_row(tmp_path, text, needle):
    p = tmp_path / "c.csv"
    p.write_text(text)
    with pytest.raises(CycleError) as exc:
        load_cycle(p)
    assert needle in str(exc.value)


def test_user_csv_and_resampling(tmp_path):
    p = tmp_path / "mine.csv"
    p.write_text("time_s,speed_mps,grade\n0,0,0\n1,2,0.01\n2,4,0.01\n")
    c = load_cycle(p)
    assert c.name == "mine" and c.grade[1] == 0.01
    r = c.resampled(0.5)
    assert r.steps == 4 and r.speed_mps[1] == pytest.approx(1.0)
    with pytest.raises(CycleError, match="neither a shipped cycle"):
        load_cycle("nonexistent_cycle")
