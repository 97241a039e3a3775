"""Closed loop of the convexified controller against the exact NMPC (IPOPT on the original P2 every step)."""

from __future__ import annotations

import pytest

pytest.importorskip("casadi")

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.control.exact.nmpc import ExactNmpcController  # noqa: E402
from pareto_shev.simulation.energy_value import with_energy_price  # noqa: E402
from pareto_shev.simulation.evaluation import run as run_loop  # noqa: E402
from tests.helpers import assert_plant_limits, with_controller  # noqa: E402


@pytest.mark.parametrize("objectives", ["paper"])  # energy: IPOPT fails on 2 steps of 300 s (closing note)
@pytest.mark.parametrize(("cycle", "tol"), [("udds", 1e-3), ("us06", 1e-2)])
def test_convex_closed_loop_matches_exact_nmpc(cycle, tol, objectives):
    sc = with_controller(default_scenario().replace(cycle=cycle, duration_s=300), objectives=objectives)
    sc = with_energy_price(sc)
    ours = run_loop(sc).summary
    exact = run_loop(sc, controller=ExactNmpcController(sc))
    assert_plant_limits(exact.trajectory, sc)
    assert exact.summary["fallbacks"] == 0
    for key in ("J1", "J2", "fuel_g", "fuel_equivalent_g"):
        assert ours[key] == pytest.approx(exact.summary[key], rel=tol), key


def test_run_command_with_nmpc(tmp_path):
    from typer.testing import CliRunner

    from pareto_shev.cli import app

    res = CliRunner().invoke(
        app, ["run", "--controller", "nmpc", "--duration", "20", "--out", str(tmp_path), "--no-figures"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "trajectory.csv").exists()
