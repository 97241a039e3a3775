"""The one check of a numeric parameter: finite, within its bounds, never a boolean, the message naming it.

Every component's ``__post_init__`` and every parameter dataclass calls :func:`check_number`, so a bad value
is refused the same way whatever built the object (a powertrain file, a scenario, the Python API).
"""

from __future__ import annotations

import math
import reprlib
from typing import Any

from pareto_shev.errors import ConfigError

_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxstring, _BRIEF.maxother, _BRIEF.maxlist, _BRIEF.maxdict = 3, 60, 60, 6, 4


def brief(value: Any) -> str:
    """``repr(value)`` cut short: at most a few levels and items of a container, never the whole of a large one (an
    error message that quoted a YAML alias bomb in full would build gigabytes)."""
    return _BRIEF.repr(value)


def check_number(
    field: str,
    value: Any,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    open_low: bool = False,
    open_high: bool = False,
    nan_ok: bool = False,
) -> float:
    """``value`` as a float, or a :class:`ConfigError` naming ``field`` and the value.

    ``low``/``high`` bound it (closed unless ``open_low``/``open_high``); ``nan_ok`` lets NaN stand for
    "not given" (an engine box the paper does not state).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{field}: must be a number, got {brief(value)}")
    v = float(value)
    if math.isnan(v) and nan_ok:
        return v
    if not math.isfinite(v):
        raise ConfigError(f"{field}: must be a finite number, got {value!r}")
    if v < low or (open_low and v == low) or v > high or (open_high and v == high):
        lo, hi = "(" if open_low else "[", ")" if open_high else "]"
        raise ConfigError(f"{field}: {value!r} is outside {lo}{low:g}, {high:g}{hi}")
    return v


def check_seed(field: str, value: Any) -> int:
    """A random seed: an integer >= 0 (never a boolean), or a :class:`ConfigError` naming ``field`` and the value."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f"{field}: must be an integer >= 0, got {brief(value)}")
    return value


def check_positive(field: str, value: Any) -> float:
    """:func:`check_number` for a field that must be finite and > 0."""
    return check_number(field, value, low=0.0, open_low=True)


def check_non_negative(field: str, value: Any) -> float:
    """:func:`check_number` for a field that must be finite and >= 0."""
    return check_number(field, value, low=0.0)
