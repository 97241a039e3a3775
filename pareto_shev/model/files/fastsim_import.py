"""A FASTSim vehicle file (YAML, FASTSim 3) as a series-hybrid powertrain file (``model.files.powertrain_file``).

A FASTSim hybrid has an engine ("fuel converter", ``fc``), a motor (``em``) and a battery (``res``); here the
engine drives a generator only and the motor alone drives the wheels (a series hybrid). What is read, and
FASTSim's conventions that it keeps (each written beside its number in the file made):

* road load: m g f with g = 9.8 (FASTSim's), drag 1/2 rho C_d A v^2 with rho of FASTSim's air model at its
  shipped cycles' elevation and temperature (1.17285 kg/m^3; FASTSim's history column reports 1.2), both at
  the step's mean speed (the midpoint stage rule), and the wheels' inertial mass ``num_wheels J / r^2`` in
  m u only (``rotating_mass_kg``);
* the transmission efficiency (the driveline), the auxiliary load ``pwr_aux_base_watts`` (``aux_load_w``);
* motor: its rated power and efficiency against the fraction of it (``power_curve``); FASTSim evaluates
  generating power at the efficiency of zero power when the curve starts at 0 (``generating = "fastsim"``, the
  default, writes that rule as the curve's negative side) or, ``"mirrored"``, at |P|;
* genset: the engine's efficiency against the fraction of its rated power times a generator efficiency (an
  option), as a fuel table over electric power, fuel by FASTSim's gasoline heating value (33.7 kWh per gallon,
  0.75 kg/L: 42.73 MJ/kg); ``[genset.start_stop]`` with FASTSim's minimum engine-on time and a start fuel (an
  option: FASTSim has none);
* battery: FASTSim has no OCV or resistance: a constant OCV (the pack voltage, an option) and the resistance
  that gives FASTSim's efficiency at a stated C-rate (an option; a C-rate x temperature table is read at 25 C);
  a power limit of 1 MW or more (FASTSim's placeholder) is replaced by the motor's rated electric power.

What FASTSim models and this file cannot carry (thermal models, its rule-based controller, the parallel
hybrid's mechanical path from engine to wheels, power ramps) is listed in the file and in one warning line.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pareto_shev.config.checks import brief, check_number
from pareto_shev.errors import ConfigError
from pareto_shev.model.components.road_load import MASS_MAX_KG

FASTSIM_GRAVITY_MPS2 = 9.8
FASTSIM_AIR_DENSITY_KG_PER_M3 = 1.17285
"""FASTSim 3.1's air model at its shipped cycles' elevation and temperature (what its drag energy uses)."""
FASTSIM_LHV_MJ_PER_KG = 33.7 * 3.6 / 3.785 / 0.75
"""FASTSim's gasoline: 33.7 kWh per gallon at 0.75 kg/L (42.73 MJ/kg)."""
PLACEHOLDER_POWER_W = 1.0e6
"""A battery power limit this large is FASTSim's "no limit"."""
NOT_CARRIED = {
    "thrml": "thermal models (engine, battery)",
    "cabin": "the cabin model",
    "hvac": "the HVAC model",
    "pt_cntrl": "FASTSim's rule-based powertrain controller (the MPC replaces it)",
    "transmission_path": "the parallel hybrid's mechanical path from engine to wheels (a series hybrid has none)",
    "ramp": "power ramp lags of parts other than the engine (pwr_ramp_lag_seconds)",
    "fs": "the fuel tank (fs)",
    "eff_interp_at_max_input": "the motor's efficiency at maximum input (FASTSim's power-limit bookkeeping)",
}


MIN_ON_MAX_S = 3600.0
"""The longest minimum engine-on time read [s] (longer than every standard cycle; a run refuses one longer than its
own cycle)."""
GENERATOR_EFFICIENCY_MIN = 0.1
"""The least generator efficiency the importer takes [-] (real ones are 0.85 to 0.97)."""


@dataclass(frozen=True, kw_only=True)
class FastsimImportOptions:
    """What the importer must choose because FASTSim does not say it (each is written in the file).

    Attributes
    ----------
    generator_efficiency : the generator (with its inverter) on the engine's shaft [-].
    pack_voltage_v : the constant OCV of the pack [V] (the losses do not depend on it; the currents do).
    c_rate : the C-rate [1/h] at which the pack's resistance gives FASTSim's efficiency.
    start_fuel_g : fuel of one engine start [g] (FASTSim has none).
    air_density_kg_per_m3 : air density of the drag [kg/m^3].
    fuel_lhv_mj_per_kg : heating value of the fuel [MJ/kg].
    generating : "fastsim" (generating at the efficiency of zero power, FASTSim's rule) or "mirrored".
    speed_max_mps : the vehicle's top speed [m/s] (FASTSim gives none).
    """

    generator_efficiency: float = 0.95
    pack_voltage_v: float = 250.0
    c_rate: float = 5.0
    start_fuel_g: float = 1.3
    air_density_kg_per_m3: float = FASTSIM_AIR_DENSITY_KG_PER_M3
    fuel_lhv_mj_per_kg: float = FASTSIM_LHV_MJ_PER_KG
    generating: str = "fastsim"
    speed_max_mps: float = 45.0
    idle_fuel_w: float | None = None
    """Fuel power of the engine on at zero output [W] (None: FASTSim's ``fc.pwr_idle_fuel_watts``)."""

    def __post_init__(self) -> None:
        check_number("generator_efficiency", self.generator_efficiency, low=GENERATOR_EFFICIENCY_MIN, high=1.0)
        for name in ("pack_voltage_v", "c_rate", "air_density_kg_per_m3", "fuel_lhv_mj_per_kg", "speed_max_mps"):
            check_number(name, getattr(self, name), low=0.0, open_low=True)
        check_number("start_fuel_g", self.start_fuel_g, low=0.0)
        if self.idle_fuel_w is not None:
            check_number("idle_fuel_w", self.idle_fuel_w, low=0.0)
        if self.generating not in ("fastsim", "mirrored"):
            raise ConfigError(f"generating: must be 'fastsim' or 'mirrored', got {self.generating!r}")


@dataclass(frozen=True)
class ImportedVehicle:
    """The powertrain file's text and what the importer could not carry (one warning line)."""

    toml: str
    not_carried: tuple[str, ...]

    @property
    def warning(self) -> str:
        return "FASTSim fields not carried: " + "; ".join(self.not_carried) if self.not_carried else ""


class _Doc:
    """Typed reads of a FASTSim document whose errors name the source and the field path."""

    def __init__(self, data: Any, source: str, prefix: str = "") -> None:
        self.data, self.source, self.prefix = data, source, prefix

    def fail(self, path: str, why: str) -> ConfigError:
        return ConfigError(f"fastsim {self.source}: {self.prefix}{path}: {why}")

    def sub(self, parts: Mapping[str, Any], key: str) -> _Doc:
        """The component ``key`` of the powertrain, its errors naming ``pt_type.KIND.key.``."""
        return _Doc(parts[key], self.source, f"{parts['__path__']}.{key}.")

    def get(self, path: str, node: Any = None) -> Any:
        node = self.data if node is None else node
        for part in path.split("."):
            if not isinstance(node, Mapping) or part not in node:
                raise self.fail(path, "missing")
            node = node[part]
        return node

    def number(self, path: str, *, low: float = -math.inf, high: float = math.inf, open_low: bool = False) -> float:
        """The number at ``path`` (``config.checks.check_number``'s checks, the message naming the source)."""
        value = self.get(path)  # its own error names the source once
        try:
            return check_number(f"{self.prefix}{path}", value, low=low, high=high, open_low=open_low)
        except ConfigError as exc:
            raise ConfigError(f"fastsim {self.source}: {exc}") from None

    def curve(self, path: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """A FASTSim 1-D interpolator (``data.grid`` [[x...]], ``data.values``): x increasing, values in (0, 1]."""
        grid, values = self.get(f"{path}.data.grid"), self.get(f"{path}.data.values")
        if not (isinstance(grid, list) and len(grid) == 1 and isinstance(grid[0], list)):
            raise self.fail(f"{path}.data.grid", f"must be one list of fractions, got {brief(grid)}")
        x = grid[0]
        if not isinstance(values, list) or len(values) != len(x) or len(x) < 2:
            raise self.fail(f"{path}.data.values", f"needs one value per grid point ({len(x)}), got {brief(values)}")
        for i, v in enumerate(x):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise self.fail(f"{path}.data.grid", f"row {i + 1}: must be a finite number, got {brief(v)}")
            if i and not v > x[i - 1]:
                raise self.fail(
                    f"{path}.data.grid", f"row {i + 1}: must increase strictly ({brief(v)} after {brief(x[i - 1])})"
                )
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v <= 1):
                raise self.fail(f"{path}.data.values", f"row {i + 1}: efficiency {brief(v)} is outside (0, 1]")
        return tuple(float(v) for v in x), tuple(float(v) for v in values)


def read_fastsim_yaml(path: Path) -> tuple[dict[str, Any], bytes]:
    """The document of a FASTSim vehicle file and its bytes (for the digest), or a one-line ConfigError."""
    import yaml

    try:
        size = path.stat().st_size
        if size > YAML_MAX_BYTES:
            raise ConfigError(
                f"fastsim {path}: {size} bytes is above the limit of {YAML_MAX_BYTES} for a vehicle file "
                "(FASTSim's own are about 20 kB)"
            )
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"fastsim {path}: cannot be read ({exc.strerror or type(exc).__name__})") from None
    try:
        data = bounded_yaml(raw.decode("utf-8"), str(path))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"fastsim {path}: not UTF-8 text (byte {exc.start + 1})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(f"fastsim {path}: not YAML{where}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"fastsim {path}: not a FASTSim vehicle (a YAML mapping with pt_type and chassis)")
    return dict(data), raw


YAML_MAX_BYTES = 5_000_000
"""The largest FASTSim vehicle file read [bytes]."""
YAML_MAX_DEPTH = 64
"""The deepest nesting of mappings and lists read (FASTSim's files nest about 8 deep)."""
YAML_MAX_NODES = 1_000_000
"""The most values a file may hold with its aliases expanded (an alias names a value again: a few lines of aliases
can name 10^9 of them)."""


def bounded_yaml(text: str, source: str) -> Any:
    """``yaml.safe_load`` of ``text`` after checking, without building anything, that its nesting is at most
    :data:`YAML_MAX_DEPTH` deep and that it holds at most :data:`YAML_MAX_NODES` values with its aliases expanded.

    Raises
    ------
    ConfigError
        Naming ``source`` and the limit.
    """
    import yaml

    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):  # the parser is iterative: no recursion
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > YAML_MAX_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark is not None else "?"
                raise ConfigError(f"fastsim {source}: nested deeper than {YAML_MAX_DEPTH} levels (line {line})")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    if node is not None and _expanded_size(node) > YAML_MAX_NODES:
        raise ConfigError(f"fastsim {source}: its aliases expand to more than {YAML_MAX_NODES} values (an alias bomb?)")
    return yaml.safe_load(text)


def _expanded_size(root: Any) -> int:
    """The number of values of a composed YAML graph with every alias expanded (each shared node counted once per
    use), computed over the graph's distinct nodes without recursion, stopping early past the limit."""
    import yaml

    sizes: dict[int, int] = {}
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = 1
            continue
        kids = [k for pair in node.value for k in pair] if isinstance(node, yaml.MappingNode) else list(node.value)
        if children_done:
            sizes[id(node)] = min(1 + sum(sizes[id(k)] for k in kids), YAML_MAX_NODES + 1)
        else:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in sizes)
    return sizes[id(root)]


def toml_string(text: str, field: str) -> str:
    """``text`` as a TOML basic string (quotes, backslashes and control characters escaped), so that reading it back
    gives ``text``.

    Raises
    ------
    ConfigError
        For a lone surrogate (not text), naming ``field``.
    """
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise ConfigError(f"{field}: not text (a lone surrogate U+{code:04X})")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _comment(text: str, field: str) -> str:
    """``text`` for a comment line: one line, its control characters escaped as in :func:`toml_string`."""
    return toml_string(text, field)[1:-1]


NAME_MAX_CHARS = 1000
"""The longest vehicle name or version text copied from a FASTSim file."""


def _text_field(doc: _Doc, key: str, default: str) -> str:
    """A FASTSim text field (``name``, ``min_fastsim_version``): a string (a version may be a number), at most
    :data:`NAME_MAX_CHARS` long."""
    value = doc.data.get(key, default)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and key == "min_fastsim_version":
        value = str(value)
    if not isinstance(value, str):
        raise doc.fail(key, f"must be text, got {brief(value)}")
    if len(value) > NAME_MAX_CHARS:
        raise doc.fail(key, f"{len(value)} characters is above the limit of {NAME_MAX_CHARS}")
    return value


def hybrid_components(doc: _Doc) -> dict[str, Any]:
    """The powertrain of a vehicle with an engine, a motor and a battery, or why it cannot be a series hybrid."""
    pt_type = doc.get("pt_type")
    if not isinstance(pt_type, Mapping) or len(pt_type) != 1:
        raise doc.fail("pt_type", f"must name one powertrain type, got {brief(pt_type)}")
    kind, parts = next(iter(pt_type.items()))
    parts = parts if isinstance(parts, Mapping) else {}
    lacks = [
        what
        for key, what in (
            ("fc", "no engine (fuel converter, fc)"),
            ("em", "no motor (em)"),
            ("res", "no battery (res)"),
        )
        if key not in parts
    ]
    if lacks:
        raise doc.fail(
            "pt_type",
            f"{kind} vehicle has {' and '.join(lacks)}: a series hybrid needs an engine, a motor and a battery",
        )
    return {**parts, "__path__": f"pt_type.{kind}"}


def _num(x: float) -> str:
    return repr(float(x))


def _list(xs: Any) -> str:
    return "[" + ", ".join(_num(x) for x in xs) + "]"


def _road_load_lines(doc: _Doc, opts: FastsimImportOptions) -> list[str]:
    c = "chassis"
    mass = doc.number("mass_kilograms", low=0.0, high=MASS_MAX_KG, open_low=True)
    cd, area = doc.number(f"{c}.drag_coef", low=0.0), doc.number(f"{c}.frontal_area_square_meters", low=0.0)
    rr = doc.number(f"{c}.wheel_rr_coef", low=0.0)
    inertia = doc.number(f"{c}.wheel_inertia_kilogram_square_meters", low=0.0)
    wheels = doc.number(f"{c}.num_wheels", low=1.0)
    if wheels != int(wheels):
        raise doc.fail(f"{c}.num_wheels", f"must be a whole number of wheels, got {wheels:g}")
    radius = doc.number(f"{c}.wheel_radius_meters", low=0.0, open_low=True)
    rho = opts.air_density_kg_per_m3
    return [
        "[road_load]",
        'model = "physical"',
        f"mass_kg = {_num(mass)}   # mass_kilograms (FASTSim's vehicle mass, cargo included)",
        f"drag_coeff_n_per_mps2 = {_num(0.5 * rho * cd * area)}   # 1/2 rho C_d A: rho {rho:g} kg/m^3 (FASTSim's air "
        f"model), chassis.drag_coef {cd:g}, chassis.frontal_area_square_meters {area:g}",
        f"rolling_coeff = {_num(rr)}   # chassis.wheel_rr_coef",
        f"gravity_mps2 = {FASTSIM_GRAVITY_MPS2}   # FASTSim's g",
        f"rotating_mass_kg = {_num(wheels * inertia / radius**2)}   # chassis.num_wheels {wheels:g} x "
        f"wheel_inertia_kilogram_square_meters {inertia:g} / wheel_radius_meters^2 (in m u only)",
        "",
    ]


def _vehicle_lines(doc: _Doc, parts: Mapping[str, Any], opts: FastsimImportOptions) -> list[str]:
    c = "chassis"
    trans = doc.sub(parts, "transmission") if "transmission" in parts else None
    if trans is None:
        raise doc.fail(f"{parts['__path__']}.transmission", "missing")
    eff = trans.get("eff_interp")
    if isinstance(eff, Mapping):
        eff = eff.get("Constant", eff)
    if isinstance(eff, bool) or not isinstance(eff, (int, float)) or not 0 < eff <= 1:
        raise trans.fail("eff_interp", f"must be one efficiency in (0, 1], got {brief(eff)}")
    fric = doc.number(f"{c}.wheel_fric_coef", low=0.0, open_low=True)
    share = doc.number(f"{c}.drive_axle_weight_frac", low=0.0, high=1.0, open_low=True)
    aux = doc.number("pwr_aux_base_watts", low=0.0)
    return [
        "[vehicle]",
        f"wheel_radius_m = {_num(doc.number(f'{c}.wheel_radius_meters', low=0.0, open_low=True))}   # "
        "chassis.wheel_radius_meters",
        "final_drive_ratio = 1.0   # FASTSim's motor curve is over power, not speed: the ratio does not matter",
        f"driveline_efficiency = {_num(eff)}   # transmission.eff_interp",
        "motor_brake_share = 1.0   # FASTSim's motor takes all braking up to its power limit, friction the rest",
        f"speed_max_mps = {_num(opts.speed_max_mps)}   # not in FASTSim (importer option)",
        f"adhesion_coeff = {_num(fric * share)}   # chassis.wheel_fric_coef {fric:g} x drive_axle_weight_frac "
        f"{share:g} (the driven axle's share of the weight)",
        f"aux_load_w = {_num(aux)}   # pwr_aux_base_watts, drawn from the genset or the battery at every step",
        "",
    ]


def _motor_lines(doc: _Doc, parts: Mapping[str, Any], opts: FastsimImportOptions) -> tuple[list[str], float]:
    em = doc.sub(parts, "em")
    p_rated = em.number("pwr_out_max_watts", low=0.0, open_low=True)
    x, eff = em.curve("eff_interp_achieved")
    if x[0] < 0 or x[-1] > 1.0 + 1e-12:
        raise em.fail(
            "eff_interp_achieved.data.grid", f"fractions must lie in [0, 1], got {brief(x[0])} .. {brief(x[-1])}"
        )
    if opts.generating == "fastsim" and x[0] == 0:
        x, eff = (-1.0, *x), (eff[0], *eff)
        rule = (
            "generating at the efficiency of zero power (FASTSim 3.1 clamps a negative fraction to 0); "
            "importer option generating = 'mirrored' evaluates it at |P| instead"
        )
    else:
        rule = "mirrored: generating at -x has the efficiency of motoring at x"
    lines = [
        "[motor]",
        'model = "power_curve"',
        f"power_max_kw = {_num(p_rated / 1000.0)}   # em.pwr_out_max_watts",
        f"# em.eff_interp_achieved against em output / pwr_out_max_watts; {rule}",
        f"power_fraction = {_list(x)}",
        f"efficiency = {_list(eff)}",
        "",
    ]
    return lines, p_rated / eff[-1]  # the rated electric power: what the battery must be able to give


def _genset_lines(doc: _Doc, parts: Mapping[str, Any], opts: FastsimImportOptions) -> tuple[list[str], list[str]]:
    fc = doc.sub(parts, "fc")
    p_rated = fc.number("pwr_out_max_watts", low=0.0, open_low=True)
    x, eff = fc.curve("eff_interp_from_pwr_out")
    if x[0] != 0 or x[-1] > 1.0 + 1e-12:
        raise fc.fail(
            "eff_interp_from_pwr_out.data.grid", f"fractions must run from 0 to at most 1, got {x[0]!r} .. {x[-1]!r}"
        )
    idle_w = fc.number("pwr_idle_fuel_watts", low=0.0) if opts.idle_fuel_w is None else opts.idle_fuel_w
    idle_from = "fc.pwr_idle_fuel_watts" if opts.idle_fuel_w is None else "importer option idle_fuel_w"
    lhv = opts.fuel_lhv_mj_per_kg * 1000.0  # J/g
    shaft = np.asarray(x) * p_rated
    fuel = np.maximum(shaft / np.asarray(eff), idle_w) / lhv
    electric = shaft * opts.generator_efficiency / 1000.0
    min_on = _min_on_s(doc, parts)
    lines = [
        "[genset]",
        'model = "table"',
        f"# fc.eff_interp_from_pwr_out against fc output / fc.pwr_out_max_watts {p_rated:g} W; electric power = "
        f"generator efficiency {opts.generator_efficiency:g} (importer option) x engine power; fuel = max(engine "
        f"power / efficiency, {idle_from} {idle_w:g} W) / {opts.fuel_lhv_mj_per_kg:.5g} MJ/kg.",
        _convexity_comment(electric, fuel),
        f"power_kw = {_list(electric)}",
        f"fuel_gps = {_list(fuel)}",
        "",
        "[genset.start_stop]",
        f"start_fuel_g = {_num(opts.start_fuel_g)}   # not in FASTSim (importer option)",
        f"min_on_s = {_num(min_on)}   # pt_cntrl.*.fc_min_time_on_seconds",
        "min_off_s = 0.0",
        "power_min_kw = 0.0",
        "",
        *_response_lines(fc, opts.generator_efficiency),
    ]
    notes = []
    if idle_w == 0:
        notes.append(
            "the engine on at zero power burns nothing (fc.pwr_idle_fuel_watts is 0): stopping it saves "
            "nothing but its start fuel; give an idle fuel (idle_fuel_w, --idle-fuel-w) for one that does"
        )
        lines.insert(6, f"# Note: {notes[-1]}.")
    return lines, notes


def _response_lines(fc: _Doc, generator_efficiency: float) -> list[str]:
    """``[genset.response]`` from the fuel converter's ramp (``pwr_ramp_lag_seconds``, ``pwr_out_max_init_watts``),
    none where the file has no ramp lag."""
    if fc.data.get("pwr_ramp_lag_seconds") is None:
        return []
    lag = fc.number("pwr_ramp_lag_seconds", low=0.0, open_low=True)
    lines = ["[genset.response]", f"ramp_lag_s = {_num(lag)}   # fc.pwr_ramp_lag_seconds"]
    if fc.data.get("pwr_out_max_init_watts") is not None:
        init_w = fc.number("pwr_out_max_init_watts", low=0.0, open_low=True)
        lines.append(
            f"power_init_kw = {_num(init_w * generator_efficiency / 1000.0)}   # fc.pwr_out_max_init_watts {init_w:g} W"
            f" x generator efficiency {generator_efficiency:g}"
        )
    return [*lines, ""]


def _convexity_comment(power_kw: np.ndarray, fuel_gps: np.ndarray) -> str:
    from pareto_shev.model.components.genset import TabulatedGenset
    from pareto_shev.model.components.tables import Table1D

    genset = TabulatedGenset(fuel=Table1D(tuple(power_kw.tolist()), tuple(fuel_gps.tolist())))
    if genset.convex_hull is genset:
        return "# Convex: the controller's QP uses the table itself."
    return (
        f"# Not convex (the marginal fuel falls at low power): the plant and the DP burn this table, the "
        f"controller's QP its lower convex hull, up to {genset.hull_gap_gps:.3g} g/s below it."
    )


def _min_on_s(doc: _Doc, parts: Mapping[str, Any]) -> float:
    cntrl = parts.get("pt_cntrl")
    if isinstance(cntrl, Mapping):
        for rule in cntrl.values():
            if isinstance(rule, Mapping) and "fc_min_time_on_seconds" in rule:
                return _Doc(rule, doc.source, f"{parts['__path__']}.pt_cntrl.").number(
                    "fc_min_time_on_seconds", low=0.0, high=MIN_ON_MAX_S
                )
    return 0.0


def _battery_efficiency(res: _Doc, c_rate: float) -> tuple[float, str]:
    """FASTSim's one-way efficiency of the pack at ``c_rate`` (25 C for a C-rate x temperature table)."""
    form = res.get("eff_interp")
    if isinstance(form, (int, float)) and not isinstance(form, bool):
        form = {"Constant": form}
    if not isinstance(form, Mapping) or len(form) != 1:
        raise res.fail("eff_interp", f"must be Constant or CRateTemperature, got {brief(form)}")
    kind, body = next(iter(form.items()))
    if kind == "Constant":
        eff = res.number("eff_interp.Constant", low=0.0, high=1.0, open_low=True)
        return eff, f"res.eff_interp Constant {eff:g}"
    if kind != "CRateTemperature":
        raise res.fail("eff_interp", f"{brief(kind)} is not read (Constant or CRateTemperature)")
    grid, values = res.get("eff_interp.CRateTemperature.data.grid"), res.get("eff_interp.CRateTemperature.data.values")
    try:
        c_axis, t_axis = (np.asarray(g, dtype=float) for g in grid)
        table = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise res.fail("eff_interp.CRateTemperature.data", "must be two axes and a table of numbers") from None
    if table.shape != (c_axis.size, t_axis.size) or np.any(np.diff(c_axis) <= 0) or np.any(np.diff(t_axis) <= 0):
        raise res.fail("eff_interp.CRateTemperature.data", "needs increasing axes and one row per C-rate")
    if np.any(~(table > 0)) or np.any(table > 1):
        raise res.fail("eff_interp.CRateTemperature.data.values", "efficiencies must lie in (0, 1]")
    at_c = np.array([np.interp(c_rate, c_axis, table[:, j]) for j in range(t_axis.size)])
    eff = float(np.interp(25.0, t_axis, at_c))
    return eff, f"res.eff_interp CRateTemperature at 25 C, {eff:.6g}"


def _battery_lines(
    doc: _Doc, parts: Mapping[str, Any], opts: FastsimImportOptions, motor_electric_w: float
) -> tuple[list[str], list[str]]:
    res = doc.sub(parts, "res")
    energy = res.number("energy_capacity_joules", low=0.0, open_low=True)
    soc_min, soc_max = res.number("min_soc", low=0.0, high=1.0), res.number("max_soc", low=0.0, high=1.0)
    eff, eff_text = _battery_efficiency(res, opts.c_rate)
    v = opts.pack_voltage_v
    q_ah = energy / v / 3600.0
    r = (1.0 - eff) * v / (opts.c_rate * q_ah)  # one-way efficiency 1 - I R / V at I = c_rate Q
    p_lim = res.number("pwr_out_max_watts", low=0.0, open_low=True)
    notes = []
    limit_text = "res.pwr_out_max_watts"
    if p_lim >= PLACEHOLDER_POWER_W:
        notes.append(
            f"the battery's power limit ({p_lim:g} W, FASTSim's placeholder) replaced by the motor's rated "
            f"electric power {motor_electric_w:.0f} W"
        )
        p_lim = motor_electric_w
        limit_text = "the motor's rated electric power (res.pwr_out_max_watts is a placeholder)"
    disc = v * v - 4.0 * r * p_lim
    i_max = (v - math.sqrt(disc)) / (2.0 * r) if disc > 0 else 0.999 * v / (2.0 * r)
    if disc <= 0:
        notes.append(
            f"the pack cannot give {p_lim:.0f} W through its resistance: current limited to its maximum-power current"
        )
    lines = [
        "[battery]",
        'model = "constant"',
        "# FASTSim has no OCV or resistance: a constant OCV (importer option) and the resistance whose one-way "
        f"efficiency 1 - I R / V equals {eff_text}, at {opts.c_rate:g} C (importer option c_rate).",
        f"open_circuit_voltage_v = {_num(v)}",
        f"resistance_ohm = {_num(r)}",
        f"capacity_ah = {_num(q_ah)}   # res.energy_capacity_joules {energy:g} J / OCV",
        f"current_max_a = {_num(i_max)}   # the current that gives {p_lim:.0f} W: {limit_text}",
        f"current_min_a = {_num(-i_max)}",
        f"soc_min = {_num(soc_min)}   # res.min_soc",
        f"soc_max = {_num(soc_max)}   # res.max_soc",
        "",
    ]
    return lines, notes


def _not_carried(parts: Mapping[str, Any], data: Mapping[str, Any]) -> list[str]:
    found = []
    if any(isinstance(p, Mapping) and p.get("thrml") not in (None, "None") for p in parts.values()):
        found.append(NOT_CARRIED["thrml"])
    for key in ("cabin", "hvac"):
        if data.get(key) not in (None, "None"):
            found.append(NOT_CARRIED[key])
    if "pt_cntrl" in parts:
        found.append(NOT_CARRIED["pt_cntrl"])
    found.append(NOT_CARRIED["transmission_path"])  # every FASTSim hybrid is a parallel one
    if any(isinstance(p, Mapping) and "pwr_ramp_lag_seconds" in p for k, p in parts.items() if k != "fc"):
        found.append(NOT_CARRIED["ramp"])
    if "fs" in parts:
        found.append(NOT_CARRIED["fs"])
    if isinstance(parts.get("em"), Mapping) and "eff_interp_at_max_input" in parts["em"]:
        found.append(NOT_CARRIED["eff_interp_at_max_input"])
    return found


def fastsim_to_powertrain(
    data: Mapping[str, Any], source: str, raw: bytes, opts: FastsimImportOptions | None = None
) -> ImportedVehicle:
    """The powertrain file (TOML text) of a FASTSim hybrid as a series hybrid (see module docstring).

    Raises
    ------
    ConfigError
        One line naming the field, for a file that is not a FASTSim hybrid or has a bad number.
    """
    opts = opts or FastsimImportOptions()
    doc = _Doc(data, source)
    parts = hybrid_components(doc)
    motor, motor_electric_w = _motor_lines(doc, parts, opts)
    battery, notes = _battery_lines(doc, parts, opts, motor_electric_w)
    genset, genset_notes = _genset_lines(doc, parts, opts)
    notes = genset_notes + notes
    not_carried = _not_carried(parts, data)
    stem = source.removeprefix("fastsim:") if source.startswith("fastsim:") else Path(source).stem
    name = "fastsim_" + "".join(ch if ch.isascii() and ch.isalnum() else "_" for ch in stem).strip("_")
    title = _text_field(doc, "name", source)
    head = [
        f"# {_comment(title, 'name')}: a FASTSim vehicle read as a series hybrid "
        "(pareto-shev powertrain import-fastsim).",
        "# The engine drives a generator only; the motor alone drives the wheels. Every number names the FASTSim",
        "# field it came from; importer options are marked. Not carried: " + "; ".join(not_carried) + ".",
        *(f"# Note: {n}." for n in notes),
        f"name = {toml_string(name, 'name')}",
        f"description = {toml_string(f'{title} (FASTSim) as a series hybrid', 'name')}",
        "",
        "[provenance]",
        f"source = {toml_string(source, 'source')}",
        f"fastsim_version = {toml_string(_fastsim_version(doc), 'min_fastsim_version')}",
        f'source_sha256 = "{hashlib.sha256(raw).hexdigest()}"',
        f"importer_options = {toml_string(_options_text(opts), 'importer options')}",
        "",
    ]
    body = [*_vehicle_lines(doc, parts, opts), *_road_load_lines(doc, opts), *motor, *genset, *battery]
    return ImportedVehicle("\n".join(head + body), tuple(not_carried + notes))


def _options_text(opts: FastsimImportOptions) -> str:
    from dataclasses import asdict

    return ", ".join(f"{k}={v}" for k, v in asdict(opts).items())


def _fastsim_version(doc: _Doc) -> str:
    try:
        from importlib.metadata import version

        installed = version("fastsim")
    except Exception:  # noqa: BLE001 - any failure: not installed
        installed = "not installed"
    return f"{installed} (the file asks >= {_text_field(doc, 'min_fastsim_version', '?')})"


def fastsim_resource(name: str) -> tuple[dict[str, Any], bytes, str]:
    """A vehicle shipped in the installed ``fastsim`` package by its resource name without ``.yaml``."""
    try:
        import fastsim
    except ImportError:
        raise ConfigError(
            f"powertrain: 'fastsim:{name}' needs the fastsim package: pip install 'pareto-shev[fastsim]'"
        ) from None
    names = sorted(str(p).removesuffix(".yaml") for p in fastsim.Vehicle.list_resources())
    if name not in names:
        raise ConfigError(f"powertrain: 'fastsim:{name}' is not a vehicle of fastsim (known: {', '.join(names)})")
    import yaml

    text = fastsim.Vehicle.from_resource(f"{name}.yaml").to_yaml()
    return yaml.safe_load(text), text.encode(), f"fastsim:{name}"
