"""Choosing the horizon solver: ``controller.backend``."""

from __future__ import annotations

from pareto_shev.control.condensed_qp import DenseDaqpSolver
from pareto_shev.control.horizon_problem import HorizonProblem
from pareto_shev.control.solvers import CvxpySolver, FastClarabelSolver, HorizonSolver
from pareto_shev.errors import SolverError

SOLVERS = {"dense": DenseDaqpSolver, "fast": FastClarabelSolver, "cvxpy": CvxpySolver}
"""Backend name -> solver class (``config.parameters.SOLVER_BACKENDS`` lists the same names)."""


def make_solver(hp: HorizonProblem, backend: str) -> HorizonSolver:
    """The solver for ``backend``: "dense" (condensed QP, DAQP), "fast" (Clarabel) or "cvxpy"."""
    try:
        return SOLVERS[backend](hp)
    except KeyError:
        raise SolverError(f"unknown backend {backend!r}") from None
