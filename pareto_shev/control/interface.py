"""What every controller of the closed loop sees and returns, and the protocol it implements.

The closed loop (``simulation.closed_loop.simulate``) drives any object that satisfies
:class:`Controller`: the convexified MOMPC (``control.mompc``), the exact NMPC (``control.exact.nmpc``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pareto_shev.config.weights import Weights
from pareto_shev.control.preview import ExactPreview, Preview
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import Case

EXACT = ExactPreview()
"""The paper's preview: the cycle's reference over the horizon."""


@dataclass(frozen=True)
class Observation:
    """What the controller sees at time t: the measured state and the reference window."""

    speed_mps: float
    position_error_m: float
    soc: float
    ref_speed_mps: np.ndarray  # v_d(t..t+N)
    grade: np.ndarray  # grade(t..t+N)
    t: int = 0  # the step
    engine_on: bool = True  # the engine's state over the last step
    engine_steps: int = 10**9  # how many steps it has held that state (large: long enough for any minimum time)
    engine_power_kw: float = 0.0  # the genset's power over the last step [kW] (where its response starts from)


@dataclass(frozen=True, kw_only=True)
class Decision:
    """The move to apply and how it was obtained.

    Attributes
    ----------
    accel_mps2, battery_power_kw : the first move of the plan (u(0) [m/s^2], P_b(0) [kW]).
    engine_power_kw : the planned engine power at k = 0 [kW] (NaN when the controller does not plan it).
    status : "optimal" or the solver's status when it failed.
    solve_time_s : time in the solver(s) for this step [s].
    iterations : solves used (SQP iterations).
    fallback : True when the shifted previous plan was applied instead of a new solution.
    plan_accel, plan_battery_kw : the whole plan over the horizon.
    """

    accel_mps2: float
    battery_power_kw: float
    engine_power_kw: float
    status: str
    solve_time_s: float
    iterations: int
    fallback: bool
    plan_accel: np.ndarray = field(repr=False)
    plan_battery_kw: np.ndarray = field(repr=False)
    engine_on: bool = True
    """The engine's state the controller wants for the step (an always-on engine ignores it)."""
    plan_engine_on: np.ndarray | None = field(default=None, repr=False)
    """The engine pattern the plan was solved at (one 0/1 per step), where the engine may switch off; else None."""


class Controller(Protocol):
    """A receding-horizon controller the closed loop can drive."""

    weights: Weights

    def reset(self) -> None:
        """Forget the previous plan (start of a new run)."""

    def prepare(self, case: Case, cycle: Cycle | None) -> None:
        """Know the run's case (``model.scenario_powertrain``) and cycle before its first step (what needs the whole
        reference); ``cycle`` None where the controller may not know the cycle beyond its horizon
        (``control.preview``)."""

    def set_weights(self, weights: Weights) -> None:
        """Set the weights in force from the next step on."""

    def step(self, obs: Observation) -> Decision:
        """The move to apply at the observed state."""


def observation_at(
    cycle: Cycle,
    t: int,
    horizon: int,
    speed: float,
    position: float,
    soc: float,
    engine_on: bool = True,
    engine_steps: int = 10**9,
    engine_power_kw: float = 0.0,
    preview: Preview = EXACT,
) -> Observation:
    """The controller's view at step t of ``cycle`` given the measured state, the reference over the horizon as
    ``preview`` predicts it (``control.preview``; default: the cycle's)."""
    vd, grade = preview.window(cycle, t, horizon)
    s_d = cycle.ref_position_m[min(t, cycle.steps)]
    return Observation(
        speed_mps=speed,
        position_error_m=position - s_d,
        soc=soc,
        ref_speed_mps=vd,
        grade=grade,
        t=t,
        engine_on=engine_on,
        engine_steps=engine_steps,
        engine_power_kw=engine_power_kw,
    )
