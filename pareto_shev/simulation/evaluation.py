"""A run as a study makes it: calibrate what the objective set needs, run the closed loop, evaluate the result.

:func:`evaluate` adds the behaviour audit (``simulation.audit``) and the DP-based energy KPI
(``simulation.energy_value``: ``fuel_equivalent_g``, ``dp_fuel_g``, ``dp_fuel_charge_sustaining_g``,
``dp_gap_pct``) to a run's summary; :func:`run` composes the calibration of the objective set
(``control.objective_sets``: the energy set's price of charge), :func:`~pareto_shev.simulation.closed_loop.simulate`
and :func:`evaluate`. The sweep's worker, ``pareto-shev run`` and the baselines all go through here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pareto_shev.config.scenario import Scenario
from pareto_shev.control.interface import Controller
from pareto_shev.control.weight_policies import WeightPolicy
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.scenario_powertrain import Case, resolve_case
from pareto_shev.simulation.audit import audit
from pareto_shev.simulation.closed_loop import RunResult, simulate
from pareto_shev.simulation.energy_value import NAN_KPI, energy_kpi, priced_case


def evaluate(subject: Scenario | Case, result: RunResult, *, energy_kpi_on: bool = True) -> RunResult:
    """The run with its audit and energy KPI in the summary (the KPI NaN, with a message saying why, when it is
    off or cannot be computed)."""
    truth = resolve_case(subject).truth  # the plant's powertrain judges the run
    summary = dict(result.summary)
    extra: dict[str, Any] = dict(audit(result.trajectory, truth))
    extra.update(NAN_KPI)
    extra["energy_kpi_message"] = "" if energy_kpi_on else "energy KPI off"
    if energy_kpi_on:
        try:
            extra.update(energy_kpi(truth, result.trajectory).as_dict())
        except (ConfigError, ValueError, ArithmeticError) as exc:  # recorded: the KPI stays NaN
            extra["energy_kpi_message"] = f"energy KPI not computed: {exc}"
    tail = {
        k: summary.pop(k)
        for k in (
            "weights",
            "scenario",
            "powertrain",
            "status",
            "message",
            "wall_time_s",
            "versions",
            "weight_policy",
            "weights_mean",
        )
        if k in summary
    }
    return RunResult(result.trajectory, {**summary, **extra, **tail})


def run(
    subject: Scenario | Case,
    *,
    cycle: Cycle | None = None,
    policy: WeightPolicy | None = None,
    controller: Controller | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[int, Any, Any, Any], None] | None = None,
    energy_kpi: bool = True,
) -> RunResult:
    """Calibrate, run the closed loop and evaluate (see module docstring; arguments as ``simulate``).

    ``energy_kpi`` False leaves the DP-based KPI NaN (it costs DP passes over the run's own speed trace).
    A ``controller`` given is taken as built for its scenario (nothing is calibrated).
    """
    case = resolve_case(subject)
    if controller is None:
        case = priced_case(case, cycle)
    result = simulate(case, cycle=cycle, policy=policy, controller=controller, progress=progress, on_step=on_step)
    return evaluate(case, result, energy_kpi_on=energy_kpi)
