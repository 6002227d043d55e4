"""One error type and the field validators every configuration uses.

A :class:`ConfigError` names the dotted field at fault (``control.k1_per_s``,
``obstacles[2].radius_m``) and the reason, as attributes, so a loader can move it one level down
(:meth:`ConfigError.within`) or tag it with its file (:meth:`ConfigError.located`) without
parsing its message. The scenario's ``ScenarioError`` is this type.

Each ``check_*`` function takes the field's dotted name and a value, checks type and range, and
returns the normalized value (int -> float for reals, list -> tuple for points); the ``*_field``
forms read ``obj.<name>`` and store the normalized value back, for frozen dataclasses built from
TOML or from Python alike.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A configuration value is wrong. ``field`` is the dotted path of the offending entry
    (``""`` when the whole input is at fault), ``reason`` what is wrong with it, ``source`` the
    file (or other origin) it came from, if known."""

    def __init__(self, field: str, reason: str, *, source: str | None = None) -> None:
        self.field = field
        self.reason = reason
        self.source = source
        super().__init__(": ".join(part for part in (source, field, reason) if part))

    def __reduce__(self) -> tuple[Any, ...]:  # picklable despite the keyword-only source
        return (_rebuild, (type(self), self.field, self.reason, self.source))

    def within(self, prefix: str) -> ConfigError:
        """The same error, one level further down: ``radius_m`` within ``obstacles[2]``."""
        if not self.field:
            path = prefix
        elif self.field.startswith("["):
            path = prefix + self.field
        else:
            path = f"{prefix}.{self.field}"
        return type(self)(path, self.reason, source=self.source)

    def located(self, source: str) -> ConfigError:
        """The same error, tagged with where the input came from (kept if already set)."""
        return type(self)(self.field, self.reason, source=self.source or source)


def _rebuild(cls: type[ConfigError], field: str, reason: str, source: str | None) -> ConfigError:
    return cls(field, reason, source=source)


def fmt(x: float) -> str:
    """A number as the messages show it (``2``, ``0.05``, ``1e+03``)."""
    return f"{x:g}"


def type_name(value: object) -> str:
    return f"{type(value).__name__} {value!r}"


def is_real(value: object) -> bool:
    """A Python or NumPy number that is not a bool."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(
        value, (int, float, np.integer, np.floating)
    )


def check_real(
    field: str,
    value: object,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """A finite number within the bounds (open or closed at either end), as a float."""
    if not is_real(value):
        raise ConfigError(field, f"must be a number, got {type_name(value)}")
    real = float(value)  # type: ignore[arg-type]
    if not math.isfinite(real):
        raise ConfigError(field, f"must be finite, got {value!r}")
    check_range(field, real, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
    return real


def check_range(
    field: str,
    value: float,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    too_low = lo is not None and (value <= lo if lo_open else value < lo)
    too_high = hi is not None and (value >= hi if hi_open else value > hi)
    if not (too_low or too_high):
        return
    if lo is not None and hi is not None:
        bounds = f"in {'(' if lo_open else '['}{fmt(lo)}, {fmt(hi)}{')' if hi_open else ']'}"
    elif lo is not None:
        bounds = f"{'>' if lo_open else '≥'} {fmt(lo)}"
    else:
        assert hi is not None
        bounds = f"{'<' if hi_open else '≤'} {fmt(hi)}"
    shown = int(value) if float(value).is_integer() and abs(value) < 1e15 else value
    raise ConfigError(field, f"must be {bounds}, got {shown!r}")


def check_integer(field: str, value: object, *, lo: int, hi: int | None = None) -> int:
    """A Python or NumPy integer (not a bool) in ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ConfigError(field, f"must be an integer, got {type_name(value)}")
    if value < lo or (hi is not None and value > hi):
        bounds = f"≥ {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(field, f"must be {bounds}, got {value!r}")
    return int(value)


def check_bool(field: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(field, f"must be true or false, got {type_name(value)}")
    return value


def check_string(field: str, value: object, *, choices: Iterable[str] | None = None) -> str:
    """A string, one of ``choices`` when given."""
    if not isinstance(value, str):
        raise ConfigError(field, f"must be a string, got {type_name(value)}")
    if choices is not None and value not in tuple(choices):
        raise ConfigError(field, f"must be one of {list(choices)}, got {value!r}")
    return value


def check_point(field: str, value: object, *, limit: float) -> tuple[float, float]:
    """``[x, y]``: two finite numbers, each within ``±limit``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(field, f"must be [x, y] (two numbers in m), got {value!r}")
    x = check_real(f"{field}[0]", value[0], lo=-limit, hi=limit)
    y = check_real(f"{field}[1]", value[1], lo=-limit, hi=limit)
    return (x, y)


def check_keys(
    table: Mapping[str, Any], *, known: list[str], required: Iterable[str] = (), path: str
) -> None:
    """Every key of ``table`` is ``known`` (else the closest known one is suggested) and every
    ``required`` one is there; errors name ``path.key``."""

    def dotted(key: str) -> str:
        return f"{path}.{key}" if path else key

    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            advice = f"did you mean {close[0]!r}?" if close else f"known: {known}"
            raise ConfigError(dotted(key), f"unknown field ({advice})")
    for key in required:
        if key not in table:
            raise ConfigError(dotted(key), "required field is missing")


# --- the same, reading and normalizing a field of a (frozen) dataclass in __post_init__ -------


def real_field(
    obj: object,
    name: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    prefix: str = "",
) -> float:
    value = check_real(
        prefix + name, getattr(obj, name), lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open
    )
    object.__setattr__(obj, name, value)
    return value


def integer_field(
    obj: object, name: str, *, lo: int, hi: int | None = None, prefix: str = ""
) -> int:
    value = check_integer(prefix + name, getattr(obj, name), lo=lo, hi=hi)
    object.__setattr__(obj, name, value)
    return value


def bool_field(obj: object, name: str, *, prefix: str = "") -> bool:
    return check_bool(prefix + name, getattr(obj, name))


def string_field(
    obj: object, name: str, *, choices: Iterable[str] | None = None, prefix: str = ""
) -> str:
    return check_string(prefix + name, getattr(obj, name), choices=choices)


def point_field(obj: object, name: str, *, limit: float, prefix: str = "") -> tuple[float, float]:
    point = check_point(prefix + name, getattr(obj, name), limit=limit)
    object.__setattr__(obj, name, point)
    return point
