"""The one registry of a run's summary: every scalar KPI a run reports, with its unit and meaning.

``closed_loop_summary`` (``simulation.objectives``) produces exactly these keys (a test holds it to
that); the results table of a sweep, the tuner and the report read their columns from here instead
of restating key lists.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SummaryField:
    """One scalar of a run's summary."""

    name: str
    unit: str
    description: str


SUMMARY_FIELDS: tuple[SummaryField, ...] = (
    SummaryField("steps", "-", "control steps simulated"),
    SummaryField("J_m", "-", "paper's J_m = tracking + effort over the run"),
    SummaryField("J_m_tracking", "-", "sum |x - x_d|_Q^2 part of J_m"),
    SummaryField("J_m_effort", "-", "sum S u^2 part of J_m"),
    SummaryField("J_f", "-", "paper's J_f = sum R (dt mdot_f)^2"),
    SummaryField("J_b", "-", "paper's J_b = sum P (SOC - SOC_r)^2"),
    SummaryField("J1", "-", "P1's first objective, J_m"),
    SummaryField("J2", "-", "P1's second objective, J_f + J_b"),
    SummaryField("fuel_g", "g", "fuel burned, the engine's starts included"),
    SummaryField("engine_starts", "-", "engine starts (an always-on engine: 0)"),
    SummaryField(
        "engine_forced_starts",
        "-",
        "starts the plant made that the controller did not ask for or its "
        "minimum off time would have blocked (the battery alone could not supply the step)",
    ),
    SummaryField("engine_on_s", "s", "time the engine ran"),
    SummaryField("engine_starts_per_km", "1/km", "engine starts per km driven"),
    SummaryField("start_fuel_g", "g", "fuel of the starts (in fuel_g)"),
    SummaryField(
        "battery_energy_used_kj",
        "kJ",
        "net chemical energy drawn: (SOC0 - SOC_T) Q_b V_oc with a constant OCV, sum V_oc(SOC) I_b dt with OCV(SOC)",
    ),
    SummaryField("fuel_corrected_g", "g", "fuel + alpha x battery_energy_used_kj (SAE J1711-style, losses ignored)"),
    SummaryField("distance_m", "m", "distance driven"),
    SummaryField("soc_initial", "-", "SOC at t = 0"),
    SummaryField("soc_final", "-", "SOC at the end"),
    SummaryField("max_abs_current_a", "A", "largest |I_b|"),
    SummaryField("rms_speed_error_mps", "m/s", "RMS of v - v_d"),
    SummaryField("max_abs_position_error_m", "m", "largest |s - s_d|"),
    SummaryField("final_position_error_m", "m", "s - s_d at the end"),
    SummaryField("steps_at_current_limit", "-", "steps with |I_b| >= 99.9 % of its limit"),
    SummaryField("fallbacks", "-", "steps that applied the shifted previous plan"),
    SummaryField("accel_cut_steps", "-", "steps whose acceleration the plant reduced for lack of power"),
    SummaryField("friction_steps", "-", "steps with friction braking"),
    SummaryField("friction_energy_kj", "kJ", "energy dissipated by friction brakes"),
    SummaryField("solve_time_median_s", "s", "median solver time per step"),
    SummaryField("solve_time_p95_s", "s", "95th percentile solver time per step"),
    SummaryField("sqp_iterations_mean", "-", "mean solves per step"),
    # the consistent energy KPI (simulation.energy_value)
    SummaryField("fuel_equivalent_g", "g", "fuel + what the DP optimum on the own trace pays for the charge drawn"),
    SummaryField("dp_fuel_g", "g", "DP-optimal fuel on the run's own speed trace at its own final SOC"),
    SummaryField("dp_fuel_charge_sustaining_g", "g", "DP-optimal fuel on the run's own speed trace, no net charge"),
    SummaryField("dp_gap_pct", "%", "fuel lost by the run's energy management: 100 (fuel - dp_fuel) / dp_fuel"),
    SummaryField("energy_kpi_message", "-", "'' when the energy KPI was computed, else why not (it is NaN)"),
    # the behaviour audit (simulation.audit)
    SummaryField("engine_energy_kj", "kJ", "engine output energy"),
    SummaryField("wheel_work_kj", "kJ", "net work at the wheels"),
    SummaryField("wheel_traction_kj", "kJ", "positive work at the wheels"),
    SummaryField("wheel_braking_kj", "kJ", "braking energy at the wheels (negative work), the audit's scale"),
    SummaryField("drivetrain_loss_kj", "kJ", "driveline and motor losses"),
    SummaryField("aux_energy_kj", "kJ", "the auxiliary electrical load's energy (powertrain aux_load_w)"),
    SummaryField("battery_loss_kj", "kJ", "battery internal loss R I^2"),
    SummaryField("battery_throughput_kj", "kJ", "sum |P_b| dt"),
    SummaryField(
        "battery_life_used_ppm",
        "ppm",
        "the pack's cycle life this run used, 1e6 F (the powertrain's [battery.life] model; |I_b| counts "
        "charge and discharge alike)",
    ),
    SummaryField(
        "battery_life_km",
        "km",
        "distance the pack lasts at this run's wear, distance / F (NaN when no charge moved)",
    ),
    SummaryField("friction_avoidable_kj", "kJ", "friction the battery could have absorbed or the cycle did not ask"),
    SummaryField("friction_forced_kj", "kJ", "friction while recovering distance the powertrain could not keep"),
    SummaryField("accel_reversals", "-", "sign changes of u - a_ref beyond 0.3 m/s^2 while the reference moves"),
    SummaryField("accel_reversals_per_km", "1/km", "accel_reversals per km driven"),
    SummaryField("accel_reversals_forced", "-", "reversals while recovering distance the powertrain could not keep"),
    SummaryField("glide_reversals_per_km", "1/km", "traction-then-coasting reversals per km (pulse and glide)"),
    SummaryField("recovery_steps", "-", "steps recovering distance after the powertrain gave all it had"),
    SummaryField(
        "audit_flags",
        "-",
        "'' when clean, else reversals and/or avoidable_friction (>= 1 % of wheel_braking_kj, >= 1 kJ)",
    ),
)
SUMMARY_NAMES = tuple(f.name for f in SUMMARY_FIELDS)

RESULT_KPIS = (
    "J_m",
    "J_m_tracking",
    "J_m_effort",
    "J_f",
    "J_b",
    "J1",
    "J2",
    "fuel_g",
    "fuel_corrected_g",
    "soc_initial",
    "soc_final",
    "max_abs_current_a",
    "rms_speed_error_mps",
    "max_abs_position_error_m",
    "final_position_error_m",
    "steps_at_current_limit",
    "fallbacks",
    "accel_cut_steps",
    "friction_steps",
    "steps",
    "distance_m",
    "fuel_equivalent_g",
    "dp_fuel_g",
    "dp_fuel_charge_sustaining_g",
    "dp_gap_pct",
    "energy_kpi_message",
    "friction_energy_kj",
    "friction_avoidable_kj",
    "accel_reversals_per_km",
    "friction_forced_kj",
    "accel_reversals_forced",
    "recovery_steps",
    "glide_reversals_per_km",
    "battery_throughput_kj",
    "battery_energy_used_kj",
    "battery_loss_kj",
    "drivetrain_loss_kj",
    "engine_energy_kj",
    "wheel_work_kj",
    "audit_flags",
    "wheel_braking_kj",
    "engine_starts",
    "engine_forced_starts",
    "engine_on_s",
    "engine_starts_per_km",
    "start_fuel_g",
    "aux_energy_kj",
    "battery_life_used_ppm",
    "battery_life_km",
)
"""The summary fields a results table carries per run, in column order."""

TEXT_KPIS = ("energy_kpi_message", "audit_flags")
"""The summary fields of a results table that are words, not numbers."""
NUMERIC_KPIS = tuple(k for k in RESULT_KPIS if k not in TEXT_KPIS)
"""The summary fields a run can be tuned on or judged by: numbers (NaN where not computed)."""

RUN_OUTCOME = ("status", "message", "wall_time_s")
"""How a run ended: "ok" or "failed", the message, and its wall time [s]."""


def unit_of(name: str) -> str:
    """The unit of a summary field ('' when ``name`` is not one)."""
    return next((f.unit for f in SUMMARY_FIELDS if f.name == name), "")


FALLBACK_WARNING_FRACTION = 0.01
"""A run whose controller fell back at more than this share of its steps is said so (the admissible rule's
default bound)."""


def run_warnings(summary: dict) -> list[str]:
    """What a person reading a run's summary must be told in one line each: a controller that fell back at more than
    1 % of its steps, an energy KPI not computed or partly undefined."""
    notes = []
    steps, fallbacks = summary.get("steps") or 0, summary.get("fallbacks") or 0
    if steps and fallbacks > FALLBACK_WARNING_FRACTION * steps:
        notes.append(
            f"the controller's horizon problem failed at {fallbacks} of {steps} steps (it applied its shifted "
            "plan there): this run does not show what the weights do"
        )
    if summary.get("energy_kpi_message"):
        notes.append(str(summary["energy_kpi_message"]))
    return notes
