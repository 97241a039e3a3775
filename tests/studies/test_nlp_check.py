"""The convexified controller against an independent solution of the ORIGINAL nonconvex P2.

IPOPT (casadi) solves the exact horizon problem (bilinear wheel power, exact battery current,
exact piecewise drivetrain) from several starts; the applied move's relative cost gap is
(J with u(0), P_b(0) pinned to the applied move - J*) / J*.
"""

from __future__ import annotations

import pytest

pytest.importorskip("casadi")

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.model.cycles import load_cycle  # noqa: E402
from pareto_shev.studies.nlp_check import gap_study  # noqa: E402
from tests.helpers import with_controller  # noqa: E402


def launch_times(name: str, until: int) -> list[int]:
    c = load_cycle(name)
    return [t for t in range(1, min(c.steps, until)) if c.speed_mps[t] == 0 and c.speed_mps[t + 1] > 0]


@pytest.mark.parametrize("objectives", ["paper", "energy"])
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_applied_move_gap_below_1e_3(cycle, objectives):
    launches = launch_times(cycle, 210)
    times = sorted(set(launches + [t + 1 for t in launches] + [t + 2 for t in launches] + list(range(15, 210, 23))))
    sc = with_controller(default_scenario().replace(cycle=cycle, duration_s=240), objectives=objectives)
    records = gap_study(sc, times)
    assert len(records) == len(times)
    worst = max(records, key=lambda r: r.relative_gap)
    assert worst.relative_gap <= 1e-3, worst
    # the NLP is a real check: its optimum is never worse than the applied move's
    assert all(r.relative_gap >= -1e-9 for r in records)


def test_nlp_check_command():
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    res = CliRunner().invoke(app, ["nlp-check", "--count", "3", "--until", "60"])
    assert res.exit_code == 0, res.output
    assert "max relative cost gap" in res.output
