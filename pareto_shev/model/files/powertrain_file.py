"""Powertrain files: a series HEV described as data (TOML, tables inline or in CSV files beside it).

A file has one table per component, each naming its ``model`` (see ``docs/powertrain.md`` and the
shipped ``paper.toml`` and ``ddp_shev.toml`` in ``model/powertrain_data/``)::

    name = "my_shev"
    [vehicle]      speed_max_mps, adhesion_coeff, wheel_radius_m, final_drive_ratio,
                   driveline_efficiency, motor_brake_share, aux_load_w
    [road_load]    model = "physical" (mass_kg, drag_coeff_n_per_mps2, rolling_coeff)
                        | "coast_down" (mass_kg, f0_n, f1_n_per_mps, f2_n_per_mps2)
                   either with gravity_mps2, rotating_mass_kg
    [motor]        model = "constant" (efficiency)
                        | "map" (torque_max_nm, power_max_kw, speed_max_radps, and the efficiency
                          table: speed_radps, torque_nm, efficiency (rows per speed), or efficiency_file)
                        | "power_curve" (power_max_kw; power_fraction and efficiency, or efficiency_file)
    [genset]       model = "affine" (alpha_gps_per_kw, beta_gps, power_max_kw)
                        | "polynomial" (coefficients_gps lowest order first, power_scale_kw, power_max_kw)
                        | "table" (power_kw, fuel_gps, or table_file; optional speed_radps, torque_nm;
                          need not be convex: the controller's QP uses its lower convex hull)
                        | "engine_map" (engine fuel map and generator efficiency: the optimal
                          operating line is computed and stored as a table)
    [battery]      model = "constant" (open_circuit_voltage_v, resistance_ohm, capacity_ah, ...)
                        | "table" (soc and ocv_v or cell_ocv_v with cells_series; resistance_ohm,
                          or resistance_discharge_ohm and resistance_charge_ohm, as numbers or per SOC;
                          capacity_ah or cell_capacity_ah with cells_parallel; current and SOC limits)

Every error names the file, the table and the field or row, in one line. A table file is a CSV with a
header; a 2-D map's first column is the row axis and its header the column axis.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import hashlib
import math
import tomllib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pareto_shev.config.parameters import Battery
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.battery import BatteryModel, ConstantBattery, TabulatedBattery
from pareto_shev.model.components.battery_ageing import BlastAgeing
from pareto_shev.model.components.battery_life import LIFE_MODELS, BatteryLife, SeverityLife
from pareto_shev.model.components.engine_rules import AlwaysOn, EngineRule, StartStop
from pareto_shev.model.components.genset import (
    AffineGenset,
    Genset,
    PolynomialGenset,
    TabulatedGenset,
    genset_from_engine_map,
)
from pareto_shev.model.components.genset_response import GensetResponse, InstantResponse, ramp_response
from pareto_shev.model.components.motor import ConstantEfficiencyMotor, MappedMotor, Motor
from pareto_shev.model.components.power_curve_motor import PowerCurveMotor
from pareto_shev.model.components.road_load import ROAD_LOADS, RoadLoad
from pareto_shev.model.components.tables import Table1D, Table2D, check_axis, check_values
from pareto_shev.model.powertrain import Powertrain

SHIPPED_POWERTRAINS = ("paper", "ddp_shev", "ddp_shev_start_stop")
"""``paper`` is the scenario's own tables (its file is the same powertrain written as data)."""
MAX_TABLE_FILE_BYTES = 5 * 1024 * 1024
FASTSIM_PREFIX = "fastsim:"
"""``powertrain = "fastsim:NAME"``: a vehicle of the installed ``fastsim`` package (``model.files.fastsim_import``)."""


def table_path(source: Path, rel: str) -> Path | str:
    """The table file ``rel`` names, relative to the powertrain file ``source``, or why it cannot be one.

    A table file must be a regular file inside the powertrain file's folder tree (after following links):
    a powertrain file someone sends you cannot make the tool open a file of yours elsewhere.
    """
    folder = source.parent.resolve()
    try:
        path = (folder / rel).resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop, a name too long, ...
        return f"table file {rel!r} cannot be opened ({type(exc).__name__})"
    if not path.is_relative_to(folder):  # before anything is asked of the file: no probing outside
        return f"table file {rel!r} is outside the powertrain file's folder {str(folder)!r} (copy it there)"
    if not path.exists():
        return f"table file not found: {rel!r} (beside {source.name})"
    if not path.is_file():
        return f"table file {rel!r} is not a regular file"
    return path


class Section:
    """One table of a powertrain file: typed reads whose errors name the file, the table and the field."""

    def __init__(self, data: Any, name: str, source: Path) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(f"powertrain {source}: [{name}]: must be a table, got {data!r}")
        self.data = dict(data)
        self.name = name
        self.source = source
        self.read: set[str] = {"model"}

    def where(self, field: str) -> str:
        return f"powertrain {self.source}: [{self.name}] {field}"

    def has(self, field: str) -> bool:
        return field in self.data

    def number(
        self,
        field: str,
        default: float | None = None,
        *,
        low: float = -math.inf,
        high: float = math.inf,
        open_low: bool = False,
    ) -> float:
        self.read.add(field)
        if field not in self.data:
            if default is None:
                raise ConfigError(f"{self.where(field)}: missing")
            return default
        v = self.data[field]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{self.where(field)}: must be a finite number, got {v!r}")
        if v < low or (open_low and v == low) or v > high:
            raise ConfigError(f"{self.where(field)}: {v!r} is outside {'(' if open_low else '['}{low:g}, {high:g}]")
        return float(v)

    def whole(self, field: str, default: int) -> int:
        """A whole number >= 1 (a count, such as cells in series)."""
        self.read.add(field)
        v = self.data.get(field, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{self.where(field)}: must be a whole number >= 1, got {v!r}")
        return v

    def numbers(self, field: str) -> tuple[float, ...]:
        self.read.add(field)
        v = self.data.get(field)
        if not isinstance(v, list) or not v:
            raise ConfigError(f"{self.where(field)}: must be a non-empty list of numbers, got {v!r}")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ConfigError(f"{self.where(field)}: row {i + 1}: must be a finite number, got {x!r}")
        return tuple(float(x) for x in v)

    def number_or_numbers(self, field: str) -> float | tuple[float, ...]:
        return self.numbers(field) if isinstance(self.data.get(field), list) else self.number(field)

    def word(self, field: str, allowed: Mapping[str, Any]) -> str:
        self.read.add(field)
        v = self.data.get(field)
        if v not in allowed:
            raise ConfigError(f"{self.where(field)}: must be one of {', '.join(allowed)}, got {v!r}")
        return str(v)

    def table_file(self, field: str, *, raw: bool = False) -> pd.DataFrame:
        """The CSV a field names, relative to the powertrain file (``raw``: no header row, cells as text)."""
        self.read.add(field)
        rel = self.data.get(field)
        if not isinstance(rel, str) or not rel:
            raise ConfigError(f"{self.where(field)}: must be a file name, got {rel!r}")
        path = table_path(self.source, rel)
        if isinstance(path, str):
            raise ConfigError(f"{self.where(field)}: {path}")
        if path.stat().st_size > MAX_TABLE_FILE_BYTES:
            raise ConfigError(f"{self.where(field)}: {path.name} is larger than {MAX_TABLE_FILE_BYTES} bytes")
        try:
            return pd.read_csv(path, header=None, dtype=str) if raw else pd.read_csv(path)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            why = type(exc).__name__
            raise ConfigError(f"{self.where(field)}: {path.name} cannot be read as CSV ({why})") from None

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.read)
        if unknown:
            raise ConfigError(f"{self.where(unknown[0])}: unknown field (known: {', '.join(sorted(self.read))})")


def _map_2d(sec: Section, field: str, row_axis: str, col_axis: str, file_field: str) -> Table2D:
    """A 2-D map inline (row axis, column axis, rows) or from a CSV (first column the row axis, header the
    column axis)."""
    if sec.has(file_field):
        frame = sec.table_file(file_field, raw=True)
        where = sec.where(file_field)
        cols = tuple(pd.to_numeric(frame.iloc[0, 1:], errors="coerce").tolist())
        rows = tuple(pd.to_numeric(frame.iloc[1:, 0], errors="coerce").tolist())
        values = frame.iloc[1:, 1:].apply(pd.to_numeric, errors="coerce").to_numpy(float)
        check_axis(rows, f"{where}: {row_axis} (first column)", first=2)
        check_axis(cols, f"{where}: {col_axis} (header, row 1)", first=2, unit="column")
        bad = np.argwhere(~np.isfinite(values))
        if bad.size:
            i, j = bad[0]
            raise ConfigError(f"{where}: row {i + 2}, column {j + 2}: must be a finite number")
        return Table2D(rows, cols, tuple(tuple(r) for r in values.tolist()))
    rows_ax, cols_ax = sec.numbers(row_axis), sec.numbers(col_axis)
    check_axis(rows_ax, sec.where(row_axis))
    check_axis(cols_ax, sec.where(col_axis))
    sec.read.add(field)
    raw = sec.data.get(field)
    if not isinstance(raw, list) or len(raw) != len(rows_ax):
        raise ConfigError(
            f"{sec.where(field)}: needs {len(rows_ax)} rows (one per {row_axis}), got "
            f"{len(raw) if isinstance(raw, list) else raw!r}"
        )
    out = []
    for i, row in enumerate(raw):
        if not isinstance(row, list) or len(row) != len(cols_ax):
            raise ConfigError(f"{sec.where(field)}: row {i + 1}: needs {len(cols_ax)} values (one per {col_axis})")
        check_values(tuple(row), f"{sec.where(field)}: row {i + 1} column")
        out.append(tuple(float(x) for x in row))
    return Table2D(rows_ax, cols_ax, tuple(out))


def _curve(sec: Section, x_field: str, y_field: str, file_field: str) -> Table1D:
    """A 1-D table inline (two lists) or from a CSV with those two columns."""
    if sec.has(file_field):
        frame = sec.table_file(file_field)
        where = sec.where(file_field)
        for col in (x_field, y_field):
            if col not in frame.columns:
                raise ConfigError(f"{where}: missing column {col!r} (its header must name {x_field} and {y_field})")
        x = tuple(pd.to_numeric(frame[x_field], errors="coerce").tolist())
        y = tuple(pd.to_numeric(frame[y_field], errors="coerce").tolist())
        check_axis(x, f"{where}: column {x_field}")
        check_values(y, f"{where}: column {y_field}")
        return Table1D(x, y)
    x, y = sec.numbers(x_field), sec.numbers(y_field)
    check_axis(x, sec.where(x_field))
    if len(y) != len(x):
        raise ConfigError(f"{sec.where(y_field)}: needs one value per {x_field} ({len(x)}), got {len(y)}")
    return Table1D(x, y)


# --- components ------------------------------------------------------------------------------------
def road_load_of(sec: Section) -> RoadLoad:
    kind = ROAD_LOADS[sec.word("model", ROAD_LOADS)]
    fields = [f for f in kind.__dataclass_fields__ if f not in ("gravity_mps2", "rotating_mass_kg")]
    values = {f: sec.number(f, low=0.0) for f in fields}
    values["gravity_mps2"] = sec.number("gravity_mps2", 9.81, low=0.0, open_low=True)
    values["rotating_mass_kg"] = sec.number("rotating_mass_kg", 0.0, low=0.0)
    if values["mass_kg"] <= 0:
        raise ConfigError(f"{sec.where('mass_kg')}: must be > 0, got {values['mass_kg']!r}")
    return kind(**values)


def _constant_motor(sec: Section) -> Motor:
    return ConstantEfficiencyMotor(efficiency=sec.number("efficiency", low=0.0, high=1.0, open_low=True))


def _mapped_motor(sec: Section) -> Motor:
    eff = _map_2d(sec, "efficiency", "speed_radps", "torque_nm", "efficiency_file")
    for i, row in enumerate(eff.z):
        for j, e in enumerate(row):
            if not 0 < e <= 1:
                raise ConfigError(
                    f"{sec.where('efficiency')}: row {i + 1}, column {j + 1}: efficiency {e!r} is outside (0, 1]"
                )
    return MappedMotor(
        efficiency=eff,
        torque_max_nm=sec.number("torque_max_nm", low=0.0, open_low=True),
        power_max_kw=sec.number("power_max_kw", low=0.0, open_low=True),
        speed_max_radps=sec.number("speed_max_radps", low=0.0, open_low=True),
    )


def _power_curve_motor(sec: Section) -> Motor:
    eff = _curve(sec, "power_fraction", "efficiency", "efficiency_file")
    return PowerCurveMotor(efficiency=eff, power_max_kw=sec.number("power_max_kw", low=0.0, open_low=True))


MOTORS: dict[str, Callable[[Section], Motor]] = {
    "constant": _constant_motor,
    "map": _mapped_motor,
    "power_curve": _power_curve_motor,
}


def _affine_genset(sec: Section) -> Genset:
    return AffineGenset(
        alpha_gps_per_kw=sec.number("alpha_gps_per_kw", low=0.0),
        beta_gps=sec.number("beta_gps", low=0.0),
        power_max_kw=sec.number("power_max_kw", low=0.0, open_low=True),
        speed_max_radps=sec.number("speed_max_radps", math.nan),
        torque_max_nm=sec.number("torque_max_nm", math.nan),
    )


def _polynomial_genset(sec: Section) -> Genset:
    p_max = sec.number("power_max_kw", low=0.0, open_low=True)
    return PolynomialGenset(
        coefficients_gps=sec.numbers("coefficients_gps"),
        power_scale_kw=sec.number("power_scale_kw", p_max, low=0.0, open_low=True),
        power_max_kw=p_max,
    )


def _table_genset(sec: Section) -> Genset:
    fuel = _curve(sec, "power_kw", "fuel_gps", "table_file")
    speed = sec.numbers("speed_radps") if sec.has("speed_radps") else ()
    torque = sec.numbers("torque_nm") if sec.has("torque_nm") else ()
    return TabulatedGenset(fuel=fuel, speed_radps=speed, torque_nm=torque)


def _engine_map_genset(sec: Section) -> Genset:
    fuel_map = _map_2d(sec, "fuel_gps", "speed_radps", "torque_nm", "fuel_map_file")
    torque_max = _curve(sec, "torque_max_speed_radps", "torque_max_nm", "torque_max_file")
    if sec.has("generator_efficiency_file") or isinstance(sec.data.get("generator_efficiency"), list):
        gen: Table2D | float = _map_2d(
            sec, "generator_efficiency", "generator_speed_radps", "generator_torque_nm", "generator_efficiency_file"
        )
    else:
        gen = sec.number("generator_efficiency", low=0.0, high=1.0, open_low=True)
    return genset_from_engine_map(
        fuel_map, gen, torque_max, speed_idle_radps=sec.number("speed_idle_radps", fuel_map.x[0], low=0.0)
    )


GENSETS: dict[str, Callable[[Section], Genset]] = {
    "affine": _affine_genset,
    "polynomial": _polynomial_genset,
    "table": _table_genset,
    "engine_map": _engine_map_genset,
}


def _limits(sec: Section) -> dict[str, float]:
    return {
        "current_min_a": sec.number("current_min_a", high=0.0),
        "current_max_a": sec.number("current_max_a", low=0.0, open_low=True),
        "soc_min": sec.number("soc_min", low=0.0, high=1.0),
        "soc_max": sec.number("soc_max", low=0.0, high=1.0),
    }


def _constant_battery(sec: Section) -> BatteryModel:
    """Built through :func:`_build`, which names the file and the table in the parameters' own errors."""
    params = Battery(
        open_circuit_voltage_v=sec.number("open_circuit_voltage_v"),
        resistance_ohm=sec.number("resistance_ohm"),
        capacity_ah=sec.number("capacity_ah"),
        **_limits(sec),
    )
    return ConstantBattery(params=params)


def _per_soc(sec: Section, field: str, soc: tuple[float, ...], scale: float) -> Table1D:
    value = sec.number_or_numbers(field)
    if isinstance(value, tuple):
        if len(value) != len(soc):
            raise ConfigError(f"{sec.where(field)}: needs one value per soc ({len(soc)}), got {len(value)}")
        check_values(value, sec.where(field), low=0.0, open_low=True)
        return Table1D(soc, tuple(v * scale for v in value))
    if value <= 0:
        raise ConfigError(f"{sec.where(field)}: must be > 0, got {value!r}")
    return Table1D((soc[0], soc[-1]), (value * scale, value * scale))


def _table_battery(sec: Section) -> BatteryModel:
    soc = sec.numbers("soc")
    check_axis(soc, sec.where("soc"))
    check_values(soc, sec.where("soc"), low=0.0, high=1.0)
    series = sec.whole("cells_series", 1)
    parallel = sec.whole("cells_parallel", 1)
    if sec.has("cell_ocv_v"):
        ocv = _per_soc(sec, "cell_ocv_v", soc, series)
    else:
        ocv = _per_soc(sec, "ocv_v", soc, 1.0)
    cell = sec.has("cell_resistance_ohm") or sec.has("cell_resistance_discharge_ohm")
    scale = series / parallel if cell else 1.0
    prefix = "cell_" if cell else ""
    if sec.has(f"{prefix}resistance_ohm"):
        r_dis = r_chg = _per_soc(sec, f"{prefix}resistance_ohm", soc, scale)
    else:
        r_dis = _per_soc(sec, f"{prefix}resistance_discharge_ohm", soc, scale)
        r_chg = _per_soc(sec, f"{prefix}resistance_charge_ohm", soc, scale)
    if sec.has("cell_capacity_ah"):
        capacity = sec.number("cell_capacity_ah", low=0.0, open_low=True) * parallel
    else:
        capacity = sec.number("capacity_ah", low=0.0, open_low=True)
    return TabulatedBattery(
        ocv=ocv, resistance_discharge=r_dis, resistance_charge=r_chg, capacity_ah=capacity, **_limits(sec)
    )


BATTERIES: dict[str, Callable[[Section], BatteryModel]] = {"constant": _constant_battery, "table": _table_battery}


def _severity_life(sec: Section) -> BatteryLife:
    """``[battery.life]`` with ``model = "severity"``: Wang et al.'s law, each number a field (the defaults are
    Wang's LFP fit)."""
    default = SeverityLife()
    values: dict[str, Any] = {
        name: sec.number(name, getattr(default, name))
        for name in (
            "temperature_k",
            "activation_j_per_mol",
            "rate_coeff_j_per_mol",
            "ah_exponent",
            "reference_cell_ah",
            "end_of_life_loss_pct",
        )
    }
    for name in ("rate_points_per_h", "b_factor"):
        if sec.has(name):
            values[name] = sec.numbers(name)
    sec.read.add("source")
    source = sec.data.get("source", default.source)
    if not isinstance(source, str):
        raise ConfigError(f"{sec.where('source')}: must be text, got {source!r}")
    sec.finish()
    return SeverityLife(**values, source=source)


LIFE_BUILDERS: dict[str, Callable[[Section], BatteryLife]] = {"severity": _severity_life}
"""The builder of each battery life model (``model.components.battery_life.LIFE_MODELS``) from its table."""
assert set(LIFE_BUILDERS) == set(LIFE_MODELS)


AGEING_FIELDS = ("ageing_model", "trips_per_day", "ambient_temperature_c", "ageing_years")
"""``[battery.life]``'s fields of the ageing model (``model.components.battery_ageing``), apart from the severity
model's."""


def _blast_ageing(sec: Section) -> BlastAgeing:
    """The ageing fields of ``[battery.life]``: ``ageing_model = "blast:<cell>"`` and the daily duty."""
    default = BlastAgeing()
    sec.read.update(AGEING_FIELDS)
    name = sec.data.get("ageing_model", default.model_name)
    if not isinstance(name, str) or not name.startswith("blast:"):
        raise ConfigError(f"{sec.where('ageing_model')}: must be 'blast:<BLAST-Lite cell model>', got {name!r}")
    return BlastAgeing(
        cell=name.removeprefix("blast:"),
        trips_per_day=sec.whole("trips_per_day", default.trips_per_day),
        ambient_temperature_c=sec.number("ambient_temperature_c", default.ambient_temperature_c),
        years=sec.number("ageing_years", default.years, low=0.0, open_low=True),
    )


def _battery_life(battery: Section, path: Path) -> tuple[BatteryLife, BlastAgeing]:
    """The life model and the ageing model ``[battery.life]`` declares (its table taken out of the battery's own
    fields); Wang et al.'s LFP law and BLAST-Lite's Sony-Murata LFP cell when the file has none."""
    data = battery.data.pop("life", None)
    if data is None:
        return SeverityLife(), BlastAgeing()
    sec = Section(data, "battery.life", path)
    ageing = _build(Section({k: v for k, v in sec.data.items() if k in AGEING_FIELDS}, sec.name, path), _blast_ageing)
    for key in AGEING_FIELDS:
        sec.data.pop(key, None)
    sec.data.setdefault("model", "severity")
    return _build(sec, LIFE_BUILDERS[sec.word("model", LIFE_BUILDERS)]), ageing


def _genset_response(genset: Section, path: Path) -> Callable[[float], GensetResponse]:
    """The response ``[genset.response]`` declares (its table taken out of the genset's own fields), to be built
    with the genset's maximum power: instant when the file has none."""
    data = genset.data.pop("response", None) if isinstance(genset.data, dict) else None
    if data is None:
        return lambda power_max_kw: InstantResponse()
    if not isinstance(data, dict):
        raise ConfigError(f"powertrain {path}: genset.response: must be a table, got {data!r}")
    sec = Section(data, "genset.response", path)

    def build(power_max_kw: float) -> GensetResponse:
        def make(s: Section) -> GensetResponse:
            lag = s.number("ramp_lag_s", low=0.0, open_low=True)
            init = s.data.get("power_init_kw")
            if init is not None:
                init = s.number("power_init_kw", low=0.0, open_low=True)
            s.finish()
            return ramp_response(lag, power_max_kw, init)

        return _build(sec, make)

    return build


def _start_stop(sec: Section) -> StartStop:
    """``[genset.start_stop]``: an engine that may switch off (``model.components.engine_rules``)."""
    sec.read.discard("model")
    rule = StartStop(
        start_fuel_g=sec.number("start_fuel_g", 0.0, low=0.0),
        min_on_s=sec.number("min_on_s", 0.0, low=0.0),
        min_off_s=sec.number("min_off_s", 0.0, low=0.0),
        power_min_kw=sec.number("power_min_kw", 0.0, low=0.0),
    )
    sec.finish()
    return rule


def _build(sec: Section, make: Callable[[Section], Any]) -> Any:
    """``make(sec)``, its errors naming the file and the table (a component's own check names only its field)."""
    try:
        return make(sec)
    except ConfigError as exc:
        text = str(exc)
        if text.startswith("powertrain "):
            raise
        raise ConfigError(f"powertrain {sec.source}: [{sec.name}] {text.removeprefix(sec.name + '.')}") from None


# --- the file ----------------------------------------------------------------------------------------
def shipped_path(name: str) -> Path:
    ref = resources.files("pareto_shev.model") / "powertrain_data" / f"{name}.toml"
    with resources.as_file(ref) as p:
        return Path(p)


def resolve(name_or_path: str) -> Path:
    """The file a scenario's ``powertrain`` names: a shipped name, or a path."""
    if name_or_path in SHIPPED_POWERTRAINS:
        return shipped_path(name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"powertrain: {name_or_path!r} is neither a shipped powertrain "
            f"({', '.join(SHIPPED_POWERTRAINS)}) nor an existing TOML file"
        )
    return path


def load_powertrain(name_or_path: str, fields: tuple[tuple[str, Any], ...] = ()) -> Powertrain:
    """Read a powertrain file (cached by its path and the content of it and its table files), or ``fastsim:NAME``
    (a vehicle of the installed ``fastsim`` package), with ``fields`` changed (:func:`with_fields`)."""
    if name_or_path.startswith(FASTSIM_PREFIX):
        return load_fastsim_powertrain(name_or_path.removeprefix(FASTSIM_PREFIX), fields)
    path = resolve(name_or_path).resolve()
    return _load(str(path), _digest(path), tuple(fields))


SYMMETRIC_FIELDS = {"battery.current_max_a": "battery.current_min_a", "battery.current_min_a": "battery.current_max_a"}
"""Limits that are one number when a file gives them sign-symmetric: changing one changes the other."""


def with_fields(data: dict[str, Any], fields: tuple[tuple[str, Any], ...]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A parsed powertrain file with ``fields`` (dotted field, value) changed, and every field changed (those given,
    and the other side of a sign-symmetric limit: ``battery.current_max_a = 150`` on a file with -216 .. 216 A sets
    ``current_min_a = -150`` too, unless it is given). The result is validated by :func:`powertrain_from_data` as
    the file itself would be."""
    out = copy.deepcopy(data)
    given = dict(fields)
    applied: dict[str, Any] = {}
    for name, value in fields:
        other = SYMMETRIC_FIELDS.get(name)
        if other and other not in given and _is_number(value):
            mine, theirs = _get_dotted(data, name), _get_dotted(data, other)
            if _is_number(mine) and _is_number(theirs) and mine == -theirs and value * mine > 0:
                _set_dotted(out, other, -value)
                applied[other] = -value
        _set_dotted(out, name, value)
        applied[name] = value
    return out, dict(sorted(applied.items()))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _get_dotted(data: dict[str, Any], dotted: str) -> Any:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    *tables, field = dotted.split(".")
    node = data
    for part in tables:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"powertrain_fields.{dotted}: {part} is a field, not a table")
    node[field] = value


def _powertrain_with_fields(data: dict[str, Any], path: Path, fields: tuple[tuple[str, Any], ...]) -> Powertrain:
    """:func:`powertrain_from_data` of the file with ``fields`` changed; an error names the changed fields first."""
    if not fields:
        return powertrain_from_data(data, path)
    changed, applied = with_fields(data, fields)
    try:
        pt = powertrain_from_data(changed, path)
    except ConfigError as exc:
        given = ", ".join(f"{k} = {v!r}" for k, v in fields)
        raise ConfigError(f"powertrain_fields ({given}): {exc}") from None
    return dataclasses.replace(pt, fields_changed=tuple(applied.items()))


def _digest(path: Path) -> str:
    """Hash of the file and of every table file it names (``*_file`` fields, wherever they are), so that an
    edit of any of them is read again. A file that cannot be parsed or read hashes as it is: loading it then
    raises the error that names it."""
    raw = path.read_bytes()
    h = hashlib.sha256(raw)
    try:
        data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return h.hexdigest()
    for table in data.values():
        if not isinstance(table, dict):
            continue
        for key, rel in sorted(table.items()):
            if key.endswith("_file") and isinstance(rel, str) and rel:
                h.update(f"{key}={rel}".encode())
                found = table_path(path, rel)
                with contextlib.suppress(OSError):
                    if isinstance(found, Path) and found.stat().st_size <= MAX_TABLE_FILE_BYTES:
                        h.update(found.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=16)
def _load(path_text: str, digest: str, fields: tuple[tuple[str, Any], ...] = ()) -> Powertrain:
    path = Path(path_text)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"powertrain {path}: invalid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"powertrain {path}: not UTF-8 text (byte {exc.start + 1})") from None
    return _powertrain_with_fields(data, path, fields)


@functools.lru_cache(maxsize=4)
def _load_fastsim(name: str, version: str, fields: tuple[tuple[str, Any], ...] = ()) -> Powertrain:
    from pareto_shev.model.files.fastsim_import import fastsim_resource, fastsim_to_powertrain

    data, raw, source = fastsim_resource(name)
    parsed = tomllib.loads(fastsim_to_powertrain(data, source, raw).toml)
    return _powertrain_with_fields(parsed, Path(source), fields)


def load_fastsim_powertrain(name: str, fields: tuple[tuple[str, Any], ...] = ()) -> Powertrain:
    """``fastsim:NAME``: a vehicle shipped in the installed ``fastsim`` package, imported with the default options
    (``model.files.fastsim_import``; ``pareto-shev powertrain import-fastsim`` writes the same file to edit)."""
    try:
        from importlib.metadata import version

        installed = version("fastsim")
    except Exception:  # noqa: BLE001 - not installed: fastsim_resource says how to install it
        installed = ""
    return _load_fastsim(name, installed, tuple(fields))


ENGINE_RULES: dict[str, Callable[[Section], EngineRule]] = {"start_stop": _start_stop}
"""The engine rules a powertrain file may declare, each by its table under ``[genset]`` (``[genset.start_stop]``)
and the builder of its rule from that table; a genset without any such table is always on."""


def _engine_rule(genset: Section, path: Path) -> EngineRule:
    """The engine rule the ``[genset]`` table declares (its table is taken out of the genset's own fields)."""
    data = genset.data if isinstance(genset.data, dict) else {}
    declared = [name for name in ENGINE_RULES if name in data]
    if len(declared) > 1:
        tables = ", ".join(f"[genset.{name}]" for name in declared)
        raise ConfigError(f"powertrain {path}: {tables}: a genset has at most one engine rule")
    if not declared:
        return AlwaysOn()
    name = declared[0]
    return _build(Section(data.pop(name), f"genset.{name}", path), ENGINE_RULES[name])


def powertrain_from_data(data: dict[str, Any], path: Path) -> Powertrain:
    """The powertrain of a parsed powertrain file (``path`` names it in messages; table files lie beside it)."""
    known = {"name", "description", "provenance", "vehicle", "road_load", "motor", "genset", "battery"}
    for key in data:
        if key not in known:
            raise ConfigError(f"powertrain {path}: {key}: unknown table (known: {', '.join(sorted(known))})")
    for key in ("vehicle", "road_load", "motor", "genset", "battery"):
        if key not in data:
            raise ConfigError(f"powertrain {path}: [{key}]: missing")
    vehicle = Section(data["vehicle"], "vehicle", path)
    sections = {k: Section(data[k], k, path) for k in ("road_load", "motor", "genset", "battery")}
    engine = _engine_rule(sections["genset"], path)
    response = _genset_response(sections["genset"], path)
    battery_life, battery_ageing = _battery_life(sections["battery"], path)
    road_load = _build(sections["road_load"], road_load_of)
    motor = _build(sections["motor"], MOTORS[sections["motor"].word("model", MOTORS)])
    genset = _build(sections["genset"], GENSETS[sections["genset"].word("model", GENSETS)])
    battery = _build(sections["battery"], BATTERIES[sections["battery"].word("model", BATTERIES)])
    try:
        pt = Powertrain(
            name=str(data.get("name", path.stem)),
            road_load=road_load,
            wheel_radius_m=vehicle.number("wheel_radius_m"),
            final_drive_ratio=vehicle.number("final_drive_ratio", 1.0),
            driveline_efficiency=vehicle.number("driveline_efficiency", 1.0),
            motor_brake_share=vehicle.number("motor_brake_share", 1.0),
            motor=motor,
            genset=genset,
            battery=battery,
            speed_max_mps=vehicle.number("speed_max_mps", 40.0),
            adhesion_coeff=vehicle.number("adhesion_coeff", 0.9),
            engine=engine,
            aux_load_w=vehicle.number("aux_load_w", 0.0, low=0.0),
            battery_life=battery_life,
            battery_ageing=battery_ageing,
            genset_response=response(genset.power_max_kw),
        )
    except ConfigError as exc:
        if str(exc).startswith("powertrain "):
            raise
        if str(exc).startswith("genset.start_stop."):
            raise ConfigError(
                f"powertrain {path}: [genset.start_stop] {str(exc).removeprefix('genset.start_stop.')}"
            ) from None
        raise ConfigError(f"powertrain {path}: [vehicle] {exc}") from None
    for sec in (vehicle, *sections.values()):
        sec.finish()
    return pt
