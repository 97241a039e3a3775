"""The convexified horizon problem of P2 as one DPP-compliant cvxpy problem, built once per run.

Decision vector z (one cvxpy Variable, so that the solver's x is z itself), for k = 0..N-1:
``u`` acceleration [m/s^2], ``pb`` battery power [kW], ``pe`` engine power [kW]; and for the
predicted states at k = 1..N: ``ev`` speed error v - v_d [m/s], ``es`` distance error
s - s_d [m] (positions relative to the reference, so values stay near unit scale), ``soc``.
An objective set may add decisions after these six blocks (the energy set's floor slack).

Everything that changes from step to step is a Parameter, one per block of the step values
(``control.horizon.step_layout``, each block declared with its unit and meaning): the measured state (as errors),
the reference window, the linearisation along the previous plan of the wheel power, of the drivetrain map (its
motoring line; the energy set's generating and kink lines), of the battery current (I_b = i0 + i1 P_b + is SOC_k
with SOC_k the SOC at the step's start, so that the predicted SOC feeds back on the current as the OCV(SOC) table
makes it; ``is`` is 0 at k = 0, where SOC_k is measured, and for a battery whose OCV and resistance are constants)
and, for a genset that is not affine, of its fuel curve (the fuel model's blocks: the objective set's fuel term to
second order at the plan's engine power, the weight folded in); and the weights. Terms at k = 0 are constants and
are left out.

What the powertrain contributes comes from its component objects (``model.powertrain``); what the
objective set contributes (its drivetrain balance, its cost, its own blocks) from its object
(``control.objective_sets``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

import numpy as np

from pareto_shev.cache import content_key
from pareto_shev.config.scenario import Scenario
from pareto_shev.control.horizon import step_layout as sl
from pareto_shev.control.horizon.layout import HORIZON_BLOCKS, VectorLayout, horizon_layout
from pareto_shev.control.horizon.problem_parts import ProblemParts
from pareto_shev.control.horizon.step_layout import ordered_blocks
from pareto_shev.control.objective_sets import objective_set
from pareto_shev.model.components.step_blocks import StepBlock
from pareto_shev.model.scenario_powertrain import Case, resolve_case

if TYPE_CHECKING:
    import cvxpy as cp

    from pareto_shev.model.powertrain import Powertrain


def step_blocks(subject: Scenario | Case) -> tuple[StepBlock, ...]:
    """Every block of the case's step values (``control.horizon.step_layout``), the QP's parameters first in the
    compiled order: the horizon problem's own, the objective set's, the genset's fuel model's, the engine rule's."""
    case = resolve_case(subject)
    pt = case.powertrain
    return ordered_blocks(
        objective_set(case.scenario.controller.objectives).step_blocks,
        pt.genset.convex_fuel().step_blocks,
        pt.engine.step_blocks,
        pt.genset_response.step_blocks,
    )


def block_slices(horizon: int) -> dict[str, slice]:
    """Where each block of the decision vector lies."""
    return horizon_layout(horizon).slices(HORIZON_BLOCKS)


def structure_key(subject: Scenario | Case) -> str:
    """The key of the compiled structure of the scenario's horizon problem, without building it.

    :func:`pareto_shev.cache.content_key` of the powertrain (every component's numbers and tables) and
    the controller settings (whose backend does not change the problem), so any change of any of their
    values, and any change of the package's code, is a new key; plus the versions of cvxpy (whose
    canonicalisation the compiled map records) and of numpy, scipy and DAQP.
    """
    case = resolve_case(subject)
    controller = dataclasses.replace(case.scenario.controller, backend="dense")
    libraries = [version(name) for name in ("cvxpy", "numpy", "scipy", "daqp")]
    return content_key("horizon-structure", case.powertrain, controller, libraries)


@dataclass
class HorizonProblem:
    """The cvxpy problem and its Parameters (see module docstring)."""

    problem: cp.Problem
    z: cp.Variable
    params: dict[StepBlock, cp.Parameter]
    horizon: int
    key: str
    """:func:`structure_key` of the scenario it was built from: every compiled form of it is found by this."""
    blocks: tuple[StepBlock, ...]
    """:func:`step_blocks` of its case (the Parameters are those that are the QP's, in this order)."""
    layout: VectorLayout
    """The decision vector's named segments (the horizon blocks, then the objective set's own decisions)."""
    free_blocks: tuple[str, ...] = ("u", "pb")
    """The blocks the equality rows do not determine (the energy set's engine power is free: P_e + P_b >= need)."""

    def slices(self) -> dict[str, slice]:
        return self.layout.slices(HORIZON_BLOCKS)

    @property
    def param_order(self) -> list[cp.Parameter]:
        """Parameters in a fixed order (the order of the compiled parameter vector)."""
        return [self.params[b] for b in self.blocks if b.parameter]


def _dynamics_and_limits(
    p: dict[StepBlock, Any], blocks: dict[str, Any], pt: Powertrain, dt: float, shift: np.ndarray, ev_at_k
) -> list:
    """The prediction (speed and distance errors, SOC) and the box limits of the horizon, in their row order."""
    import cvxpy as cp

    u, pb, ev, es, soc = (blocks[name] for name in ("u", "pb", "ev", "es", "soc"))
    pe = blocks["pe"]
    n = shift.shape[0]
    e0 = np.zeros(n)
    e0[0] = 1.0
    soc_coeff = dt / pt.battery.capacity_c
    pb_min, pb_max = pt.battery.qp_power_box_kw()
    force = p[sl.FORCE_0] + cp.multiply(p[sl.FORCE_U], u) + cp.multiply(p[sl.FORCE_V], ev_at_k)
    ev0 = p[sl.SPEED_ERROR_0]
    current = p[sl.CURRENT_0] + cp.multiply(p[sl.CURRENT_PB], pb) + cp.multiply(p[sl.CURRENT_SOC], shift @ soc)
    return [
        ev == shift @ ev + ev0 * e0 + dt * u - p[sl.REF_SPEED_CHANGE],
        es == shift @ es + p[sl.DISTANCE_ERROR_0] * e0 + dt * ev_at_k + dt * ev0 * e0,
        soc == shift @ soc + p[sl.SOC_0] * e0 - soc_coeff * current,
        ev >= -p[sl.REF_SPEED_NEXT],
        ev <= pt.speed_limit_mps - p[sl.REF_SPEED_NEXT],
        force <= pt.qp_force_max_n / 1000.0,
        force >= pt.force_min_n / 1000.0,
        pb >= pb_min,
        pb <= pb_max,
        pe >= 0.0,
        pe <= pt.engine.engine_max(p, pt.genset.power_max_kw),
        soc >= pt.battery.soc_min,
        soc <= pt.battery.soc_max,
        *pt.genset_response.horizon_rows(pe, p, dt, pt.genset.power_max_kw),
    ]


def build_horizon_problem(subject: Scenario | Case) -> HorizonProblem:
    """Build the parametrised convex horizon problem for a case (or a scenario: resolved here; DPP-compliant)."""
    import cvxpy as cp  # here, not at import: the dense backend's cached structure needs no cvxpy

    case = resolve_case(subject)
    scenario, pt = case.scenario, case.powertrain
    c = scenario.controller
    objectives = objective_set(c.objectives)
    n, dt = c.horizon_steps, c.dt_s
    blocks_of_values = step_blocks(case)
    p = {b: cp.Parameter(b.shape(n), name=b.name, nonneg=b.weight) for b in blocks_of_values if b.parameter}

    layout = horizon_layout(n, objectives.extra_decisions)
    z = cp.Variable(layout.size, name="z")
    blocks = {name: z[layout.slice(name)] for name in HORIZON_BLOCKS}
    u, pb, pe, ev, es, soc = (blocks[name] for name in HORIZON_BLOCKS)
    shift = np.eye(n, k=-1)  # (shift @ x)[k] = x[k-1], 0 at k = 0
    ev_at_k = shift @ ev  # speed error at the start of step k (k = 0 enters through a0)
    constraints = _dynamics_and_limits(p, blocks, pt, dt, shift, ev_at_k)
    parts = ProblemParts(
        z,
        layout,
        n,
        blocks,
        p,
        scenario,
        pt,
        p[sl.MOTORING_0] + cp.multiply(p[sl.MOTORING_U], u) + cp.multiply(p[sl.MOTORING_V], ev_at_k),
    )
    objective, extra = objectives.build(parts, ev_at_k)
    constraints[3:3] = extra  # the balance after the dynamics, as it always stood (row order shapes the data)
    return HorizonProblem(
        cp.Problem(cp.Minimize(objective), constraints),
        z,
        p,
        n,
        structure_key(case),
        blocks_of_values,
        layout,
        objectives.free_blocks,
    )
