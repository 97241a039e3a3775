"""Choosing the horizon solver: ``controller.backend``."""

from __future__ import annotations

from collections.abc import Callable

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.horizon.horizon_problem import HorizonProblem
from pareto_shev.control.solvers.condensed_qp import DenseDaqpSolver, dense_structure
from pareto_shev.control.solvers.solvers import CvxpySolver, FastClarabelSolver, HorizonSolver
from pareto_shev.errors import SolverError
from pareto_shev.model.scenario_powertrain import Case


def make_solver(subject: Scenario | Case, problem: Callable[[], HorizonProblem], backend: str) -> HorizonSolver:
    """The solver for ``backend`` (``config.parameters.SOLVER_BACKENDS``).

    "dense" (condensed QP, DAQP) finds its compiled structure by the scenario, in this process or on
    disk, and calls ``problem`` (which builds the cvxpy problem) only when it must compile; "fast"
    (Clarabel) and "cvxpy" always need the problem.
    """
    if backend == "dense":
        return DenseDaqpSolver(structure=dense_structure(subject, problem))
    if backend == "fast":
        return FastClarabelSolver(problem())
    if backend == "cvxpy":
        return CvxpySolver(problem())
    raise SolverError(f"unknown backend {backend!r}")
