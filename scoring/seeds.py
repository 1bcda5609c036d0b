"""The seeds a benchmark runs over: the one parser of a seed text (``--seeds 0-4``) and the one check of a seed
list (the CLI's, the API's, a worker's). Light on purpose (no numpy at import): the CLI parses its flags before it
loads the simulation."""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from typing import Any

from simulator.errors import HarnessError, shown


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,7"`` or a mix (``"0-2,5"``) -> distinct seeds in the order given; one-line error."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            values = list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise HarnessError(f"--seeds {shown(text)}: expected seeds such as 0-9 or 0,3,7") from None
        if sep and int(hi) < int(lo):
            raise HarnessError(f"--seeds {shown(text)}: range {part[:40]} is empty")
        seeds += values
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise HarnessError(f"--seeds {shown(text)}: seeds must be distinct and >= 0")
    return seeds


def seed_list(seeds: int | str | Iterable[int]) -> list[int]:
    """The seeds of a benchmark: one int, a text of :func:`parse_seeds`, or ints; distinct and >= 0, else a
    one-line :class:`~simulator.errors.HarnessError`."""
    if isinstance(seeds, str):
        return parse_seeds(seeds)
    if _is_int(seeds):
        seeds = [int(seeds)]
    out = list(seeds)
    if not out or not all(_is_int(s) and s >= 0 for s in out) or len(set(out)) != len(out):
        raise HarnessError(f"seeds must be distinct integers >= 0, got {shown(out)}")
    return [int(s) for s in out]


def _is_int(value: Any) -> bool:
    """An int or a numpy integer (numbers.Integral, which numpy's integers register as), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
