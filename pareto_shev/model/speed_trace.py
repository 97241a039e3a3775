"""A known speed trace to drive (a cycle, or the speed a run drove) and the electric power it asks.

``drivable_trace`` makes a cycle drivable: it follows the reference as closely as the powertrain
allows, cutting the acceleration where the cycle asks more power than engine and battery have
(as the plant's power manager does), and catching up afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pareto_shev.config.scenario import Scenario
from pareto_shev.errors import ConfigError
from pareto_shev.model.cycles import Cycle
from pareto_shev.model.plant import Plant, PlantState
from pareto_shev.model.scenario_powertrain import Case, resolve_case


@dataclass(frozen=True)
class SpeedTrace:
    """Speeds to drive at t = 0..T (from a cycle or a run) with the grade at each sample."""

    name: str
    dt_s: float
    speed_mps: np.ndarray
    grade: np.ndarray
    ref: Cycle  # the cycle, for the reference columns

    @property
    def accel(self) -> np.ndarray:
        return np.diff(self.speed_mps) / self.dt_s


def electric_demands_kw(subject: Scenario | Case, trace: SpeedTrace) -> np.ndarray:
    """Electric power the trace asks at each step, without friction (the plant's exact map)."""
    plant = Plant(subject)
    return np.array(
        [plant.electric_demand_kw(a, v, g) for a, v, g in zip(trace.accel, trace.speed_mps[:-1], trace.grade[:-1])]
    )


def check_drivable(subject: Scenario | Case, trace: SpeedTrace) -> np.ndarray:
    """The demands, after checking that the powertrain can deliver every one of them at full charge.

    A demand above the maximum by less than 0.1 % (the rounding of a stored trajectory that ran at
    the limit) is clipped to the maximum; more is an error.
    """
    case = resolve_case(subject)
    demand = electric_demands_kw(case, trace)
    pt = case.powertrain
    most = pt.genset.power_max_kw + pt.battery.power_at_current_kw(pt.battery.current_max_a, pt.battery.soc_max)
    over = np.flatnonzero(demand > most * 1.001)
    if over.size:
        t = int(over[0])
        raise ConfigError(
            f"trace {trace.name}: at t = {t * trace.dt_s:g} s the speed trace asks {demand[t]:.1f} kW, more than the "
            f"powertrain's {most:.1f} kW; drive the speed of a closed-loop run instead"
        )
    return np.minimum(demand, most)


def drivable_trace(subject: Scenario | Case, cycle: Cycle) -> SpeedTrace:
    """The cycle as closely as the powertrain can follow it at full charge (see module docstring)."""
    plant = Plant(subject)
    soc = 0.5 * (plant.battery.soc_min + plant.battery.soc_max)  # far from the SOC box
    state = PlantState(0.0, float(cycle.speed_mps[0]), soc)
    speeds = [state.speed_mps]
    for t in range(cycle.steps):
        accel = (float(cycle.speed_mps[t + 1]) - state.speed_mps) / cycle.dt_s
        nxt, _ = plant.step(state, accel, 0.0, float(cycle.grade[t]))
        state = PlantState(nxt.position_m, nxt.speed_mps, soc, engine_power_kw=nxt.engine_power_kw)
        speeds.append(state.speed_mps)
    return SpeedTrace(f"{cycle.name} (drivable)", cycle.dt_s, np.array(speeds), cycle.grade.copy(), cycle)
