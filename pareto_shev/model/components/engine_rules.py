"""Whether and how the engine may switch off: always on (the paper's, and every powertrain without a
``[genset.start_stop]`` table), or start-stop with a start fuel and minimum on and off times.

Conventions (so that other tools agree): the engine state e_k in {off, on} holds for the step k -> k+1; on, the
genset's electric power lies in [power_min_kw, power_max_kw] and burns fuel(P) dt, idle fuel included; off, no
power and no fuel; a step with e_k = on after e_{k-1} = off pays ``start_fuel_g``, counted in the run's fuel.
e_{-1} = off unless the scenario says ``engine_on_initial``; e_0 is free; the final state is free in every DP;
the minimum times are ceil(min_on_s / dt_s) and ceil(min_off_s / dt_s) steps.

Each rule declares its engine states (``states``), from which the engine-state DP (``control.dp.engine_dp``) builds
its state space. Callers that do one thing for an engine that never stops and another for one that may (the DP,
the engine planner, the ECMS baseline, the on/off enumeration) give both to :meth:`EngineRule.choose` as a
:class:`RuleCases`; the rule calls its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Protocol, TypeVar

import numpy as np

from pareto_shev.config.checks import check_number
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.step_blocks import StepBlock, StepValues

T = TypeVar("T")

ENGINE_MAX = StepBlock("engine_max", True, "kW", "the engine power's bound at each horizon step, P_max e_k")
ENGINE_TERMINAL = StepBlock(
    "engine_terminal",
    False,
    "cost",
    "the value the on/off's solve carried on e_N-1 (the MIQP's terminal value; 0 for the DP's plan)",
    parameter=False,
)


class RuleCases(Protocol, Generic[T]):
    """What a caller does with each way an engine may behave: a rule calls the one that is its own
    (:meth:`EngineRule.choose`), so no caller asks a rule what kind it is. ``may_stop`` gets the rule, whose states,
    minimum times, costs and decision the caller then reads through its Protocol."""

    def always_on(self) -> T: ...
    def may_stop(self, rule: EngineRule) -> T: ...


@dataclass(frozen=True)
class AlwaysOn:
    """The engine runs at every instant: idle fuel at zero power (the paper's genset)."""

    states: tuple[str, ...] = ("on",)
    start_fuel_g: float = 0.0
    power_min_kw: float = 0.0
    step_blocks: ClassVar[tuple[StepBlock, ...]] = ()
    """Its blocks of the controller's horizon-problem step values (none: the engine may always run)."""
    charge_price_feedback_per_soc: float = 1.0
    """The energy set's default SOC feedback of its charge price (``controller.energy.price_feedback_per_soc``): 1,
    adaptive ECMS, which keeps the paper's affine genset from a bang-bang split."""

    def engine_max(self, params: dict[StepBlock, Any], power_max_kw: float) -> object:
        """The horizon's engine power bound at each step: the genset's maximum."""
        return power_max_kw

    def open_horizon(self, values: StepValues, power_max_kw: float) -> None:
        """Set its step values before any plan (none)."""

    def planned_on(self, values: StepValues) -> np.ndarray | None:
        """The engine's state over the horizon as the solved problem has it: None (``Decision.plan_engine_on``'s "no
        plan"), it cannot stop."""
        return None

    def solved_on(self, values: StepValues, planned: bool) -> bool:
        """Whether the engine runs now, the horizon problem solved: it always does."""
        return planned

    def min_on_steps(self, dt_s: float) -> int:
        return 0

    def min_off_steps(self, dt_s: float) -> int:
        return 0

    def describe(self) -> str:
        return "always on"

    def choose(self, cases: RuleCases[T]) -> T:
        """What ``cases`` does for an engine that never stops."""
        return cases.always_on()

    def without_stops(self) -> AlwaysOn:
        """This rule, as it cannot stop anyway."""
        return self

    def check_scenario(self, scenario) -> None:
        """Refuse the scenario's engine settings that only an engine that may stop reads (they would be ignored)."""
        c = scenario.controller
        if scenario.engine_on_initial:
            raise ConfigError(
                "engine_on_initial: true, but this powertrain's engine is always on (no "
                "[genset.start_stop]): it would be ignored"
            )
        if c.engine_onoff != "auto":
            raise ConfigError(
                f"controller.engine_onoff: {c.engine_onoff!r}, but this powertrain's engine is always on "
                "(no [genset.start_stop]): it would be ignored"
            )

    def decide(
        self, was_on: bool, steps_in_state: int, want_on: bool, must_run: bool, dt_s: float
    ) -> tuple[bool, bool, bool]:
        """(on, started, forced) for the next step: always on, never a start."""
        return True, False, False


@dataclass(frozen=True)
class StartStop:
    """The engine may switch off (``[genset.start_stop]`` of a powertrain file).

    Attributes
    ----------
    start_fuel_g : fuel of one start, added at the step the engine turns on [g].
    min_on_s : shortest time the engine stays on once started [s] (0: no limit).
    min_off_s : shortest time it stays off once stopped [s] (0: no limit).
    power_min_kw : least electric power while on [kW] (0: it may idle).
    """

    start_fuel_g: float = 0.0
    min_on_s: float = 0.0
    min_off_s: float = 0.0
    power_min_kw: float = 0.0
    states: tuple[str, ...] = ("off", "on")
    step_blocks: ClassVar[tuple[StepBlock, ...]] = (ENGINE_MAX, ENGINE_TERMINAL)
    """:data:`ENGINE_MAX`, the engine power bound at each step of the horizon, P_max e_k (the engine planner's
    pattern), and :data:`ENGINE_TERMINAL`."""
    charge_price_feedback_per_soc: float = 0.0
    """The energy set's default SOC feedback of its charge price: none. The controller follows the start-stop DP's
    value of the engine's state at its horizon's end, whose optimum swings the SOC within one engine run; a price
    that falls with the SOC would stop the engine before the DP does (docs/objective-sets.md)."""

    def engine_max(self, params: dict[StepBlock, Any], power_max_kw: float) -> object:
        """The horizon's engine power bound at each step: :data:`ENGINE_MAX` (0 where the planner has it off)."""
        return params[ENGINE_MAX]

    def open_horizon(self, values: StepValues, power_max_kw: float) -> None:
        """Every step may run the engine until a planner says otherwise; no terminal value."""
        values[ENGINE_MAX] = np.full(values.horizon, power_max_kw)
        values[ENGINE_TERMINAL] = 0.0

    def planned_on(self, values: StepValues) -> np.ndarray | None:
        """The engine's state over the horizon as the solved problem has it (1 on, 0 off)."""
        return (values[ENGINE_MAX] > 0).astype(float)

    def solved_on(self, values: StepValues, planned: bool) -> bool:
        """Whether the engine runs now, the horizon problem solved: as its bound at k = 0 has it (the MIQP decides the
        sequence in the solve; a released pattern runs it)."""
        return bool(values[ENGINE_MAX][0] > 0)

    def __post_init__(self) -> None:
        check_number("genset.start_stop.start_fuel_g", self.start_fuel_g, low=0.0)
        check_number("genset.start_stop.min_on_s", self.min_on_s, low=0.0)
        check_number("genset.start_stop.min_off_s", self.min_off_s, low=0.0)
        check_number("genset.start_stop.power_min_kw", self.power_min_kw, low=0.0)

    def min_on_steps(self, dt_s: float) -> int:
        return math.ceil(self.min_on_s / dt_s - 1e-9)

    def min_off_steps(self, dt_s: float) -> int:
        return math.ceil(self.min_off_s / dt_s - 1e-9)

    def decide(
        self, was_on: bool, steps_in_state: int, want_on: bool, must_run: bool, dt_s: float
    ) -> tuple[bool, bool, bool]:
        """(on, started, forced) for the next step, from the state of the last one and how long it has held.

        ``want_on``: the controller's wish; ``must_run``: the battery alone cannot supply the step's demand. A
        running engine stops only when it is not wanted, not needed and has run its minimum time; a stopped one
        starts when wanted after its minimum off time, or at once when needed: a start the controller did not ask
        for, or that the minimum off time would have blocked, is forced (``engine_forced_starts``).
        """
        if was_on:
            stay = want_on or must_run or steps_in_state < self.min_on_steps(dt_s)
            return stay, False, False
        allowed = steps_in_state >= self.min_off_steps(dt_s)
        if must_run:
            return True, True, not (want_on and allowed)
        if want_on and allowed:
            return True, True, False
        return False, False, False

    def check_scenario(self, scenario) -> None:
        """Every engine setting of a scenario applies to an engine that may stop."""

    def choose(self, cases: RuleCases[T]) -> T:
        """What ``cases`` does for an engine that may stop (by this rule's states, times and costs)."""
        return cases.may_stop(self)

    def without_stops(self) -> AlwaysOn:
        """The same genset kept running (what letting it stop is measured against)."""
        return AlwaysOn()

    def describe(self) -> str:
        return (
            f"start-stop ({self.start_fuel_g:g} g a start, on >= {self.min_on_s:g} s, off >= {self.min_off_s:g} s,"
            f" at least {self.power_min_kw:g} kW while on)"
        )


class EngineRule(Protocol):
    """What an engine rule declares: its states for the DP, its start fuel and least power while on, its
    parameters and engine power bound of the horizon problem, its default SOC feedback of the energy set's price,
    its minimum times, its decision for the plant, and the scenario settings it accepts. A powertrain file declares
    one by its table under ``[genset]`` (``model.files.powertrain_file.ENGINE_RULES``)."""

    states: tuple[str, ...]
    start_fuel_g: float
    power_min_kw: float
    step_blocks: tuple[StepBlock, ...]
    charge_price_feedback_per_soc: float

    def engine_max(self, params: dict[StepBlock, Any], power_max_kw: float) -> object: ...
    def open_horizon(self, values: StepValues, power_max_kw: float) -> None: ...
    def planned_on(self, values: StepValues) -> np.ndarray | None: ...
    def solved_on(self, values: StepValues, planned: bool) -> bool: ...
    def min_on_steps(self, dt_s: float) -> int: ...
    def min_off_steps(self, dt_s: float) -> int: ...
    def describe(self) -> str: ...
    def check_scenario(self, scenario: Any) -> None: ...
    def decide(
        self, was_on: bool, steps_in_state: int, want_on: bool, must_run: bool, dt_s: float
    ) -> tuple[bool, bool, bool]: ...
    def choose(self, cases: RuleCases[T]) -> T: ...
    def without_stops(self) -> EngineRule: ...
