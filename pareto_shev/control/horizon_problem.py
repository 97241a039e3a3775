"""The convexified horizon problem of P2 as one DPP-compliant cvxpy problem, built once per run.

Decision vector z (one cvxpy Variable, so that the solver's x is z itself), for k = 0..N-1:
``u`` acceleration [m/s^2], ``pb`` battery power [kW], ``pe`` engine power [kW]; and for the
predicted states at k = 1..N: ``ev`` speed error v - v_d [m/s], ``es`` distance error
s - s_d [m] (positions relative to the reference, so values stay near unit scale), ``soc``.

Everything that changes from step to step is a Parameter: the measured state (as errors), the
reference window, the linearisation of the bilinear wheel power and of the battery current
around the previous plan, and the weights. Terms at k = 0 are constants and are left out.

Two objective sets (``controller.objectives``):

* "paper": w1 J_m + w2 J_f + w3 J_b, the paper's P2.
* "energy": w1 tracking + we S sum u^2 + w2 [sum dt alpha P_e + price (dt / Q_b) sum I_b(P_b)]
  + w3 P_floor max(0, SOC_r - SOC(N))^2: fuel mass plus the charge drawn at a positive price (so
  energy thrown away always costs), and a one-sided charge floor (it pays for keeping charge, never
  for losing it). The charge term is I_b to second order around the linearisation point, as the
  parameters ``ql`` (linear, with w2 and the price folded in, exact at the linearisation point) and
  ``wq`` (the quadratic's scalar weight: w2 price dt / Q_b times I_b's curvature at P_b = 0, an
  approximate Hessian that SQP corrects); the floor's slack is one more decision after the six blocks.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib.metadata import version
from typing import TYPE_CHECKING

import numpy as np

from pareto_shev.cache import content_key
from pareto_shev.config.scenario import Scenario

if TYPE_CHECKING:
    import cvxpy as cp

PARAM_NAMES = (
    "ev0", "es0", "soc0", "dvd", "vd_next",
    "a0", "au", "av", "f0", "fu", "fv", "i0", "i1",
    "w1", "w2", "w3",
)  # fmt: skip
ENERGY_PARAM_NAMES = PARAM_NAMES + ("we", "ql", "wq", "b0", "bu", "bv")
_SCALARS = {"ev0", "es0", "soc0", "w1", "w2", "w3", "we"}
_NONNEG = {"w1", "w2", "w3", "we", "wq"}
WEIGHT_PARAMS = ("w1", "w2", "w3", "we", "wq")
"""Parameters that enter the quadratic part of the cost (the solver's P)."""


ENGINE_CURVATURE = 1e-5
"""[g/kW^2] added to the energy set's fuel per step: a linear fuel map leaves the engine power without curvature,
which an active-set QP cannot factor, and the split between engine and battery so flat that two exact solvers
disagree by 0.4 kW on US06 (1e-6 was measured too small for that); at 20 kW it adds 4e-3 g to a step's 1.2 g.
The exact problem (``control.exact_problem``) has no such term; the measured gaps against it stay below 1e-4."""
BLOCKS = ("u", "pb", "pe", "ev", "es", "soc")
"""The decision vector's blocks of N entries each, in order (the energy set adds the floor's slack)."""


def param_shapes(scenario: Scenario) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every Parameter of the scenario's horizon problem, in the compiled order (no cvxpy)."""
    n = scenario.controller.horizon_steps
    names = ENERGY_PARAM_NAMES if scenario.controller.objectives == "energy" else PARAM_NAMES
    return {name: (() if name in _SCALARS else (n,)) for name in names}


def block_slices(horizon: int) -> dict[str, slice]:
    """Where each block of the decision vector lies."""
    return {name: slice(i * horizon, (i + 1) * horizon) for i, name in enumerate(BLOCKS)}


def structure_key(scenario: Scenario) -> str:
    """The key of the compiled structure of the scenario's horizon problem, without building it.

    :func:`pareto_shev.cache.content_key` of every parameter the problem's constants come from (vehicle,
    engine, battery and the controller, whose backend does not change the problem), so any change of
    any of their values, and any change of the package's code, is a new key; plus the versions of cvxpy
    (whose canonicalisation the compiled map records) and of numpy, scipy and DAQP.
    """
    controller = dataclasses.replace(scenario.controller, backend="dense")
    libraries = [version(name) for name in ("cvxpy", "numpy", "scipy", "daqp")]
    return content_key("horizon-structure", scenario.vehicle, scenario.engine, scenario.battery, controller, libraries)


@dataclass
class HorizonProblem:
    """The cvxpy problem and its Parameters (see module docstring)."""

    problem: cp.Problem
    z: cp.Variable
    params: dict[str, cp.Parameter]
    horizon: int
    key: str
    """:func:`structure_key` of the scenario it was built from: every compiled form of it is found by this."""
    names: tuple[str, ...] = PARAM_NAMES
    free_blocks: tuple[str, ...] = ("u", "pb")
    """The blocks the equality rows do not determine (the energy set's engine power is free: P_e + P_b >= need)."""

    def slices(self) -> dict[str, slice]:
        return block_slices(self.horizon)

    @property
    def param_order(self) -> list[cp.Parameter]:
        """Parameters in a fixed order (the order of the compiled parameter vector)."""
        return [self.params[k] for k in self.names]


def build_horizon_problem(scenario: Scenario) -> HorizonProblem:
    """Build the parametrised convex horizon problem for ``scenario`` (DPP-compliant)."""
    import cvxpy as cp  # here, not at import: the dense backend's cached structure needs no cvxpy

    c = scenario.controller
    veh, eng, batt = scenario.vehicle, scenario.engine, scenario.battery
    n, dt = c.horizon_steps, c.dt_s
    energy = c.objectives == "energy"
    names = ENERGY_PARAM_NAMES if energy else PARAM_NAMES
    p: dict[str, cp.Parameter] = {}
    for name, shape in param_shapes(scenario).items():
        p[name] = cp.Parameter(shape, name=name, nonneg=name in _NONNEG)

    size = 6 * n + (1 if energy else 0)
    z = cp.Variable(size, name="z")
    u, pb, pe, ev, es, soc = (z[i * n : (i + 1) * n] for i in range(6))
    shift = np.eye(n, k=-1)  # (shift @ x)[k] = x[k-1], 0 at k = 0
    e0 = np.zeros(n)
    e0[0] = 1.0
    ev_at_k = shift @ ev  # speed error at the start of step k (k = 0 enters through a0)
    soc_coeff = dt / batt.capacity_c

    constraints = [
        ev == shift @ ev + p["ev0"] * e0 + dt * u - p["dvd"],
        es == shift @ es + p["es0"] * e0 + dt * ev_at_k + dt * p["ev0"] * e0,
        soc == shift @ soc + p["soc0"] * e0 - soc_coeff * (p["i0"] + cp.multiply(p["i1"], pb)),
        ev >= -p["vd_next"],
        ev <= veh.speed_max_mps - p["vd_next"],
        p["f0"] + cp.multiply(p["fu"], u) + cp.multiply(p["fv"], ev_at_k) <= veh.force_max_n / 1000.0,
        p["f0"] + cp.multiply(p["fu"], u) + cp.multiply(p["fv"], ev_at_k) >= veh.force_min_n / 1000.0,
        pb >= batt.power_min_kw,
        pb <= batt.power_max_kw,
        pe >= 0.0,
        pe <= eng.power_max_kw,
        soc >= batt.soc_min,
        soc <= batt.soc_max,
    ]
    # Each objective as z' H z + g' z with constant H, g: quad_form of the bare Variable keeps
    # cvxpy from adding auxiliary variables, so the solver's x is z itself (the fast backend needs it).
    idx = {name: np.arange(i * n, (i + 1) * n) for i, name in enumerate(("u", "pb", "pe", "ev", "es", "soc"))}
    if energy:
        slack = z[6 * n]
        constraints += [slack >= 0.0, slack >= c.soc_ref - soc[n - 1]]
        constraints += [pe + pb >= p["a0"] + cp.multiply(p["au"], u) + cp.multiply(p["av"], ev_at_k),
                        pe + pb >= p["b0"] + cp.multiply(p["bu"], u) + cp.multiply(p["bv"], ev_at_k)]
        track = _quadratic(
            z, size, [(idx["es"], c.q_position_per_m2, 1.0, 0.0), (idx["ev"], c.q_speed_per_mps2, 1.0, 0.0)]
        )
        effort = _quadratic(z, size, [(idx["u"], c.s_accel, 1.0, 0.0)])
        # fuel mass (the idle fuel beta is a constant); the tiny curvature keeps the condensed Hessian definite
        curvature = _quadratic(z, size, [(idx["pe"], ENGINE_CURVATURE, 1.0, 0.0)])
        fuel_g = dt * eng.fuel_alpha_gps_per_kw * cp.sum(pe) + curvature
        charge = p["ql"] @ pb + p["wq"] @ cp.square(z)[n : 2 * n]
        floor = _quadratic(z, size, [(np.array([6 * n]), c.soc_floor_weight, 1.0, 0.0)])
        objective = cp.Minimize(p["w1"] * track + p["we"] * effort + p["w2"] * fuel_g + charge + p["w3"] * floor)
        return HorizonProblem(cp.Problem(objective, constraints), z, p, n, structure_key(scenario), names,
                              ("u", "pb", "pe"))  # fmt: skip
    constraints.append(pe + pb == p["a0"] + cp.multiply(p["au"], u) + cp.multiply(p["av"], ev_at_k))
    j_m = _quadratic(
        z,
        6 * n,
        [
            (idx["es"], c.q_position_per_m2, 1.0, 0.0),
            (idx["ev"], c.q_speed_per_mps2, 1.0, 0.0),
            (idx["u"], c.s_accel, 1.0, 0.0),
        ],
    )
    # fuel per step dt (alpha P_e + beta) [g]
    j_f = _quadratic(z, 6 * n, [(idx["pe"], c.r_fuel_per_g2, dt * eng.fuel_alpha_gps_per_kw, dt * eng.fuel_beta_gps)])
    j_b = _quadratic(z, 6 * n, [(idx["soc"], c.p_soc, 1.0, -c.soc_ref)])
    objective = cp.Minimize(p["w1"] * j_m + p["w2"] * j_f + p["w3"] * j_b)
    return HorizonProblem(cp.Problem(objective, constraints), z, p, n, structure_key(scenario))


def _quadratic(z: cp.Variable, size: int, terms: list[tuple[np.ndarray, float, float, float]]) -> cp.Expression:
    """sum over terms of weight * sum_k (scale z[i_k] + offset)^2, without the constant part."""
    import cvxpy as cp

    h = np.zeros((size, size))
    g = np.zeros(size)
    for index, weight, scale, offset in terms:
        h[index, index] += weight * scale * scale
        g[index] += 2.0 * weight * scale * offset
    return cp.quad_form(z, h, assume_PSD=True) + g @ z
