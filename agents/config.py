"""Typed, validated construction of agent configs from untyped mappings.

YAML files and ``--set key=value`` flags both arrive here. Each value is checked
against the field's annotation once, at the edge; unknown keys are an error.
Numeric strings are accepted for numeric fields because PyYAML reads ``1e-4``
(no decimal point) as a string, a trap every user falls into once.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal

# How much of a value an error message shows: enough to recognise it, never a dump.
SHOWN_CHARS = 72

# A repr that stops early: a few items and levels of any nested value, so even a
# structure of millions of items (a YAML alias bomb) is never rendered whole.
_SHORT_REPR = reprlib.Repr()
_SHORT_REPR.maxlevel = 3
_SHORT_REPR.maxstring = _SHORT_REPR.maxother = SHOWN_CHARS
_SHORT_REPR.maxlong = SHOWN_CHARS // 2
for _name in ("maxlist", "maxtuple", "maxdict", "maxset", "maxfrozenset", "maxdeque"):
    setattr(_SHORT_REPR, _name, 8)


def clip(text: str, limit: int = SHOWN_CHARS) -> str:
    """``text`` cut to ``limit`` characters, with "..." where it was cut."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def show(value: Any) -> str:
    """A short excerpt of ``value``'s repr, for error messages: the one place a
    user's value is put into a message, so none can print more than a line."""
    try:
        return clip(_SHORT_REPR.repr(value))
    except ValueError:  # holds an int too long for str() (sys.get_int_max_str_digits)
        return f"{type(value).__name__} too large to show"


class ConfigError(ValueError):
    """A bad config value. ``key`` names the offending field."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key
        self.message = message


def field_types(config_type: type) -> dict[str, Any]:
    """The resolved annotation of every field of a config dataclass."""
    hints = typing.get_type_hints(config_type)
    return {f.name: hints[f.name] for f in dataclasses.fields(config_type)}


def describe(annotation: Any) -> str:
    """A short human name for an annotation, for error messages."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return "one of " + ", ".join(show(v) for v in typing.get_args(annotation))
    if origin is tuple:
        item = typing.get_args(annotation)[0]
        plural = {int: "integers", float: "numbers", bool: "booleans", str: "strings"}
        return f"a list of {plural.get(item, describe(item))}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return "null"
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(
        annotation, str(annotation)
    )


def coerce(annotation: Any, value: Any) -> Any:
    """``value`` converted to ``annotation``, or ValueError saying what was expected."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        allowed = typing.get_args(annotation)
        if value in allowed:
            return value
        raise ValueError(f"expected {describe(annotation)}, got {show(value)}")
    if origin in (typing.Union, types.UnionType):
        for option in typing.get_args(annotation):
            try:
                return coerce(option, value)
            except ValueError:
                continue
        raise ValueError(f"expected {describe(annotation)}, got {show(value)}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"expected {describe(annotation)}, got {show(value)}")
        (item,) = typing.get_args(annotation)[:1]
        return tuple(coerce(item, v) for v in value)
    if annotation is type(None):
        if value is None:
            return None
        raise ValueError(f"expected null, got {show(value)}")
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"expected true or false, got {show(value)}")
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value  # exact, however large (a float() of it could overflow)
        number = _as_number(value)
        if number is None or not math.isfinite(number) or number != int(number):
            raise ValueError(f"expected an integer, got {show(value)}")
        return int(number)
    if annotation is float:
        number = _as_number(value)
        if number is None:
            raise ValueError(f"expected a number, got {show(value)}")
        # NaN passes every range check (each comparison is false) and inf breaks
        # the arithmetic, so no float field, from a file or --set, may be either.
        try:
            number = float(number)
        except OverflowError:  # an integer beyond any float
            number = math.inf
        if not math.isfinite(number):
            raise ValueError(f"expected a finite number, got {show(value)}")
        return number
    if annotation is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"expected a string, got {show(value)}")
    raise TypeError(f"unsupported config annotation {annotation!r}")


def _as_number(value: Any) -> float | int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return value
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            return None
    return None


def build_config(config_type: type, values: Mapping[str, Any]) -> Any:
    """A validated ``config_type`` instance from ``values`` (unset fields keep defaults).

    >>> from agents.dqn import DQNConfig
    >>> build_config(DQNConfig, {"lr": "5e-4"}).lr
    0.0005
    """
    types_ = field_types(config_type)
    converted: dict[str, Any] = {}
    for key, value in values.items():
        if key not in types_:
            known = ", ".join(sorted(types_))
            raise ConfigError(key, f"unknown key for {config_type.__name__}; known keys: {known}")
        try:
            converted[key] = coerce(types_[key], value)
        except ValueError as error:
            raise ConfigError(key, str(error)) from None
    try:
        return config_type(**converted)
    except ConfigError:
        raise
    except ValueError as error:
        raise ConfigError(getattr(error, "key", "config"), str(error)) from None


def check_range(
    key: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
) -> None:
    """Raise ConfigError unless ``low <= value <= high`` (``low < value`` if ``low_open``)."""
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and value > high
    if too_low or too_high:
        lo = "" if low is None else (f"> {low}" if low_open else f">= {low}")
        hi = "" if high is None else f"<= {high}"
        bounds = " and ".join(b for b in (lo, hi) if b)
        raise ConfigError(key, f"expected a value {bounds}, got {show(value)}")


def config_to_dict(config: Any) -> dict[str, Any]:
    """Plain JSON-ready dict of a config (tuples become lists)."""
    return {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(config).items()
    }
