"""The one loader of every YAML text the project reads: the packaged stage, model and controller files, users'
stage files, parameter files (``--params``), controller options (``--set KEY=VALUE``) and the leaderboard's
published tables.

:func:`load_yaml` reads what ``yaml.safe_load`` reads (its safe constructors, so the same objects, types included;
parsed by libyaml where PyYAML has it, several times faster, which every process of a benchmark pays at start-up),
and refuses two things ``safe_load`` lets through:

* **a repeated key** in a mapping (``safe_load`` keeps the last one without a word, so an edit above a forgotten
  duplicate changes nothing);
* **an alias** (``*name``, standing for a value anchored with ``&name``): a few hundred bytes of nested aliases
  stand for billions of values (the "billion laughs"), and nothing the project reads needs one. An alias is
  refused the first time the value it names is used again, before anything is expanded, so a hostile text costs
  what parsing its bytes costs.

Every failure is a :class:`~simulator.errors.YAMLInputError` whose message is one line (the problem, line and
column), never the value itself; the caller adds the file's name with its own error class.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import yaml
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode

from simulator.errors import YAMLInputError, one_line, shown

_BASE: Any = getattr(yaml, "CSafeLoader", None) or yaml.SafeLoader


class _StrictLoader(_BASE):
    """``safe_load``'s loader (libyaml's parser where available) that refuses repeated keys and aliases."""

    def construct_object(self, node: Any, deep: bool = False) -> Any:
        # the composer hands an alias over as the anchored node itself: a node met a second time is an alias
        if node in self.constructed_objects or node in self.recursive_objects:
            raise ConstructorError(None, None, "aliases are not allowed (write the value out): an alias (*name) "
                                   "repeats the value anchored", node.start_mark)
        return super().construct_object(node, deep)

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        if not isinstance(node, MappingNode):
            raise ConstructorError(None, None, f"expected a mapping node, but found {node.id}", node.start_mark)
        self.flatten_mapping(node)
        mapping: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, Hashable):
                raise ConstructorError("while constructing a mapping", node.start_mark, "found an unhashable key",
                                       key_node.start_mark)
            if key in mapping:
                raise ConstructorError(None, None, f"repeated key {shown(key, 40)}", key_node.start_mark)
            mapping[key] = self.construct_object(value_node, deep=deep)
        return mapping


def _message(err: yaml.YAMLError) -> str:
    """One line for a PyYAML error: its context and problem, and where (line and column, from 1)."""
    if isinstance(err, yaml.MarkedYAMLError):
        text = ", ".join(p for p in (err.context, err.problem) if p) or "invalid yaml"
        mark = err.problem_mark or err.context_mark
        if mark is not None:
            text += f" at line {mark.line + 1}, column {mark.column + 1}"
        return one_line(text)
    lines = str(err).splitlines()
    return one_line(lines[0] if lines else "invalid yaml")


def load_yaml(text: str | bytes, packaged: str | None = None) -> Any:
    """The objects of the YAML document ``text`` (module docstring): as ``yaml.safe_load`` reads them, with
    repeated keys and aliases refused, shipped files (``packaged``: the path, for the callers' messages) included.
    Raises :class:`~simulator.errors.YAMLInputError` (one line)."""
    loader = _StrictLoader
    try:
        return yaml.load(text, Loader=loader)  # a safe loader: SafeConstructor's constructors only
    except yaml.YAMLError as err:
        raise YAMLInputError(_message(err)) from None
    except (ValueError, OverflowError, RecursionError) as err:  # a constructor's own check (a date of month 13)
        raise YAMLInputError(f"a value cannot be read ({type(err).__name__}: {one_line(str(err))[:80]})") from None
