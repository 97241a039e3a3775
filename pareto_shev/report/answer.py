"""The report's answer for one front: which run to pick and why, as a table first and a few sentences.

The pick is the least ``fuel_equivalent_g`` among the admissible runs the audit passes whose RMS speed
error is within ``PICK_RMS_ABOVE_BEST_MPS`` of the best the group's admissible runs achieve: the bound
is relative to what the powertrain can do on that cycle (on UDDS the paper powertrain tracks to about
0.06 m/s, on US06 to 1.15 m/s), so every cycle has an answer, and the answer says the bound it used.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pareto_shev.config.weights import format_weights
from pareto_shev.report.sweep_figures import FrontView

PICK_RMS_ABOVE_BEST_MPS = 0.10
"""The pick tracks within this of the group's best admissible RMS speed error [m/s]."""


def weights_text(r: pd.Series) -> str:
    return format_weights(r.alpha1_nominal, r.alpha2_nominal, r.alpha3_nominal)


def flags_of(r: pd.Series) -> str:
    v = r.get("audit_flags", "")
    return "" if pd.isna(v) else str(v)


def _flags(rows: pd.DataFrame) -> pd.Series:
    return rows.get("audit_flags", pd.Series("", index=rows.index)).fillna("").astype(str)


def tracking_bound_mps(g: FrontView) -> float:
    """The pick's tracking bound: the group's best admissible RMS speed error plus ``PICK_RMS_ABOVE_BEST_MPS``."""
    rms = pd.to_numeric(g.ok.get("rms_speed_error_mps", pd.Series(dtype=float)), errors="coerce")
    return float(rms.min()) + PICK_RMS_ABOVE_BEST_MPS if rms.notna().any() else math.nan


def pick_pool(g: FrontView) -> pd.DataFrame:
    """The runs the pick is chosen from: clean, with the energy KPI, within the tracking bound."""
    has_kpi = g.ok.get("fuel_equivalent_g", pd.Series(np.nan, index=g.ok.index)).notna()
    return g.ok[(_flags(g.ok) == "") & has_kpi & (g.ok.rms_speed_error_mps <= tracking_bound_mps(g) + 1e-12)]


def pick_row(g: FrontView) -> pd.Series | None:
    """The run a user would pick (see module docstring), or None."""
    pool = pick_pool(g)
    return None if pool.empty else pool.sort_values("fuel_equivalent_g").iloc[0]


def roles(g: FrontView) -> list[tuple[str, pd.Series]]:
    """(role, run) for the pick, the knee of P1 and the front's two ends (a run may hold several roles)."""
    out: list[tuple[str, pd.Series]] = []
    p = pick_row(g)
    if p is not None:
        out.append(("pick", p))
    if g.knee is not None:
        out.append((f"knee of P1 ({g.objectives[0]}, {g.objectives[1]})", g.knee))
    if not g.front.empty:
        x, y = g.objectives
        out.append((f"tracking end (least {x})", g.front.sort_values(x).iloc[0]))
        out.append((f"economical end (least {y})", g.front.sort_values(y).iloc[0]))
    return out


DISPLAY_DIGITS = {
    "RMS speed error [m/s]": 3,
    "fuel_equivalent_g [g]": 1,
    "DP gap [%]": 2,
    "final SOC": 3,
    "battery life [km]": 0,
    "BLAST-Lite capacity left [%]": 1,
    "engine starts per km": 2,
    "engine on [% of time]": 0,
    "reversals/km": 2,
    "avoidable friction [kJ]": 1,
    "forced reversals": 0,
    "forced friction [kJ]": 1,
}
"""Decimals the report shows of each column of its answer and flagged tables: what the number resolves (a DP
gap to 0.01 %, the DP's own grid resolution; fuel to 0.1 g; a speed error to 1 mm/s), not what float printing
happens to give."""


def display_number(value: object, decimals: int) -> str:
    """A table cell: ``value`` to ``decimals`` places, with no negative zero ("-0.00" of a gap of -0.003 % is 0.00),
    empty where there is no number."""
    x = pd.to_numeric(value, errors="coerce")
    if not np.isfinite(x):
        return ""
    text = f"{x:.{decimals}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def display_table(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with its numbers as text to :data:`DISPLAY_DIGITS`, for the page."""
    out = table.copy()
    for col, decimals in DISPLAY_DIGITS.items():
        if col in out.columns:
            out[col] = [display_number(v, decimals) for v in out[col]]
    return out


def answer_table(g: FrontView) -> pd.DataFrame:
    """The answer as a table: one row per role."""
    rows = []
    for role, r in roles(g):
        rows.append(
            {
                "run": role,
                "weights (a1, a2, a3)": weights_text(r),
                "RMS speed error [m/s]": r.rms_speed_error_mps,
                "fuel_equivalent_g [g]": r.get("fuel_equivalent_g", np.nan),
                "DP gap [%]": r.get("dp_gap_pct", np.nan),
                "final SOC": r.soc_final,
                "battery life [km]": r.get("battery_life_km", np.nan),
                **_ageing_cells(r),
                "audit flags": flags_of(r) or "clean",
                **_engine_cells(g, r),
                "run_id": r.run_id,
            }
        )
    return pd.DataFrame(rows)


def _ageing_cells(r: pd.Series) -> dict[str, float]:
    """BLAST-Lite's capacity left after the ageing model's years (``ageing.csv``, ``pareto-shev life --blast``);
    no cell where the sweep has none."""
    if "blast_capacity_remaining_pct" not in r.index:
        return {}
    return {"BLAST-Lite capacity left [%]": r.get("blast_capacity_remaining_pct", np.nan)}


def start_stop_sentence(energy: dict | None) -> str:
    """What letting the engine stop is worth on this cycle: the always-on DP optimum against the start-stop one
    (``sweep.json``'s ``cycle_energy``); nothing for an engine that cannot stop."""
    if not energy:
        return ""
    own, on = energy.get("fuel_charge_sustaining_g"), energy.get("fuel_always_on_g")
    if own is None or on is None or not np.isfinite(on) or abs(on - own) <= 1e-9 * max(abs(on), 1.0):
        return ""
    if own < on:
        return (
            f" Start-stop is worth {on - own:.1f} g ({100 * (on - own) / on:.1f} %) on this cycle: the DP optimum "
            f"with the engine always on is {on:.1f} g, with start-stop {own:.1f} g."
        )
    return (
        f" Start-stop saves nothing on this cycle: the DP optimum with start-stop ({own:.1f} g) is "
        f"{own - on:.1f} g above the one with the engine always on ({on:.1f} g), which needs no start at t = 0; "
        "an engine that burns little or nothing at zero power gains nothing by stopping."
    )


DRIVABLE_LAG_MPS = 0.1
"""A cycle whose drivable version falls more than this below its speed is said to be beyond the powertrain [m/s]."""

BRIEF_LAG_FRACTION = 0.01
"""A lag at no more than this share of the cycle's samples is said to be brief."""


def drivable_sentence(energy: dict | None) -> str:
    """Whether the powertrain can drive the cycle as written (``sweep.json``'s ``cycle_energy``: the cycle as closely
    as the powertrain at its limits follows it): where it cannot, no weighting tracks it there and the answer says
    so, as a brief lag or as a cycle beyond the powertrain."""
    doc = energy or {}
    lag = float(doc.get("lag_max_mps", 0.0) or 0.0)
    if not lag > DRIVABLE_LAG_MPS:
        return ""
    steps, samples = int(doc.get("lag_steps", 0) or 0), int(doc.get("samples", 0) or 0)
    limits = "its limits (the motor's torque and power, the genset's power, the battery's current limit)"
    if samples and steps <= BRIEF_LAG_FRACTION * samples:
        return (
            f" At {steps} of the cycle's {samples} samples even {limits} leave the vehicle up to {lag:.2f} m/s below "
            "the cycle's speed: a brief lag no weighting avoids."
        )
    return (
        f" This powertrain cannot drive this cycle as written: at {limits} it falls up to {lag:.2f} m/s below the "
        f"cycle's speed, at {steps} samples; no weighting follows the cycle there, and tracking is judged against the "
        "best run."
    )


def _engine_sentence(g: FrontView, p: pd.Series) -> str:
    """How the pick uses an engine that can stop (nothing where no run of the group started one)."""
    cells = _engine_cells(g, p)
    if not cells:
        return ""
    starts = int(p.get("engine_starts", 0) or 0)
    on = cells["engine on [% of time]"]
    times = "once" if starts == 1 else f"{starts} times"
    on_s = float(pd.to_numeric(p.get("engine_on_s"), errors="coerce"))
    energy = float(pd.to_numeric(p.get("engine_energy_kj"), errors="coerce"))
    mean = f" at {energy / on_s:.1f} kW on average while on" if on_s > 0 and np.isfinite(energy) else ""
    return (
        f" Its engine starts {times} ({cells['engine starts per km']:.2f} per km) and runs "
        f"{on:.0f} % of the time{mean}."
    )


def _engine_cells(g: FrontView, r: pd.Series) -> dict[str, float]:
    """How a run used its engine, where any run of the group started it (an always-on engine: nothing to say)."""
    starts = pd.to_numeric(g.ok.get("engine_starts", pd.Series(dtype=float)), errors="coerce")
    if not (starts > 0).any():
        return {}
    on = r.get("engine_on_s", np.nan)
    duration = r.get("steps", np.nan)
    return {
        "engine starts per km": r.get("engine_starts_per_km", np.nan),
        "engine on [% of time]": 100.0 * on / duration if duration else np.nan,
    }


def answer_sentences(g: FrontView) -> str:
    """Two or three sentences: what the pick is and under which bound, whether the knee is to be trusted, and
    what tracking costs in fuel."""
    if g.knee is None or g.front.empty:
        return "No admissible run, so no front: see the failures below."
    bound, p, k, pool = tracking_bound_mps(g), pick_row(g), g.knee, pick_pool(g)
    n_pool = len(pool)
    if p is not None:
        text = (
            f"Pick {weights_text(p)}: the least equivalent fuel among the {n_pool} audit-clean runs that track "
            f"within {PICK_RMS_ABOVE_BEST_MPS:g} m/s of the best this powertrain achieves here "
            f"(RMS <= {bound:.3f} m/s)."
        )
    else:
        text = (
            f"No audit-clean run with the energy KPI tracks within {PICK_RMS_ABOVE_BEST_MPS:g} m/s of the best "
            f"(RMS <= {bound:.3f} m/s): there is no pick."
        )
    if flags_of(k) and p is not None and k.run_id != p.run_id:
        extra = k.get("fuel_equivalent_g", np.nan) - p.fuel_equivalent_g
        verdict = (
            f"uses {extra:.1f} g more equivalent fuel than the pick: do not take it"
            if extra > 0
            else f"saves {-extra:.1f} g against the pick by tracking worse (RMS {k.rms_speed_error_mps:.3f} m/s)"
        )
        text += f" The knee is flagged ({flags_of(k)}) and {verdict}."
    if p is not None:
        text += _tracking_sentence(pool, p)
        text += _engine_sentence(g, p)
        text += _life_sentence(pool, p)
        glide = float(p.get("glide_reversals_per_km", 0.0) or 0.0)
        if glide >= 1.0:
            text += (
                f" The pick pulses and glides at cruise ({glide:.1f} times per km, traction then coasting): not "
                f"waste on this powertrain, but judge its comfort."
            )
    return text


def _life_sentence(pool: pd.DataFrame, p: pd.Series) -> str:
    """The pick's battery wear, and the range of the pool's, by the powertrain's cycle-life law (nothing where the
    results have no life columns)."""
    ppm = float(pd.to_numeric(p.get("battery_life_used_ppm"), errors="coerce"))
    km = float(pd.to_numeric(p.get("battery_life_km"), errors="coerce"))
    if not np.isfinite(ppm):
        return ""
    lives = pd.to_numeric(pool.get("battery_life_km", pd.Series(dtype=float)), errors="coerce").dropna()
    spread = ""
    if len(lives) > 1 and lives.max() > lives.min():
        spread = f"; the runs it was chosen among last {lives.min():,.0f} to {lives.max():,.0f} km"
    peak = float(pd.to_numeric(p.get("max_abs_current_a"), errors="coerce"))
    return (
        f" Its battery uses {ppm:.1f} ppm of the pack's cycle life here (peak current {peak:.0f} A): the pack would "
        f"last {km:,.0f} km of this cycle{spread} (cycle ageing only, by the powertrain's [battery.life] law)."
    ) + _ageing_sentence(pool, p)


def _ageing_sentence(pool: pd.DataFrame, p: pd.Series) -> str:
    """BLAST-Lite's capacity left after years of the pick's duty, calendar and cycling apart, and the pool's range
    (``ageing.csv``; nothing without it)."""
    left = float(pd.to_numeric(p.get("blast_capacity_remaining_pct"), errors="coerce"))
    if not np.isfinite(left):
        return ""
    others = pd.to_numeric(pool.get("blast_capacity_remaining_pct", pd.Series(dtype=float)), errors="coerce").dropna()
    spread = f" (the runs it was chosen among: {others.min():.1f} to {others.max():.1f} %)" if len(others) > 1 else ""
    outside = p.get("blast_outside_data")
    caveat = ""
    if isinstance(outside, str) and outside:
        caveat = f" The duty lies outside the cell model's data ({outside}): its cycling figure is an extrapolation."
    return (
        f" BLAST-Lite ({p.get('ageing_model')}, {int(p.get('trips_per_day'))} trips a day at "
        f"{float(p.get('ambient_temperature_c')):g} C) leaves {left:.1f} % of the capacity after "
        f"{float(p.get('ageing_years')):g} years{spread}: {float(p.get('blast_calendar_loss_pct')):.1f} % lost to "
        f"the calendar, {float(p.get('blast_cycling_loss_pct')):.2f} % to cycling.{caveat}"
    )


def _tracking_sentence(pool: pd.DataFrame, p: pd.Series) -> str:
    """What the best-tracking clean run costs against the pick, split into its trace (the DP optimum on each
    run's own trace, charge-sustaining) and its energy management (the rest), so that a loss of energy
    management is never read as the price of tracking."""
    t = pool.sort_values(["rms_speed_error_mps", "fuel_equivalent_g"]).iloc[0]
    if t.run_id == p.run_id:
        return " The pick is also the best-tracking of those runs: tracking closer costs nothing here."
    extra = t.fuel_equivalent_g - p.fuel_equivalent_g
    trace = t.get("dp_fuel_charge_sustaining_g", np.nan) - p.get("dp_fuel_charge_sustaining_g", np.nan)
    text = (
        f" The best-tracking of those runs, {weights_text(t)} at RMS {t.rms_speed_error_mps:.3f} m/s, uses "
        f"{extra:.1f} g ({100 * extra / p.fuel_equivalent_g:.2f} %) more"
    )
    if np.isfinite(trace):
        text += ": " + _split_words(trace, extra - trace)
    return text + "."


def _split_words(driving_g: float, management_g: float) -> str:
    """The split of an extra fuel into driving style and energy management in words, never as a negative cost:
    a part that is negative says which run does better at it, one that rounds to 0.0 g says they are equal."""
    if driving_g >= 0:
        drive = f"{driving_g:.1f} g for its closer driving (the DP optimum on each trace)"
    else:
        drive = (
            f"its closer driving is itself the more economical by {-driving_g:.1f} g (the DP optimum on its "
            "trace is lower)"
        )
    if abs(management_g) < 0.05:
        manage = "its energy management is as good as the pick's (within 0.05 g)"
    elif management_g >= 0:
        manage = f"{management_g:.1f} g more energy-management loss"
    else:
        manage = f"its energy management is {-management_g:.1f} g better than the pick's"
    return f"{drive}, and {manage}"


def flagged_table(g: FrontView) -> pd.DataFrame:
    """The admissible runs the audit flags, worst reversals first, with what the audit counted apart as forced."""
    flagged = g.ok[_flags(g.ok) != ""]
    if flagged.empty:
        return pd.DataFrame()
    cols = {
        "accel_reversals_per_km": "reversals/km",
        "friction_avoidable_kj": "avoidable friction [kJ]",
        "accel_reversals_forced": "forced reversals",
        "friction_forced_kj": "forced friction [kJ]",
        "rms_speed_error_mps": "RMS speed error [m/s]",
        "fuel_equivalent_g": "fuel_equivalent_g [g]",
    }
    out = pd.DataFrame(
        {
            "weights (a1, a2, a3)": [weights_text(r) for _, r in flagged.iterrows()],
            "audit flags": _flags(flagged).to_numpy(),
        }
    )
    for c, name in cols.items():
        out[name] = pd.to_numeric(flagged.get(c, pd.Series(np.nan, index=flagged.index)), errors="coerce").to_numpy()
    out["run_id"] = flagged.run_id.to_numpy()
    return out.sort_values("reversals/km", ascending=False)
