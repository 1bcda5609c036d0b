"""The one validator of typed YAML: the checks every typed document or value the project reads goes through (stage
files, controller options and their ``types:``, MC-PILCO's training files).

A :class:`Checker` is made for one document (``where``, e.g. ``"stage file my.yml"``) and one error class; each
check returns the value (normalised: numbers as float, lists as lists) or raises that class with one line,
``{where}: '{key}' {problem}``, the offending value cut before it is formatted (:func:`simulator.errors.shown`).

:func:`coerce` checks one value against a type spec written as text, a ``|`` union of base types and literal
words (a controller YAML's ``types:`` mapping): ``float``, ``int``, ``bool``, ``str``, ``path`` (an existing
file), ``floats`` (a non-empty list of numbers), ``mapping``; any other word is a literal value (``floats|lqr``).

:func:`fill` checks a mapping against a frozen dataclass whose field annotations are the declared types (MC-PILCO's
deployment options and training recipes): ``float`` (an int is taken as a float), ``int``, ``bool``, ``str``,
``Literal[...]``, ``tuple[float, ...]`` / ``tuple[int, ...]`` (a list), ``dict`` (a mapping, as it is), a nested
record dataclass (a mapping), and ``X | None`` (null allowed); unknown, missing or mistyped keys are a one-line
error naming the key and the source. A field's ``metadata["doc"]`` documents it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

from simulator.errors import ConfigError, HarnessError, RecordError, one_line, shown

BASE_TYPES = ("float", "int", "bool", "str", "path", "floats", "mapping")


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool, nor an int too large for a float)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


class Checker:
    """Type checks of one document; every failure raises ``error`` with ``{where}: '{key}' {problem}``."""

    def __init__(self, where: str, error: type[HarnessError] = ConfigError):
        self.where = where
        self.error = error

    def fail(self, key: str, text: str) -> NoReturn:
        raise self.error(one_line(f"{self.where}: '{key}' {text}"))

    def mapping(self, data: Any, key: str, required: Sequence[str], optional: Sequence[str] = ()) -> dict:
        """``data`` as a mapping with every ``required`` key and no key outside ``required`` + ``optional``."""
        if not isinstance(data, dict):
            self.fail(key, f"must be a mapping, got {shown(data)}")
        for k in required:
            if k not in data:
                self.fail(f"{key}.{k}" if key else k, "is missing")
        for k in data:
            if k not in required and k not in optional:
                valid = ", ".join(tuple(required) + tuple(optional))
                self.fail(f"{key}.{k}" if key else str(k), f"is not a key of this section (valid: {valid})")
        return data

    def number(self, value: Any, key: str, low: float | None = None, positive: bool = False,
               integer: bool = False, high: float | None = None) -> float:
        """A finite number (``integer``: a whole one), ``> 0`` with ``positive``, within [``low``, ``high``]."""
        ok = is_number(value)
        if integer and ok and value != int(value):
            ok = False
        if not ok:
            self.fail(key, f"must be {'an integer' if integer else 'a finite number'}, got {shown(value)}")
        if positive and value <= 0:
            self.fail(key, f"must be positive, got {shown(value)}")
        if low is not None and value < low:
            self.fail(key, f"must be >= {low:g}, got {shown(value)}")
        if high is not None and value > high:
            self.fail(key, f"must be at most {high:g}, got {shown(value)}")
        return float(value)

    def numbers(self, value: Any, key: str, n: int, low: float | None = None, positive: bool = False) -> list:
        """A list of ``n`` numbers, each checked as :meth:`number`."""
        if not isinstance(value, (list, tuple)) or len(value) != n:
            self.fail(key, f"must be a list of {n} numbers, got {shown(value)}")
        return [self.number(v, f"{key}[{i}]", low=low, positive=positive) for i, v in enumerate(value)]

    def interval(self, value: Any, key: str, low: float | None = None, positive: bool = False) -> tuple[float, float]:
        """``[lo, hi]`` with ``lo <= hi``, each bound checked as :meth:`number`."""
        lo, hi = self.numbers(value, key, 2, low=low, positive=positive)
        if hi < lo:
            self.fail(key, f"must be [low, high] with low <= high, got {shown(value)}")
        return lo, hi

    def probability(self, value: Any, key: str) -> float:
        """A number in [0, 1]."""
        return self.number(value, key, low=0.0, high=1.0)

    def text(self, value: Any, key: str, choices: Sequence[str] | None = None) -> str:
        """A non-empty string (one of ``choices`` if given)."""
        if not isinstance(value, str) or not value:
            self.fail(key, f"must be a non-empty string, got {shown(value)}")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}, got {shown(value)}")
        return value

    def flag(self, value: Any, key: str) -> bool:
        """true or false."""
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {shown(value)}")
        return value

    def numbers_by_key(self, value: Any, key: str, keys: Sequence[str], what: str = "key") -> dict[str, float]:
        """A mapping of some of ``keys`` (each a ``what``, e.g. a model parameter) to numbers."""
        if not isinstance(value, Mapping):
            self.fail(key, f"must be a mapping of {what} keys, got {shown(value)}")
        for k, v in value.items():
            if k not in keys:
                self.fail(f"{key}.{k}", f"is not a {what} (valid: {' '.join(keys)})")
            self.number(v, f"{key}.{k}")
        return {str(k): float(v) for k, v in value.items()}

    def typed(self, value: Any, key: str, type_spec: str) -> Any:
        """``value`` as ``type_spec`` (:func:`coerce`)."""
        try:
            return coerce(value, type_spec)
        except ConfigError as err:
            self.fail(key, str(err))


def coerce(value: Any, type_spec: str) -> Any:
    """``value`` as ``type_spec`` (module docstring; the first type of the union that takes it), or raise
    :class:`~simulator.errors.ConfigError` (a ``ValueError``) naming what was expected."""
    for kind in (k.strip() for k in type_spec.split("|")):
        if kind not in BASE_TYPES:
            if value == kind:
                return kind
            continue
        if kind == "float" and is_number(value):
            return float(value)
        if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
            return int(value)
        if kind == "bool" and isinstance(value, bool):
            return value
        if kind == "str" and isinstance(value, str):
            return value
        if kind == "path" and isinstance(value, (str, Path)) and str(value):
            path = Path(value).expanduser()
            if not path.is_file():
                raise ConfigError(f"file {shown(str(value))} does not exist")
            return str(path.resolve())
        if kind == "floats" and isinstance(value, (list, tuple)) and value and all(is_number(v) for v in value):
            return [float(v) for v in value]
        if kind == "mapping" and isinstance(value, dict):
            return dict(value)
    raise ConfigError(f"expected {type_spec.replace('|', ' or ')}, got {shown(value)}")


# ------------------------------------------------------------------------------------------------ typed records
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
        raise error(f"{where} must be one of {', '.join(map(str, args))}, got {shown(value)}")
    elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if isinstance(value, (list, tuple)):
            return tuple(check(v, args[0], f"{where}[{i}]", error) for i, v in enumerate(value))
    elif hint is float:
        if is_number(value):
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
    raise error(f"{where} must be {want}, got {shown(value)}")


def to_plain(record: Any) -> Any:
    """A record as JSON-ready values (tuples as lists, nested records as dicts)."""
    if dataclasses.is_dataclass(record):
        return {f.name: to_plain(getattr(record, f.name)) for f in dataclasses.fields(record)}
    if isinstance(record, (list, tuple)):
        return [to_plain(v) for v in record]
    if isinstance(record, dict):
        return {k: to_plain(v) for k, v in record.items()}
    return record
