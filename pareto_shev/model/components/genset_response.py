"""How fast the genset's electric power can rise: instant (the paper's, and every powertrain without a
``[genset.response]`` table), or FASTSim's fuel-converter ramp.

FASTSim's model (its fuel converter's ``pwr_ramp_lag_seconds`` and ``pwr_out_max_init_watts``): the power the
genset can deliver over step k is

    P_avail,k = min(P_max, max(P_init, P_k-1 + P_max dt / ramp_lag_s)),

P_k-1 the power it delivered over step k-1 (0 before the first step and while the engine is off); the power may fall
at once. The plant delivers at most P_avail,k (``model.plant``); the horizon QP bounds its plan by the same
recursion from the measured power (:meth:`GensetResponse.horizon_rows`): P_e,0 <= P_avail,0 and
P_e,k <= P_e,k-1 + P_max dt / ramp_lag_s. That is the recursion itself where P_init <= P_max dt / ramp_lag_s (FASTSim's
default P_init, P_max x 1 s / ramp_lag_s, at dt >= 1 s), and tighter than the plant's where P_init is larger (the
plan then rises from a start no faster than the ramp: never more than the plant allows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Protocol, TypeVar

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.step_blocks import StepBlock, StepValues

ENGINE_AVAILABLE_0 = StepBlock(
    "engine_available_0", False, "kW", "the power the genset can deliver over the horizon's first step"
)


T = TypeVar("T")


class ResponseCases(Protocol, Generic[T]):
    """What a caller does with each kind of response: the response calls its own (:meth:`GensetResponse.choose`)."""

    def instant(self) -> T: ...
    def ramped(self, response: RampResponse) -> T: ...


class GensetResponse(Protocol):
    """How fast the genset's power can rise (module docstring)."""

    step_blocks: tuple[StepBlock, ...]
    """Its blocks of the controller's horizon-problem step values."""
    trajectory_columns: tuple[str, ...]
    """The plant's StepRecord fields a run's trajectory records for it (``engine_available_kw``: P_avail,k)."""

    def available_kw(self, delivered_kw: float, dt_s: float, power_max_kw: float) -> float:
        """P_avail for the next step after a step that delivered ``delivered_kw`` (0 while off) [kW]."""
        ...

    def available_along(self, delivered_kw: np.ndarray, dt_s: float, power_max_kw: float) -> np.ndarray:
        """P_avail of every step of a run that delivered ``delivered_kw`` (0 while off) step by step, as if the
        engine ran (the audit's "the powertrain gave all it had") [kW]."""
        ...

    def horizon_rows(self, pe: Any, params: dict[StepBlock, Any], dt_s: float, power_max_kw: float) -> list:
        """The horizon QP's constraints on its engine powers ``pe`` (a cvxpy expression of N entries)."""
        ...

    def set_values(self, values: StepValues, delivered_kw: float, dt_s: float, power_max_kw: float) -> None:
        """Fill its step values from the power the genset delivered over the last step."""
        ...

    def exact_rows(
        self, pe: list, available_0: Any, dt_s: float, power_max_kw: float
    ) -> list[tuple[Any, float, float]]:
        """The exact problem's rows (expression, lower, upper) on its engine powers ``pe`` (casadi expressions, one
        per step), ``available_0`` the parameter of P_avail,0."""
        ...

    def describe(self) -> str: ...
    def choose(self, cases: ResponseCases[T]) -> T: ...


@dataclass(frozen=True)
class InstantResponse:
    """The genset delivers any power up to its maximum at once (the paper's)."""

    step_blocks: ClassVar[tuple[StepBlock, ...]] = ()
    trajectory_columns: ClassVar[tuple[str, ...]] = ()

    def available_kw(self, delivered_kw: float, dt_s: float, power_max_kw: float) -> float:
        return power_max_kw

    def available_along(self, delivered_kw: np.ndarray, dt_s: float, power_max_kw: float) -> np.ndarray:
        return np.full(np.shape(delivered_kw), power_max_kw)

    def horizon_rows(self, pe: Any, params: dict[StepBlock, Any], dt_s: float, power_max_kw: float) -> list:
        return []

    def set_values(self, values: StepValues, delivered_kw: float, dt_s: float, power_max_kw: float) -> None:
        """Nothing to set."""

    def exact_rows(
        self, pe: list, available_0: Any, dt_s: float, power_max_kw: float
    ) -> list[tuple[Any, float, float]]:
        return []

    def describe(self) -> str:
        return "instant"

    def choose(self, cases: ResponseCases[T]) -> T:
        return cases.instant()


@dataclass(frozen=True)
class RampResponse:
    """FASTSim's ramp (``[genset.response]``; module docstring).

    Attributes
    ----------
    ramp_lag_s : the time the genset takes from 0 to its maximum power [s].
    power_init_kw : the power it can deliver from rest (or off) in one step [kW].
    """

    ramp_lag_s: float
    power_init_kw: float
    step_blocks: ClassVar[tuple[StepBlock, ...]] = (ENGINE_AVAILABLE_0,)
    trajectory_columns: ClassVar[tuple[str, ...]] = ("engine_available_kw",)

    def __post_init__(self) -> None:
        check_number("genset.response.ramp_lag_s", self.ramp_lag_s, low=0.0, open_low=True)
        check_number("genset.response.power_init_kw", self.power_init_kw, low=0.0, open_low=True)

    def ramp_kw(self, dt_s: float, power_max_kw: float) -> float:
        """How much the power may rise over one step [kW]."""
        return power_max_kw * dt_s / self.ramp_lag_s

    def available_kw(self, delivered_kw: float, dt_s: float, power_max_kw: float) -> float:
        return min(power_max_kw, max(self.power_init_kw, delivered_kw + self.ramp_kw(dt_s, power_max_kw)))

    def available_along(self, delivered_kw: np.ndarray, dt_s: float, power_max_kw: float) -> np.ndarray:
        before = np.concatenate(([0.0], np.asarray(delivered_kw, dtype=float)[:-1]))
        rise = np.maximum(self.power_init_kw, before + self.ramp_kw(dt_s, power_max_kw))
        return np.minimum(power_max_kw, rise)

    def horizon_rows(self, pe: Any, params: dict[StepBlock, Any], dt_s: float, power_max_kw: float) -> list:
        rows = [pe[0] <= params[ENGINE_AVAILABLE_0]]
        if pe.shape[0] > 1:
            rows.append(pe[1:] - pe[:-1] <= self.ramp_kw(dt_s, power_max_kw))
        return rows

    def set_values(self, values: StepValues, delivered_kw: float, dt_s: float, power_max_kw: float) -> None:
        values[ENGINE_AVAILABLE_0] = self.available_kw(delivered_kw, dt_s, power_max_kw)

    def exact_rows(
        self, pe: list, available_0: Any, dt_s: float, power_max_kw: float
    ) -> list[tuple[Any, float, float]]:
        ramp = self.ramp_kw(dt_s, power_max_kw)
        rows = [(pe[0] - available_0, -np.inf, 0.0)]
        return rows + [(pe[k] - pe[k - 1], -np.inf, ramp) for k in range(1, len(pe))]

    def describe(self) -> str:
        return f"ramp to full power in {self.ramp_lag_s:g} s, {self.power_init_kw:g} kW from rest"

    def choose(self, cases: ResponseCases[T]) -> T:
        return cases.ramped(self)

    def grid_reach(self, engine_kw: np.ndarray, dt_s: float, power_max_kw: float) -> np.ndarray:
        """For a DP over an engine-power grid from 0: the highest grid index reachable after delivering each grid
        power, P_avail rounded up to the grid (so a DP with it is never tighter than the plant)."""
        engine_kw = np.asarray(engine_kw, dtype=float)
        avail = np.array([self.available_kw(p, dt_s, power_max_kw) for p in engine_kw])
        up = np.searchsorted(engine_kw, avail - 1e-9 * max(1.0, power_max_kw), side="left")
        return np.minimum(up, engine_kw.size - 1).astype(np.int64)


def ramp_response(ramp_lag_s: float, power_max_kw: float, power_init_kw: float | None = None) -> RampResponse:
    """FASTSim's ramp, ``power_init_kw`` by default P_max x 1 s / ramp_lag_s (as FASTSim's files hold it; at most
    P_max).

    Raises
    ------
    ConfigError
        A lag or initial power that is not a positive number (naming the field).
    """
    check_number("genset.response.ramp_lag_s", ramp_lag_s, low=0.0, open_low=True)
    init = min(power_max_kw, power_max_kw * 1.0 / ramp_lag_s) if power_init_kw is None else power_init_kw
    check_number("genset.response.power_init_kw", init, low=0.0, open_low=True)
    if init > power_max_kw:
        raise ConfigError(
            f"genset.response.power_init_kw: {init!r} kW is above the genset's power_max_kw {power_max_kw!r} kW"
        )
    return RampResponse(ramp_lag_s=float(ramp_lag_s), power_init_kw=float(init))
