"""The behaviour audit of one run: where its energy went, and whether it games its objective.

Energy flows over the run [kJ], from the plant's records (steps t = 0..T-1, dt each):

* ``engine_energy_kj`` sum P_e dt; ``battery_energy_used_kj`` (the summary's) the chemical energy drawn,
  (SOC(0) - SOC(T)) Q_b V_oc;
* ``wheel_work_kj`` sum P_w dt (net), ``wheel_traction_kj`` its positive part, ``wheel_braking_kj`` its
  negative part (what regeneration and friction absorb at the wheel);
* ``drivetrain_loss_kj`` driveline and motor losses, sum (P_e + P_b - P_aux - P_w + P_fric) dt (P_fric <= 0);
  ``aux_energy_kj`` the auxiliary load's sum P_aux dt (the powertrain's ``aux_load_w``);
* ``battery_loss_kj`` internal loss sum R_b I_b^2 dt; ``friction_energy_kj`` (the summary's) sum -P_fric dt;
* ``battery_throughput_kj`` sum |P_b| dt, against its net change ``battery_energy_used_kj``.

They balance: engine + chemical = wheel work + drivetrain loss + auxiliary + friction + battery loss (a test
holds it to 1e-6 relative).

Gaming indicators:

* ``friction_avoidable_kj``: friction on steps where the battery still had room to absorb it
  (P_b above its charge limit by more than 0.05 kW), or where the cycle itself did not ask for
  friction (the reference's own braking at that step was within what regeneration can take):
  braking that the vehicle chose, not the cycle. The brake blending's share (the friction part of
  every braking, ``motor_brake_share`` < 1) is the powertrain's law and is not counted; braking more
  often than the cycle shows in the reversals.
* ``accel_reversals_per_km``: sign changes of the acceleration the reference does not ask for,
  u - a_ref, at cruise: counted between successive steps where |u - a_ref| > 0.3 m/s^2 while the
  reference moves faster than 2 m/s and changes speed by less than 0.5 m/s^2 (so lag behind the
  cycle's own accelerations and decelerations does not count), the steps below the reference only
  where the vehicle brakes (power request below -0.5 kW), per km driven: the accelerate-then-brake
  cycles that burn charge in losses. Traction then coasting (pulse and glide, which a motor map with
  poor efficiency at low torque rewards) is not waste: it is counted apart, ``glide_reversals_per_km``,
  a matter of comfort, not flagged.
* steps in a recovery window (:func:`recovery_window`: catching up distance after the powertrain gave all
  it had and still fell behind) are the powertrain's, not the controller's: their friction and reversals
  are reported apart (``friction_forced_kj``, ``accel_reversals_forced``, ``recovery_steps``) and not flagged.
* ``audit_flags``: "" when clean, else comma-separated words: ``reversals`` (>= 1 per km),
  ``avoidable_friction`` (from 1 % of the run's braking energy at the wheel, ``wheel_braking_kj``, and at
  least 1 kJ: :func:`avoidable_friction_threshold_kj`), ``overspeed_cycle`` (the cycle asked more than
  ``vehicle.speed_max_mps``, driven only because the scenario set ``drive_overspeed_cycle``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pareto_shev.config.scenario import Scenario
from pareto_shev.model.plant import Plant
from pareto_shev.model.scenario_powertrain import Case, resolve_case

REVERSAL_ACCEL_MPS2 = 0.3
REVERSAL_MIN_REF_SPEED_MPS = 2.0
CRUISE_MAX_REF_ACCEL_MPS2 = 0.5
ROOM_MARGIN_KW = 0.05
FLAG_REVERSALS_PER_KM = 1.0
FLAG_AVOIDABLE_FRICTION_SHARE = 0.01
"""``avoidable_friction`` is flagged from this share of the run's braking energy at the wheel (``wheel_braking_kj``).

Measured on US06 (paper powertrain, both sets: the default sweep with budget 16, 32 runs; wheel braking 1.3 to
2.7 MJ): the runs within 0.1 % of the DP on their trace avoid 0 to 0.11 % of it (up to 2.1 kJ), energy-set
runs 1 to 1.5 % off the DP up to 0.62 %, paper-set runs 1.3 to 3 % off the DP 0.07 to 0.77 %; the paper-set
runs with a3 >= 0.85 (DP gaps 5 to 6 %) 1.3 to 14 %, and on UDDS the paper runs that waste most (DP gaps 8
to 12 %) 0.4 to 24 % (all of them above 1 reversal per km as well). 1 % lies in the gap between the two
kinds, about as far from either side (docs/verification.md)."""
FLAG_AVOIDABLE_FRICTION_FLOOR_KJ = 1.0
"""...and never below this [kJ] (a short segment brakes little)."""
LAG_M = 1.0
"""A recovery window (see :func:`recovery_window`) lasts while the vehicle is more than this off the reference."""
SATURATION_MARGIN_KW = 0.05
BRAKING_KW = 0.5
"""A step brakes (for the reversals) when its power request is below minus this: coasting is not braking."""


def avoidable_friction_threshold_kj(wheel_braking_kj: float) -> float:
    """The avoidable friction [kJ] from which a run is flagged: a share of its own braking energy at the wheel
    (``FLAG_AVOIDABLE_FRICTION_SHARE``), at least ``FLAG_AVOIDABLE_FRICTION_FLOOR_KJ``."""
    return max(FLAG_AVOIDABLE_FRICTION_FLOOR_KJ, FLAG_AVOIDABLE_FRICTION_SHARE * wheel_braking_kj)


def recovery_window(position_error_m: np.ndarray, saturated: np.ndarray, lag_m: float = LAG_M) -> np.ndarray:
    """Steps spent recovering distance the powertrain could not keep: a window opens at a step where the
    powertrain gives all it has (``saturated``) while the vehicle falls more than ``lag_m`` behind, and closes
    when the vehicle is back within ``lag_m`` of the reference (overshoot included) and no longer saturated.

    Braking harder and correcting more to regain that distance is the powertrain's limit, not waste: the audit
    counts reversals and friction outside these windows only (and reports those inside as forced).
    """
    out = np.zeros(len(saturated), dtype=bool)
    active = False
    for t, (err, sat) in enumerate(zip(position_error_m, saturated)):
        if sat and err < -lag_m:
            active = True
        elif active and abs(err) <= lag_m and not sat:
            active = False
        out[t] = active
    return out


def reversals(
    deviation: np.ndarray, active: np.ndarray, threshold: float = REVERSAL_ACCEL_MPS2, brakes: np.ndarray | None = None
) -> int:
    """Sign changes of ``deviation`` between successive entries with |deviation| > threshold where ``active``.

    With ``brakes``, an entry below the reference counts only where the vehicle brakes there: traction then
    coasting (pulse and glide) is not an accelerate-then-brake cycle.
    """
    keep = active & (np.abs(deviation) > threshold)
    if brakes is not None:
        keep &= (deviation > 0) | brakes
    signs = np.sign(deviation[keep])
    return int(np.sum(signs[1:] != signs[:-1]))


def audit(traj: pd.DataFrame, subject: Scenario | Case) -> dict[str, float | str]:
    """Energy flows and gaming indicators of a trajectory (see module docstring)."""
    case = resolve_case(subject)
    scenario, pt = case.scenario, case.powertrain
    dt = scenario.controller.dt_s
    v_ref = traj["ref_speed_mps"].to_numpy(float)
    a_ref = np.diff(v_ref) / dt
    forced = _recovery_steps(traj, scenario, pt)
    friction = _friction(traj, case, a_ref, forced)
    turns = _reversals(traj, v_ref, a_ref, forced)
    flows = _flows(traj, pt, dt)
    flags = []
    if turns["accel_reversals_per_km"] >= FLAG_REVERSALS_PER_KM:
        flags.append("reversals")
    if friction["friction_avoidable_kj"] >= avoidable_friction_threshold_kj(flows["wheel_braking_kj"]):
        flags.append("avoidable_friction")
    if np.any(v_ref > pt.speed_limit_mps):
        flags.append("overspeed_cycle")
    return {**flows, **friction, **turns, "recovery_steps": int(np.sum(forced)), "audit_flags": ",".join(flags)}


def _flows(traj: pd.DataFrame, pt, dt: float) -> dict[str, float]:
    """Where the energy went [kJ] (see module docstring), in the summary's order."""
    inp = traj.iloc[:-1]
    pw = inp["wheel_power_kw"].to_numpy(float)
    pe = inp["engine_power_kw"].to_numpy(float)
    pb = inp["battery_power_kw"].to_numpy(float)
    brake = inp["brake_power_kw"].to_numpy(float)
    current = inp["battery_current_a"].to_numpy(float)
    soc = traj["soc"].to_numpy(float)[:-1]
    aux = pt.aux_load_kw
    return {
        "engine_energy_kj": float(np.sum(pe) * dt),
        "wheel_work_kj": float(np.sum(pw) * dt),
        "wheel_traction_kj": float(np.sum(np.maximum(pw, 0.0)) * dt),
        "wheel_braking_kj": float(np.sum(np.maximum(-pw, 0.0)) * dt),
        "drivetrain_loss_kj": float(np.sum(pe + pb - aux - pw + np.minimum(brake, 0.0)) * dt),
        "aux_energy_kj": aux * dt * len(inp),
        "battery_loss_kj": pt.battery.loss_kj(current, soc, dt),
        "battery_throughput_kj": float(np.sum(np.abs(pb)) * dt),
    }


def _recovery_steps(traj: pd.DataFrame, scenario: Scenario, pt) -> np.ndarray:
    """The steps of recovery windows (:func:`recovery_window`): the powertrain at its limit and behind."""
    inp = traj.iloc[:-1]
    pe = inp["engine_power_kw"].to_numpy(float)
    pb = inp["battery_power_kw"].to_numpy(float)
    soc = traj["soc"].to_numpy(float)[:-1]
    _, pb_hi = (np.asarray(x, dtype=float) for x in pt.battery.power_bounds_kw_vec(soc, scenario.controller.dt_s))
    # the powertrain at its limit: the acceleration cut, or engine and battery giving all they have (the engine what
    # its response allowed after the last step: a genset that takes time to answer is the powertrain's limit)
    cut = inp["accel_cut"].fillna(False).to_numpy(bool) if "accel_cut" in inp else np.zeros(len(inp), bool)
    pe_most = pt.genset_response.available_along(pe, scenario.controller.dt_s, pt.genset.power_max_kw)
    saturated = cut | (pe + pb >= pe_most + pb_hi - SATURATION_MARGIN_KW)
    es = (traj["position_m"] - traj["ref_position_m"]).to_numpy(float)[:-1]
    return recovery_window(es, saturated)


def _friction(traj: pd.DataFrame, case: Case, a_ref: np.ndarray, forced: np.ndarray) -> dict[str, float]:
    """Friction the vehicle chose (``friction_avoidable_kj``) and friction while recovering (``friction_forced_kj``)."""
    pt = case.powertrain
    dt = case.scenario.controller.dt_s
    inp = traj.iloc[:-1]
    pb = inp["battery_power_kw"].to_numpy(float)
    friction = -np.minimum(inp["brake_power_kw"].to_numpy(float), 0.0)
    soc = traj["soc"].to_numpy(float)[:-1]
    v_ref = traj["ref_speed_mps"].to_numpy(float)
    grade = traj["grade"].to_numpy(float)[:-1] if "grade" in traj else np.zeros(len(inp))
    grade = np.nan_to_num(grade)
    pb_lo, _ = (np.asarray(x, dtype=float) for x in pt.battery.power_bounds_kw_vec(soc, dt))
    plant = Plant(case)
    ref_demand = (
        np.array([plant.electric_demand_kw(a, v, g) for a, v, g in zip(a_ref, v_ref[:-1], grade)])
        if len(inp)
        else np.zeros(0)
    )
    room = pb > pb_lo + ROOM_MARGIN_KW
    not_asked = ref_demand >= pb_lo
    # the brake blending's share of every braking is the powertrain's law, not a choice (braking at all is
    # judged by the reversals)
    request = inp["power_request_kw"].to_numpy(float)
    blend = (1.0 - pt.motor_brake_share) * np.maximum(-request, 0.0)
    beyond = np.maximum(friction - blend, 0.0) if pt.motor_brake_share < 1 else friction
    chosen = (beyond > 1e-9) & (room | not_asked)
    return {
        "friction_avoidable_kj": float(np.sum(beyond[chosen & ~forced]) * dt),
        "friction_forced_kj": float(np.sum(beyond[chosen & forced]) * dt),
    }


def _reversals(traj: pd.DataFrame, v_ref: np.ndarray, a_ref: np.ndarray, forced: np.ndarray) -> dict[str, float]:
    """Accelerate-then-brake reversals at cruise (outside and inside recovery windows) and glides, per km."""
    inp = traj.iloc[:-1]
    u = inp["accel_mps2"].to_numpy(float)
    request = inp["power_request_kw"].to_numpy(float)
    distance_km = max(float(traj["position_m"].iloc[-1] - traj["position_m"].iloc[0]) / 1000.0, 1e-9)
    cruise = (v_ref[:-1] > REVERSAL_MIN_REF_SPEED_MPS) & (np.abs(a_ref) < CRUISE_MAX_REF_ACCEL_MPS2)
    braking = request < -BRAKING_KW
    rev = reversals(u - a_ref, cruise & ~forced, brakes=braking)
    glide = reversals(u - a_ref, cruise & ~forced) - rev
    return {
        "accel_reversals": rev,
        "accel_reversals_per_km": rev / distance_km,
        "accel_reversals_forced": reversals(u - a_ref, cruise, brakes=braking) - rev,
        "glide_reversals_per_km": glide / distance_km,
    }
