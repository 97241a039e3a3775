"""The :class:`Scenario` (every parameter one closed-loop run needs) and building it from the embedded
defaults plus overrides (TOML files or dicts).

A scenario file is TOML whose tables mirror the dataclasses::

    cycle = "us06"
    soc_initial = 0.6
    [vehicle]
    mass_kg = 1500
    [controller]
    horizon_steps = 15
    [weights]
    alpha1 = 0.5
    alpha2 = 0.25
    alpha3 = 0.25

An unknown field or a value of the wrong type is a :class:`ConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pareto_shev.config.deviations import MeasurementError, PlantDeviations
from pareto_shev.config.objective_settings import SET_SETTINGS
from pareto_shev.config.parameters import Battery, ControllerSettings, Engine, Vehicle, check_finite
from pareto_shev.config.weights import Weights
from pareto_shev.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """Everything one closed-loop run needs besides the weights' provenance.

    Attributes
    ----------
    powertrain : "paper" (the ``vehicle``, ``engine`` and ``battery`` tables: the paper's Table 1 by default),
        a shipped powertrain ("ddp_shev"), ``fastsim:NAME`` (a vehicle of the installed ``fastsim`` package) or the
        path of a powertrain file (``model.files.powertrain_file``).
    cycle : a shipped cycle name (udds, hwfet, us06, wltc3b) or a path to a CSV file.
    soc_initial : SOC(0) [-].
    position_initial_m, speed_initial_mps : x(0) = [s(0), v(0)].
    duration_s : simulate only the first ``duration_s`` seconds of the cycle (0: all of it).
    drive_overspeed_cycle : drive a cycle that asks more than ``vehicle.speed_max_mps`` anyway (the
        vehicle lags it; the audit flags ``overspeed_cycle``); False: such a cycle is an error naming its row.
    engine_on_initial : the engine's state before t = 0 on a powertrain whose engine may switch off
        (``model.components.engine_rules``; False: off, so that running at t = 0 pays a start).
    powertrain_fields : fields of the powertrain file changed for this scenario, as (dotted field, value) pairs
        sorted by field (``[powertrain_fields]``: ``"battery.current_max_a" = 150``); each is validated as the file
        would be (``model.files.powertrain_file.with_fields``). Not for ``"paper"``, whose tables are the
        scenario's own.
    plant : the plant's deviations from the powertrain, which the controller does not know (``[plant]``,
        ``config.deviations``; none by default).
    measurement : the error of the SOC and speed the controller measures (``[measurement]``; none by default).
    """

    vehicle: Vehicle = field(default_factory=Vehicle)
    engine: Engine = field(default_factory=Engine)
    battery: Battery = field(default_factory=Battery)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    weights: Weights = field(default_factory=lambda: Weights(0.33, 0.33, 0.33))
    powertrain: str = "paper"
    cycle: str = "udds"
    soc_initial: float = 0.66
    position_initial_m: float = 0.0
    speed_initial_mps: float = 0.0
    duration_s: float = 0.0
    drive_overspeed_cycle: bool = False
    engine_on_initial: bool = False
    powertrain_fields: tuple[tuple[str, Any], ...] = ()
    plant: PlantDeviations = field(default_factory=PlantDeviations)
    measurement: MeasurementError = field(default_factory=MeasurementError)

    def __post_init__(self) -> None:
        check_finite(self, "soc_initial", "position_initial_m", "speed_initial_mps", "duration_s")
        object.__setattr__(self, "powertrain_fields", powertrain_fields_of(self.powertrain_fields))
        if self.powertrain_fields and self.powertrain == "paper":
            name = self.powertrain_fields[0][0]
            raise ConfigError(
                f"powertrain_fields.{name}: the paper powertrain is the scenario's [vehicle], [engine] and [battery] "
                "tables: change the field there (or use powertrain = 'ddp_shev' or a file)"
            )
        if not isinstance(self.powertrain, str) or not self.powertrain:
            raise ConfigError(f"powertrain: must be a powertrain name or a TOML path, got {self.powertrain!r}")
        if self.powertrain == "paper":  # another powertrain's limits are checked when it is loaded
            if not self.battery.soc_min <= self.soc_initial <= self.battery.soc_max:
                raise ConfigError(
                    f"soc_initial: must lie within the battery SOC limits [{self.battery.soc_min}, "
                    f"{self.battery.soc_max}], got {self.soc_initial!r}"
                )
            if not 0 <= self.speed_initial_mps <= self.vehicle.speed_max_mps:
                raise ConfigError(
                    f"speed_initial_mps: must lie in [0, vehicle.speed_max_mps], got {self.speed_initial_mps!r}"
                )
        if self.duration_s < 0:
            raise ConfigError(f"duration_s: must be >= 0, got {self.duration_s!r}")
        if not isinstance(self.engine_on_initial, bool):
            raise ConfigError(f"engine_on_initial: must be true or false, got {self.engine_on_initial!r}")
        if not isinstance(self.drive_overspeed_cycle, bool):
            raise ConfigError(f"drive_overspeed_cycle: must be true or false, got {self.drive_overspeed_cycle!r}")
        if not isinstance(self.cycle, str) or not self.cycle:
            raise ConfigError(f"cycle: must be a cycle name or a CSV path, got {self.cycle!r}")

    def replace(self, **changes: Any) -> Scenario:
        """Return a copy with top-level fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def parts(self, *, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
        """Every top-level field but ``exclude``, by name: what a cache key of a structure built from the
        scenario covers (``pareto_shev.cache.content_key``); ``plant`` and ``measurement`` only where they differ
        from their defaults, so that a key of a scenario without them is what it was before they existed."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in exclude
            and not (f.name in _LEFT_OUT_AT_DEFAULT and getattr(self, f.name) == f.default_factory())
        }

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-dict form (JSON and TOML friendly), the inverse of ``scenario_from_dict``: an objective
        set's settings are the controller's sub-table of the set's name (``controller.energy``): the chosen set's
        (its defaults included) and any other set's that differ from its defaults, so that the form never names a
        set registered in this process only unless the scenario uses it."""
        out = dataclasses.asdict(self)
        out["weights"] = self.weights.to_dict()
        c = out["controller"]
        del c["objective_settings"]
        own = {self.controller.objectives} & SET_SETTINGS.keys()
        for name in sorted(own | {name for name, _ in self.controller.objective_settings}):
            c[name] = dataclasses.asdict(self.controller.set_settings(name))
        out["powertrain_fields"] = dict(self.powertrain_fields)
        if not self.powertrain_fields:  # left out when empty
            del out["powertrain_fields"]
        for name in _LEFT_OUT_AT_DEFAULT:
            if getattr(self, name) == type(getattr(self, name))():
                del out[name]
        return out


def _flatten(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in table.items():
        if isinstance(value, Mapping):
            out += _flatten(value, f"{prefix}{key}.")
        else:
            out.append((prefix + str(key), value))
    return out


def powertrain_fields_of(value: Any) -> tuple[tuple[str, Any], ...]:
    """``[powertrain_fields]`` as sorted (dotted field, value) pairs: a table of dotted keys or of nested tables (both
    TOML spellings of ``battery.current_max_a = 150``), or such pairs; each value a number, a word or true/false."""
    if isinstance(value, Mapping):
        pairs = _flatten(value)
    elif isinstance(value, (list, tuple)) and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in value):
        pairs = [(str(k), v) for k, v in value]
    else:
        raise ConfigError(f"powertrain_fields: must be a table of powertrain file fields, got {value!r}")
    seen = set()
    for name, v in pairs:
        if not name or any(not part for part in name.split(".")) or "." not in name:
            raise ConfigError(f"powertrain_fields.{name}: must name a table and a field, as battery.current_max_a")
        if name in seen:
            raise ConfigError(f"powertrain_fields.{name}: given twice")
        seen.add(name)
        if isinstance(v, (list, tuple)):
            raise ConfigError(
                f"powertrain_fields.{name}: one value per scenario, got {v!r} (a list varies it in a sweep)"
            )
        if not isinstance(v, (bool, int, float, str)):
            raise ConfigError(f"powertrain_fields.{name}: must be a number, a word or true/false, got {v!r}")
    return tuple(sorted(pairs))


_NESTED = ("vehicle", "engine", "battery", "controller", "plant", "measurement")
_LEFT_OUT_AT_DEFAULT = ("plant", "measurement")


def default_scenario() -> Scenario:
    """The paper's scenario: Table 1, UDDS, dt = 1 s, N = 10, weights 1/3 each, SOC(0) = 0.66."""
    return Scenario()


def _coerce(path: str, value: Any, annotation: Any) -> Any:
    args = set(typing.get_args(annotation))
    if type(None) in args and len(args) == 2:  # ``X | None``: a TOML file gives X (it has no null), JSON may give null
        if value is None:
            return None
        annotation = (args - {type(None)}).pop()
    kind = typing.get_origin(annotation) or annotation
    if annotation in (bool, "bool"):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: must be true or false, got {value!r}")
        return value
    if annotation in (float, "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: must be a number, got {value!r}")
        return float(value)
    if annotation in (int, "int"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: must be an integer, got {value!r}")
        return value
    if annotation in (str, "str"):
        if not isinstance(value, str):
            raise ConfigError(f"{path}: must be a string, got {value!r}")
        return value
    if kind is tuple or (isinstance(annotation, str) and annotation.startswith("tuple")):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: must be a list of numbers, got {value!r}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise ConfigError(f"{path}[{i}]: must be a number, got {item!r}")
            out.append(float(item))
        return tuple(out)
    return value


def _override_dataclass(obj: Any, changes: Mapping[str, Any], prefix: str) -> Any:
    if not isinstance(changes, Mapping):
        raise ConfigError(f"{prefix.rstrip('.')}: must be a table of fields, got {changes!r}")
    hints = typing.get_type_hints(type(obj))
    known = {f.name for f in dataclasses.fields(obj)}
    kwargs = {}
    for key, value in changes.items():
        if key not in known:
            raise ConfigError(f"{prefix}{key}: unknown field (known: {', '.join(sorted(known))})")
        kwargs[key] = _coerce(prefix + key, value, hints[key])
    return dataclasses.replace(obj, **kwargs)


def _override_controller(c: ControllerSettings, changes: Mapping[str, Any]) -> ControllerSettings:
    """``[controller]``: its own fields, and each objective set's settings as the sub-table of the set's name."""
    if not isinstance(changes, Mapping):
        raise ConfigError(f"controller: must be a table of fields, got {changes!r}")
    own = {k: v for k, v in changes.items() if k not in SET_SETTINGS}
    for key in own:
        moved = [name for name, default in SET_SETTINGS.items() if key in {f.name for f in dataclasses.fields(default)}]
        if moved:
            raise ConfigError(
                f"controller.{key}: a setting of the {moved[0]} objective set: give it in [controller.{moved[0]}]"
            )
    known = {f.name for f in dataclasses.fields(c)} - {"objective_settings"}
    unknown = sorted(own.keys() - known)
    if unknown:
        names = ", ".join(sorted(known | SET_SETTINGS.keys()))
        raise ConfigError(f"controller.{unknown[0]}: unknown field (known: {names})")
    out = _override_dataclass(c, own, "controller.")
    for name in sorted(changes.keys() & SET_SETTINGS.keys()):
        settings = _override_dataclass(out.set_settings(name), changes[name], f"controller.{name}.")
        out = out.with_set_settings(name, settings)
    return out


def _weights_from(value: Any) -> Weights:
    if isinstance(value, str):
        return Weights.parse(value)
    if isinstance(value, (list, tuple)):
        if len(value) != 3:
            raise ConfigError(f"weights: expected three numbers, got {value!r}")
        return Weights(*value)
    if isinstance(value, Mapping):
        for key in value:
            if key not in ("alpha1", "alpha2", "alpha3"):
                raise ConfigError(f"weights.{key}: unknown field (known: alpha1, alpha2, alpha3)")
        missing = [k for k in ("alpha1", "alpha2", "alpha3") if k not in value]
        if missing:
            raise ConfigError(f"weights: give all of alpha1, alpha2, alpha3 (missing {', '.join(missing)})")
        return Weights(value["alpha1"], value["alpha2"], value["alpha3"])
    raise ConfigError(f"weights: expected a table or three numbers, got {value!r}")


def scenario_from_dict(overrides: Mapping[str, Any], base: Scenario | None = None) -> Scenario:
    """Apply nested ``overrides`` to ``base`` (default: the paper's scenario).

    Raises
    ------
    ConfigError
        For an unknown field, a value of the wrong type, or a value that fails validation.
    """
    scenario = base if base is not None else default_scenario()
    top_known = {f.name for f in dataclasses.fields(Scenario)}
    hints = typing.get_type_hints(Scenario)
    top: dict[str, Any] = {}
    for key in overrides:
        if key not in top_known:
            raise ConfigError(f"{key}: unknown scenario field (known: {', '.join(sorted(top_known))})")
    chosen = overrides.get("powertrain", scenario.powertrain)
    tables = [
        k
        for k in _NESTED[:3]
        if k in overrides and _override_dataclass(getattr(scenario, k), overrides[k], k + ".") != getattr(scenario, k)
    ]
    if chosen != "paper" and tables:  # they would be ignored: say so
        raise ConfigError(
            f"{tables[0]}: the [vehicle], [engine] and [battery] tables describe the paper powertrain; with "
            f"powertrain = {chosen!r} change its file instead"
        )
    for key, value in overrides.items():
        if key == "controller":
            top[key] = _override_controller(scenario.controller, value)
        elif key in _NESTED:
            top[key] = _override_dataclass(getattr(scenario, key), value, key + ".")
        elif key == "weights":
            top[key] = _weights_from(value)
        elif key == "powertrain_fields":
            top[key] = powertrain_fields_of(value)
        else:
            top[key] = _coerce(key, value, hints[key])
    return dataclasses.replace(scenario, **top)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing file or a syntax error into a one-line ConfigError."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scenario: file not found: {str(p)!r}")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario: {p}: invalid TOML ({exc})") from None


def load_scenario(path: str | Path | None = None, base: Scenario | None = None) -> Scenario:
    """The default scenario overridden by the TOML file at ``path`` (if given)."""
    if path is None:
        return base if base is not None else default_scenario()
    return scenario_from_dict(read_toml(path), base)


def _toml_value(value: Any) -> str:
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ConfigError(f"scenario: cannot write {value!r} as TOML")


def scenario_to_toml(scenario: Scenario) -> str:
    """The full scenario as a TOML scenario file (every field, units in the names; a field left to its default None,
    which TOML cannot write, is left out); inverse of load_scenario."""
    lines = ["# pareto-shev scenario: every field, SI units in the names (see README)"]
    _toml_table(scenario.to_dict(), "", lines)
    return "\n".join(lines) + "\n"


def _toml_table(data: Mapping[str, Any], name: str, lines: list[str]) -> None:
    if name:
        lines.append(f"\n[{name}]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) and v is not None]
    for key, value in data.items():
        if isinstance(value, dict):
            _toml_table(value, f"{name}.{key}" if name else key, lines)
