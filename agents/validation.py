"""The one validation layer: typed values from untyped input, on pydantic.

Every value a user gives arrives untyped: a YAML space (``sweeper.space``), an
agent's hyperparameters (``agents.config.build_config``, from a space or
``--set key=value``), a command-line number (``sweeper.cli``). Each is checked
here, against pydantic types with the project's rules, and a failure is one
``ConfigError`` naming the key and what was expected, in the words of every
other error of the project (``expected a positive integer, got 0``).

The rules on top of pydantic's own:

- A numeric string is its number: PyYAML reads ``1e-4`` (no decimal point) as a
  string, a trap every user falls into once; ``buffer_size: 1e5`` is 100000.
- Booleans and strings are strict: ``1`` is not ``true`` and ``5`` is not ``"5"``.
- No float is NaN or infinite: NaN passes every range check (each comparison is
  false) and infinity breaks the arithmetic.
- No value is shown whole in a message: at most a short excerpt (``show``).
"""

from __future__ import annotations

import functools
import math
import reprlib
import types
import typing
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Strict,
    StrictBool,
    StrictStr,
    TypeAdapter,
    ValidationError,
    model_validator,
)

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
    """``text`` on one printable line (control characters such as a newline or a
    terminal escape written as ``\\n``, ``\\x1b``), cut to ``limit`` characters
    with "..." where it was cut."""
    text = text if text.isprintable() else "".join(_printable(c) for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _printable(char: str) -> str:
    return char if char.isprintable() else repr(char)[1:-1]


def show(value: Any) -> str:
    """A short excerpt of ``value``'s repr, for error messages: the one place a
    user's value is put into a message, so none can print more than a line."""
    try:
        return clip(_SHORT_REPR.repr(value))
    except ValueError:  # holds an int too long for str() (sys.get_int_max_str_digits)
        return f"{type(value).__name__} too large to show"


def show_typed(value: Any) -> str:
    """A value's type and a short excerpt of it: ``list [1, 2]``; ``nothing`` for None."""
    return "nothing" if value is None else f"{type(value).__name__} {show(value)}"


class ConfigError(ValueError):
    """A bad value. ``key`` names it (dotted, from the top of what was validated;
    empty for the whole value) and ``message`` says what was expected."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}" if key else message)
        self.key = key
        self.message = message


# --- the value types -------------------------------------------------------------------


def _as_number(value: Any) -> Any:
    """A numeric string as its number; anything else as it is (pydantic judges it)."""
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            return value
    return value


def _as_integer(value: Any) -> Any:
    """A whole float or numeric string (``1e5``) as an int; anything else as it is."""
    if isinstance(value, str):
        try:
            return int(value.strip())  # exact: 10000000000000001 is not a float's
        except ValueError:
            pass
    number = _as_number(value)
    if isinstance(number, float) and math.isfinite(number) and number == int(number):
        return int(number)
    return value  # refused as it was given: '1e400', 1.5, 'big'


def _as_float(value: Any) -> Any:
    """A number as a float, refused (with what the user wrote) unless it is finite;
    an integer too large for a float is infinite."""
    number = _as_number(value)
    if isinstance(number, int) and not isinstance(number, bool):
        try:
            number = float(number)
        except OverflowError:
            number = math.inf
    if isinstance(number, float) and not math.isfinite(number):
        raise ConfigError("", f"expected a finite number, got {show(value)}")
    return number


Integer = Annotated[int, Strict(), BeforeValidator(_as_integer)]
Number = Annotated[float, Strict(), BeforeValidator(_as_float)]
Bool = StrictBool
Text = StrictStr


@functools.cache
def is_integer(value: Any) -> bool:
    """A plain int (not a bool), as a value read back from a file must be."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A plain int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def bounded(low: int, high: int | None = None) -> Any:
    """An ``Integer`` from ``low`` to ``high`` (no upper bound if None); the one way a
    count, a seed or a size is bounded, in a space or on the command line. The same
    bounds give the same type, so ``validate`` builds its validator once."""

    def check(value: int) -> int:
        if value < low:
            kind = {0: "non-negative", 1: "positive"}.get(low)
            raise ConfigError("", f"expected a {kind} integer, got {show(value)}" if kind
                              else f"expected at least {low}, got {show(value)}")  # fmt: skip
        if high is not None and value > high:
            raise ConfigError("", f"expected at most {high}, got {show(value)}")
        return value

    return Annotated[Integer, AfterValidator(check)]


Positive = bounded(1)
NonNegative = bounded(0)

# The annotation a config field declares -> the schema type it is validated as.
_PLAIN_TYPES = {int: Integer, float: Number, bool: Bool, str: Text}


def schema_type(annotation: Any) -> Any:
    """The schema type of a plain annotation (``int``, ``float | None``,
    ``tuple[int, ...]``, ``Literal[...]``), so a config dataclass declares plain
    Python types and still gets every rule above."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = tuple(schema_type(a) for a in typing.get_args(annotation))
        return typing.Union[options]  # noqa: UP007 - built from a tuple
    if origin is tuple:
        item, *rest = typing.get_args(annotation)
        return tuple[schema_type(item), ...] if rest == [Ellipsis] else annotation
    return _PLAIN_TYPES.get(annotation, annotation)


class Document(BaseModel):
    """A mapping of known keys: unknown keys are refused, and a key set to
    nothing (``key:`` or ``key: null``) counts as not given."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    expected: typing.ClassVar[str] = "a mapping"  # what a missing one should have been

    @model_validator(mode="before")
    @classmethod
    def _unset_nothing(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in data:
                if not isinstance(key, str):
                    raise ConfigError("", f"keys must be strings, got {show(key)}")
            return {k: v for k, v in data.items() if v is not None}
        return data


# --- validation, and its errors as one line ---------------------------------------------


@functools.cache
def adapter(kind: Any) -> TypeAdapter:
    return TypeAdapter(kind)


def validate(kind: Any, value: Any, key: str = "") -> Any:
    """``value`` as ``kind`` (a schema type or a ``Document``), or ``ConfigError``
    with ``key`` in front of where inside the value the problem is."""
    try:
        return adapter(kind).validate_python(value)
    except ValidationError as error:
        where, message = first_problem(error, kind)
        raise ConfigError(join_keys(key, where), message) from None


def join_keys(*keys: str) -> str:
    return ".".join(k for k in keys if k).replace(".[", "[")


def first_problem(error: ValidationError, kind: Any) -> tuple[str, str]:
    """(dotted key, message) of the first problem pydantic found."""
    problems = error.errors(include_url=False)
    # An unknown key first: it is most often a misspelling of the key found missing.
    detail = next((p for p in problems if p["type"] == "extra_forbidden"), problems[0])
    loc = list(detail["loc"])
    if loc[-1:] == ["[key]"]:  # a mapping's key, not its value, is wrong
        where = _dotted([part for part in loc[:-2] if not _is_tag(part)])
        return where, f"keys must be strings, got {show(detail.get('input'))}"
    cause = (detail.get("ctx") or {}).get("error")
    where = _dotted([part for part in loc if not _is_tag(part)])
    if isinstance(cause, ConfigError):  # one of ours, raised inside a validator
        return join_keys(where, cause.key), cause.message
    # the field itself, or for an unknown key the mapping it is not a field of
    field = _field_at(kind, loc[:-1] if detail["type"] == "extra_forbidden" else loc)
    return where, _message(detail, field)


TAG_PREFIX = ":"  # the tags of a discriminated union (``Tag(":search")``) never name a key


def _is_tag(part: Any) -> bool:
    return isinstance(part, str) and part.startswith(TAG_PREFIX)


def _dotted(loc: list[Any]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")


def _field_at(kind: Any, loc: list[Any]) -> Any:
    """The annotation (or model) at ``loc`` inside ``kind``, as far as models go."""
    for part in loc:
        if _is_tag(part):
            kind = _tagged(kind, part)
            continue
        if typing.get_origin(kind) is dict:  # any key of a mapping: its value type
            kind = typing.get_args(kind)[1]
            continue
        kind = _model_of(kind)
        if kind is None or not isinstance(part, str) or part not in kind.model_fields:
            return None
        kind = kind.model_fields[part].annotation
    return kind


def _tagged(union: Any, tag: str) -> Any:
    """The member of a discriminated union (``Annotated[A | B, Discriminator]``) tagged ``tag``."""
    members = typing.get_args(typing.get_args(union)[0]) if union is not None else ()
    for member in members:
        if any(getattr(meta, "tag", None) == tag for meta in getattr(member, "__metadata__", ())):
            return typing.get_args(member)[0]
    return None


def _model_of(kind: Any) -> type[BaseModel] | None:
    """The ``Document`` a (possibly optional or annotated) type is, if it is one."""
    for option in (kind, *typing.get_args(kind)):
        if isinstance(option, type) and issubclass(option, BaseModel):
            return option
    return None


def describe(kind: Any) -> str:
    """A short human name for a schema type, for 'missing; expected ...'."""
    model = _model_of(kind)
    if model is not None:
        return model.expected
    origin = typing.get_origin(kind)
    if origin is Literal:
        return "one of " + ", ".join(str(v) for v in typing.get_args(kind))
    if origin in (typing.Union, types.UnionType):  # None is "not given", not a choice
        return " or ".join(describe(a) for a in typing.get_args(kind) if a is not type(None))
    if origin is list:
        return "a list"
    if origin is tuple:
        item = describe(typing.get_args(kind)[0])
        plural = {"an integer": "integers", "a number": "numbers", "a string": "strings"}
        return f"a list of {plural.get(item, item)}"
    if kind is type(None):
        return "null"
    base = typing.get_args(kind)[0] if typing.get_origin(kind) is Annotated else kind
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(
        base, "a value"
    )


_EXPECTED = {
    "int_type": "an integer", "int_parsing": "an integer", "int_from_float": "an integer",
    "float_type": "a number", "float_parsing": "a number",
    "bool_type": "true or false", "bool_parsing": "true or false", "string_type": "a string",
    "list_type": "a list", "tuple_type": "a list", "too_short": "a non-empty list",
}  # fmt: skip
# errors where the value's type is part of what is wrong: "got list [...]"
_TYPED = {"dict_type", "model_type", "model_attributes_type", "list_type", "too_short"}


def _message(detail: dict, field: Any) -> str:
    kind, value = detail["type"], detail.get("input")
    got = show_typed(value) if kind in _TYPED else show(value)
    if kind == "missing":
        return f"missing; expected {describe(field)}"
    if kind == "extra_forbidden":
        parent = _model_of(field)
        if parent is not None and hasattr(parent, "unknown_key"):
            return parent.unknown_key
        known = ", ".join(sorted(parent.model_fields)) if parent else ""
        return f"unknown key; expected one of {known}" if known else "unknown key"
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return f"expected a mapping, got {got}"
    if kind == "too_short" and isinstance(value, dict):
        return f"expected a non-empty mapping, got {got}"
    if kind == "literal_error":
        allowed = detail["ctx"]["expected"].replace(" or ", ", ").replace("'", "")
        return f"expected one of {allowed}, got {got}"
    if kind in _EXPECTED:
        known = describe(field) if field is not None and kind != "too_short" else "a value"
        return f"expected {known if known != 'a value' else _EXPECTED[kind]}, got {got}"
    return detail["msg"][0].lower() + detail["msg"][1:]
