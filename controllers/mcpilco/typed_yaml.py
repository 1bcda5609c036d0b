"""Typed records from YAML mappings, for MC-PILCO's deployment options and training recipes: a frozen dataclass whose
field annotations are the declared types, filled from a mapping with every key checked (unknown keys, missing keys,
wrong types: a one-line error naming the key and the source).

Types understood: ``float`` (an int is taken as a float), ``int``, ``bool``, ``str``, ``Literal[...]``,
``tuple[float, ...]`` / ``tuple[int, ...]`` (a list), ``dict`` (a mapping, as it is), a nested record dataclass (a
mapping), and ``X | None`` (null allowed). A field's ``metadata["doc"]`` documents it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any

from simulator.errors import (
    RecordError,
)


def fill(cls: type, values: Mapping[str, Any], source: str, error: type[Exception] = RecordError,
         partial: bool = False) -> Any:
    """``cls(**values)`` with every key checked against ``cls``'s annotations; fields missing from ``values`` take
    their default (``partial``: a dict of the given keys is returned instead of a record, nested mappings checked
    as partial too)."""
    if not isinstance(values, Mapping):
        raise error(f"{source}: expected a mapping, got {type(values).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in values if k not in fields]
    if unknown:
        raise error(f"{source}: unknown key {unknown[0]!r} (valid: {', '.join(fields)})")
    out = {name: check(value, hints[name], f"{source}: {name}", error, partial) for name, value in values.items()}
    if partial:
        return out
    missing = [n for n, f in fields.items() if n not in out and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise error(f"{source}: missing key {missing[0]!r}")
    return cls(**out)


def check(value: Any, hint: Any, where: str, error: type[Exception] = RecordError, partial: bool = False) -> Any:
    """``value`` as the type ``hint`` (module docstring), or ``error`` naming ``where``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return check(value, inner[0], where, error, partial)
    elif origin is typing.Literal:
        if value in args and not isinstance(value, bool):
            return value
        raise error(f"{where} must be one of {', '.join(map(str, args))}, got {value!r}")
    elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if isinstance(value, (list, tuple)):
            return tuple(check(v, args[0], f"{where}[{i}]", error) for i, v in enumerate(value))
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            return float(value)
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is bool or hint is str:
        if isinstance(value, hint):
            return value
    elif hint is dict or origin is dict:
        if isinstance(value, Mapping):
            return dict(value)
    elif dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        return fill(hint, value, where, error, partial)
    want = getattr(hint, "__name__", str(hint)).replace("NoneType", "null")
    raise error(f"{where} must be {want}, got {value!r}")


def to_plain(record: Any) -> Any:
    """A record as JSON-ready values (tuples as lists, nested records as dicts)."""
    if dataclasses.is_dataclass(record):
        return {f.name: to_plain(getattr(record, f.name)) for f in dataclasses.fields(record)}
    if isinstance(record, (list, tuple)):
        return [to_plain(v) for v in record]
    if isinstance(record, dict):
        return {k: to_plain(v) for k, v in record.items()}
    return record
