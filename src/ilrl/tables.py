"""Settings tables: one strict pydantic schema per table of a ``--config`` file.

A :class:`Table` is a frozen pydantic model in strict mode: no coercion
(``"2"`` is not a number, ``true`` is not a number, ``2.0`` is not an
integer; an integer is accepted where a float is expected), no unknown keys,
no NaN or infinity, and every field has a default and, where it is a
quantity, a range. The core's ``[learner]`` table and each task plugin's
``[env]`` table are tables; :func:`problems` turns pydantic's errors into one
line per problem that names the table and the key, says what was expected,
and suggests the closest valid name for a misspelt one.

Example:
    >>> from pydantic import Field
    >>> class Env(Table):
    ...     height: float = Field(0.1, gt=0, le=0.3, description="metres")
    >>> Env.model_validate({"height": 2})  # doctest: +SKIP
    pydantic_core.ValidationError: ...
    >>> problems(exc, "env")  # doctest: +SKIP
    ['[env] height: must be in (0, 0.3], got 2']
"""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, ClassVar, get_args

from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

__all__ = ["Point", "Table", "closest", "describe", "from_toml", "problems", "to_toml"]


class Table(BaseModel):
    """A table of settings: strict, frozen, every key known (see the module docs).

    A table may name keys that an older ilrl had, in ``removed_keys`` (key: what
    to write instead), so that an old file gets a line that says so.
    """

    removed_keys: ClassVar[dict[str, str]] = {}

    model_config = ConfigDict(
        strict=True, extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True
    )


def _as_tuple(value: Any) -> Any:
    # TOML and JSON have arrays, not tuples: the container's type is not a value.
    return tuple(value) if isinstance(value, list) else value


def Point(low: float = 0.0, high: float = 1.0, *, low_open: bool = False) -> Any:
    """The type of a pair of numbers in a range; a TOML array like ``[0.5, 0.5]``.

    Name the pair's components with ``Field(json_schema_extra={"components": ...})``
    (default ``("x", "y")``) so that a message says which one is wrong.
    """
    bound = Field(gt=low, le=high) if low_open else Field(ge=low, le=high)
    item = Annotated[float, bound]
    return Annotated[tuple[item, item], BeforeValidator(_as_tuple)]


#: The most characters of a value a message quotes.
_SHOWN = 60


def _short(text: str) -> str:
    """``text`` cut to a message's length, saying how long it was."""
    if len(text) <= _SHOWN:
        return text
    return f"{text[: _SHOWN - 10]}...{text[-5:]} ({len(text)} characters)"


def _shown(value: object) -> str:
    """A number as a message shows it: an integer in full, a float in its short form."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return _short(str(value))
    if isinstance(value, float):
        return f"{value:g}"
    return _short(repr(value))


def describe(value: object) -> str:
    """A value as a message shows it: its repr and, where it helps, its type."""
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"the string {_short(repr(value))}"
    if isinstance(value, Mapping):
        return "a table"
    return f"{_short(repr(value))} ({type(value).__name__})"


def closest(name: str, valid: Sequence[str]) -> str | None:
    """The valid name a misspelt ``name`` most likely meant, if any."""
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    if close:
        return close[0]
    # Abbreviations and long forms: "environment" for "env", "learn" for "learner".
    lowered = name.lower()
    prefixed = [v for v in valid if lowered.startswith(v) or v.startswith(lowered)]
    return prefixed[0] if len(prefixed) == 1 and len(lowered) >= 3 else None


def _bounds(metadata: Sequence[Any]) -> tuple[float | None, bool, float | None, bool]:
    low = high = None
    low_open = high_open = False
    for item in metadata:
        if isinstance(item, Gt):
            low, low_open = item.gt, True
        elif isinstance(item, Ge):
            low, low_open = item.ge, False
        elif isinstance(item, Lt):
            high, high_open = item.lt, True
        elif isinstance(item, Le):
            high, high_open = item.le, False
    return low, low_open, high, high_open


def _range(metadata: Sequence[Any], integer: bool) -> str:
    low, low_open, high, high_open = _bounds(metadata)
    if integer and low is not None and high is not None:
        return f"an integer in {int(low) + low_open}..{int(high) - high_open}"
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'an integer ' if integer else ''}{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return "valid"


def _field(model: type[BaseModel], loc: Sequence[Any]) -> tuple[Any, type[BaseModel], str]:
    """The field info at ``loc`` (nested tables followed), its model, and its key."""
    current: type[BaseModel] = model
    for i, key in enumerate(loc):
        info = current.model_fields.get(str(key))
        if info is None:
            return None, current, str(key)
        annotation = info.annotation
        if i < len(loc) - 1 and isinstance(annotation, type) and issubclass(annotation, BaseModel):
            current = annotation
            continue
        return info, current, str(key)
    return None, current, ""


def _components(info: Any) -> tuple[str, ...]:
    extra = getattr(info, "json_schema_extra", None) or {}
    return tuple(extra.get("components", ("x", "y")))


def _message(model: type[BaseModel], error: Mapping[str, Any]) -> tuple[list[Any], str]:
    """The key path and the message of one pydantic error."""
    loc = [part for part in error["loc"] if not isinstance(part, str) or part]
    kind, value, ctx = error["type"], error.get("input"), error.get("ctx") or {}
    info, owner, key = _field(model, [p for p in loc if isinstance(p, str)])
    item = next((p for p in loc if isinstance(p, int)), None)
    integer = kind.startswith("int") or (info is not None and info.annotation is int)
    if item is not None and info is not None:
        # A component of a point: say which, and report it at the point's key.
        if kind == "missing":
            got = list(value) if isinstance(value, (list, tuple)) else value
            names = ", ".join(_components(info))
            return loc[:-1], f"expected ({names}), two numbers, got {len(got)}: {_short(repr(got))}"
        inner_loc, inner = _message(model, {**error, "loc": tuple(loc[:-1])})
        if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            inner = f"must be {_range(_item_metadata(info), False)}, got {_shown(value)}"
        return inner_loc, f"{_components(info)[item]}: {inner}"
    if kind == "extra_forbidden":
        removed = getattr(owner, "removed_keys", {}).get(key)
        if removed:
            return loc[:-1], f"{key!r} is not a setting of this ilrl: {removed}"
        valid = list(owner.model_fields)
        nested = [k for k, f in owner.model_fields.items() if _is_table(f.annotation)]
        close = closest(key, valid)
        hint = f" (did you mean {close!r}?)" if close else ""
        tables = f"; tables: {', '.join(nested)}" if nested else ""
        plain = ", ".join(k for k in valid if k not in nested)
        return loc[:-1], f"unknown key {_short(repr(key))}{hint}; valid keys: {plain}{tables}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return loc, f"expected a table of settings, got {describe(value)}"
    if kind == "float_type" or (kind == "float_parsing"):
        hint = "; write a number without quotes" if isinstance(value, str) else ""
        return loc, f"expected a number, got {describe(value)}{hint}"
    if kind == "finite_number":
        return loc, f"expected a finite number, got {_shown(value)}"
    if kind == "int_type" or kind == "int_from_float":
        hint = ""
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            hint = f"; write {int(value)}"
        elif isinstance(value, str):
            hint = "; write an integer without quotes"
        return loc, f"expected an integer, got {describe(value)}{hint}"
    if kind == "bool_type":
        return loc, f"expected true or false, got {describe(value)}"
    if kind == "string_type":
        return loc, f"expected a string, got {describe(value)}"
    if kind == "literal_error":
        return loc, f"expected one of {ctx.get('expected', '?')}, got {describe(value)}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        metadata = getattr(info, "metadata", []) if info is not None else []
        return loc, f"must be {_range(metadata, integer)}, got {_shown(value)}"
    if kind in ("tuple_type", "too_short", "too_long"):
        names = ", ".join(_components(info)) if info is not None else "x, y"
        if kind == "tuple_type":
            return loc, (f"expected ({names}), two numbers like [0.5, 0.5], got {describe(value)}")
        got = list(value) if isinstance(value, (list, tuple)) else value
        n = len(got) if isinstance(got, list) else "?"
        return loc, f"expected ({names}), two numbers, got {n}: {_short(repr(got))}"
    if kind == "value_error":
        return loc, str(ctx.get("error", error["msg"]))
    return loc, str(error["msg"])


def _item_metadata(info: Any) -> list[Any]:
    """The bounds on the items of a :func:`Point` field."""
    args = get_args(info.annotation)
    out: list[Any] = []
    for meta in getattr(args[0], "__metadata__", ()) if args else ():
        out += list(getattr(meta, "metadata", [meta]))
    return out


def _is_table(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def problems(error: ValidationError, table: str, model: type[BaseModel]) -> list[str]:
    """One line per problem of a table's :class:`~pydantic.ValidationError`.

    Args:
        error: What validating the table raised.
        table: The table's name, e.g. ``"env"`` or ``"learner"``.
        model: The table's schema.

    Returns:
        Lines like ``"[learner] theta: must be > 0, got 0"``; a nested
        table's key reads ``"[learner.evidence] confidence: ..."``.
    """
    lines = []
    for e in error.errors(include_url=False):
        loc, message = _message(model, e)
        keys = [str(p) for p in loc if isinstance(p, str)]
        nested = [k for k in keys[:-1]]
        name = ".".join([table, *nested])
        key = keys[-1] if keys else ""
        if e["type"] == "extra_forbidden":
            name, key = ".".join([table, *keys]), ""
        if key:
            lines.append(f"[{name}] {key}: {message}")
        else:
            lines.append(f"[{name}] {message}")
    return lines


def _toml_value(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a basic TOML string
    if isinstance(value, (int, float)):
        return repr(value)  # exact for float and int, and valid TOML for both
    raise TypeError(f"{describe(value)} cannot be written in TOML")


def to_toml(tables: Mapping[str, Mapping[str, Any]]) -> str:
    """Tables (``model_dump(mode="json")`` of each, by name) as the text of a TOML file.

    Floats are written in their shortest exact form, so that reading the text
    back gives the same numbers; a nested mapping becomes a sub-table
    ``[name.key]``. A key whose value is ``None`` is left out, with a comment
    that says so: TOML has no null, and a table that allows ``None`` must give
    it back when the key is absent (a preset does, see
    :class:`~ilrl.learner.LearnerSettings`).

    Raises:
        TypeError: For a value TOML cannot hold (named by its table and key).
    """

    def table(name: str, data: Mapping[str, Any]) -> list[str]:
        lines = ["", f"[{name}]"]
        for key, value in data.items():
            if isinstance(value, Mapping):
                continue
            if value is None:
                lines.append(f"# {key}: none")
                continue
            try:
                lines.append(f"{key} = {_toml_value(value)}")
            except TypeError as exc:
                raise TypeError(f"[{name}] {key}: {exc}") from None
        for key, value in data.items():
            if isinstance(value, Mapping):
                lines += table(f"{name}.{key}", value)
        return lines

    lines: list[str] = []
    for name, data in tables.items():
        lines += table(name, data)
    return "\n".join(lines[1:]) + "\n"


def from_toml(text: str) -> dict[str, Any]:
    """The tables of a TOML file's text (Python's ``tomllib``, or ``tomli`` on Python 3.10).

    Raises:
        ModuleNotFoundError: On Python 3.10 without ``tomli``, saying what to install.
        ValueError: If the text is not valid TOML (``tomllib.TOMLDecodeError``).
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise ModuleNotFoundError(
                "reading TOML on Python 3.10 needs the 'tomli' package: pip install tomli "
                "(Python 3.11 and later read TOML themselves)"
            ) from None
    return tomllib.loads(text)
