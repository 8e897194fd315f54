"""Agent configs: frozen dataclasses, built from untyped mappings through ``agents.validation``.

YAML files and ``--set key=value`` flags both arrive here. A config dataclass
declares plain annotations (``lr: float = 1e-4``); each given value is
validated against its field's annotation by the schema layer (numeric strings
read as numbers, booleans strict, no NaN), unknown keys are refused, and the
dataclass's own ``__post_init__`` checks ranges and relations (``check_range``).
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, create_model

from agents.validation import ConfigError, schema_type, show, validate


def field_types(config_type: type) -> dict[str, Any]:
    """The resolved annotation of every field of a config dataclass."""
    hints = typing.get_type_hints(config_type)
    return {f.name: hints[f.name] for f in dataclasses.fields(config_type)}


class ConfigValues(BaseModel):
    """Some of a config's values, typed; what ``values_model`` builds on."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    unknown_key: ClassVar[str] = "unknown key"


@functools.cache
def values_model(config_type: type) -> type[ConfigValues]:
    """The schema of ``config_type``'s values: each field at its schema type, all optional."""
    types_ = field_types(config_type)
    fields = {name: (schema_type(kind), Field(default=None)) for name, kind in types_.items()}
    model = create_model(f"{config_type.__name__}Values", __base__=ConfigValues, **fields)
    model.unknown_key = (
        f"unknown hyperparameter of {config_type.__name__}; known: {', '.join(sorted(types_))}"
    )
    return model


def config_values(config_type: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` typed as ``config_type`` declares them; ``ConfigError`` naming the key."""
    typed = validate(values_model(config_type), dict(values))
    return {key: getattr(typed, key) for key in values}


def build_config(config_type: type, values: Mapping[str, Any]) -> Any:
    """A validated ``config_type`` instance from ``values`` (unset fields keep defaults).

    >>> from agents.dqn import DQNConfig
    >>> build_config(DQNConfig, {"lr": "5e-4"}).lr
    0.0005
    """
    typed = config_values(config_type, values)
    try:
        return config_type(**typed)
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
