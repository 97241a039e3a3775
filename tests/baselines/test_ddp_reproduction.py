"""The published figure of fmiretti/ddp-shev: DP 575.8 g on its WLTP class 3 trace, SOC 0.6 -> [0.6, 0.601].

Under the source's conventions (``SHEV/shevProblemSetup.m``, ``SHEV/shev_dynaprog.m``), modelled here for the
test only: each 1 s stage uses the speed and the file's central-difference acceleration at its first sample;
the road load applies while moving; the motor takes 70 % of a braking wheel torque; the electric power is
eta(w, T) w T for both signs of the torque (the shipped powertrain uses physical losses instead); the
battery has no current limit; 801 SOC points over 0.4 .. 0.8 and 81 genset powers, as the source's grid.
The DP itself (``control.dp.soc_dp``), the battery's OCV(SOC) and the genset's fuel curve are the package's own.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.dp.soc_dp import DpSettings, dp_backward
from pareto_shev.model.files.powertrain_file import load_powertrain, shipped_path

TRACE = Path(__file__).resolve().parents[1] / "data" / "wltp3_ddp_shev.csv"
PUBLISHED_G = 575.8


def source_convention_demand_kw(pt, trace: pd.DataFrame) -> np.ndarray:
    """P_mot = eta(w, T) w T at the first sample of each stage (the source's ``motPwr``) [kW]."""
    v = trace.speed_mps.to_numpy()[:-1]
    a = trace.accel_mps2.to_numpy()[:-1]
    rl = pt.road_load
    force = (v != 0) * (rl.f0_n + rl.f1_n_per_mps * v + rl.f2_n_per_mps2 * v**2 + rl.mass_kg * a)
    wheel_torque = force * pt.wheel_radius_m
    torque = np.where(wheel_torque < 0, pt.motor_brake_share, 1.0) * wheel_torque / pt.final_drive_ratio
    speed = v / pt.wheel_radius_m * pt.final_drive_ratio
    return pt.motor.eta(speed, torque) * speed * torque / 1000.0


@pytest.fixture(scope="module")
def no_current_limit(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("ddp")
    source = shipped_path("ddp_shev")
    text = (
        source.read_text()
        .replace("current_min_a = -216.0", "current_min_a = -1000.0")
        .replace("current_max_a = 216.0", "current_max_a = 1000.0")
    )
    (folder / "ddp_source.toml").write_text(text)
    shutil.copy(source.parent / "ddp_shev_motor_efficiency.csv", folder)
    return folder / "ddp_source.toml"


def test_dp_reproduces_the_published_575_8_g(no_current_limit):
    trace = pd.read_csv(TRACE)
    sc = default_scenario().replace(powertrain=str(no_current_limit), soc_initial=0.6)
    pt = load_powertrain(str(no_current_limit))
    demand = source_convention_demand_kw(pt, trace)
    settings = DpSettings(soc_points=801, engine_points=81, soc_final=0.6005, soc_final_tolerance=0.0005)
    policy = dp_backward(sc, demand, settings)
    fuel, soc_end = policy.forward(demand, 0.6)
    assert 0.6 - 1e-3 <= soc_end <= 0.601 + 1e-3
    assert fuel == pytest.approx(PUBLISHED_G, rel=0.003), fuel
