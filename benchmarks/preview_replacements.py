"""What replaces the cycle's future where the preview is not exact, and what that costs alone: each group's pick of
the robustness study on whole UDDS with the exact reference over the horizon, (a) as shipped (the price of charge and
the start-stop terminal value from this cycle's DP), (b) the price of charge the powertrain's J1711 price, (c) nothing
from beyond the horizon (the J1711 price and the MIQP's half-start terminal value, the exact window kept).

Usage::

    python benchmarks/preview_replacements.py
"""

from __future__ import annotations

from dataclasses import dataclass

import pareto_shev.simulation.closed_loop as closed_loop
import pareto_shev.simulation.energy_value as energy_value
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.control.preview import ExactPreview
from pareto_shev.model.scenario_powertrain import resolve_case
from pareto_shev.simulation.evaluation import run

CASES = {
    "paper powertrain, energy set, (0.03, 0.97, 0)": {
        "controller": {"objectives": "energy"},
        "weights": [0.03, 0.97, 0.0],
    },
    "ddp_shev_start_stop, energy set, (0.1, 0.9, 0)": {
        "powertrain": "ddp_shev_start_stop",
        "soc_initial": 0.6,
        "controller": {"objectives": "energy", "soc_ref": 0.6},
        "weights": [0.1, 0.9, 0.0],
    },
}


@dataclass(frozen=True)
class ExactWindowOnly(ExactPreview):
    """The exact reference over the horizon, and nothing of the cycle beyond it."""

    def planning_cycle(self, cycle):  # noqa: ANN001, ANN201 - the Preview protocol's
        return None


def j1711(sc) -> float:
    pt = resolve_case(sc).powertrain
    return pt.j1711_price_g_per_soc(pt.battery.charge_valuation.cycle_soc(sc.controller.soc_ref))


def main() -> None:
    for name, d in CASES.items():
        sc = scenario_from_dict(d)
        shipped = run(sc).summary
        price = j1711(sc)
        energy = {**d["controller"].get("energy", {}), "energy_price_g_per_soc": price}
        priced = run(scenario_from_dict({**d, "controller": {**d["controller"], "energy": energy}})).summary
        real = (closed_loop.preview_of, energy_value.preview_of)
        closed_loop.preview_of = energy_value.preview_of = lambda settings: ExactWindowOnly()
        try:
            blind = run(sc).summary
        finally:
            closed_loop.preview_of, energy_value.preview_of = real
        print(f"{name}: J1711 price {price:.1f} g/SOC")
        for label, s in (("(a) as shipped", shipped), ("(b) J1711 price", priced), ("(c) nothing beyond", blind)):
            print(
                f"  {label}: fuel_equivalent_g {s['fuel_equivalent_g']:.1f} "
                f"({100 * (s['fuel_equivalent_g'] / shipped['fuel_equivalent_g'] - 1):+.2f} %), "
                f"rms {s['rms_speed_error_mps']:.3f} m/s, dp_gap {s['dp_gap_pct']:.2f} %, "
                f"soc_final {s['soc_final']:.3f}, engine starts {s.get('engine_starts', 0)}"
            )


if __name__ == "__main__":
    main()
