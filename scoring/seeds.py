"""The seeds a benchmark runs over: the one parser of a seed text (``--seeds 0-4``) and the one check of a seed
list (the CLI's, the API's, a worker's). Light on purpose (no numpy at import): the CLI parses its flags before it
loads the simulation."""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Iterable
from typing import Any

from simulator.errors import HarnessError, shown

MAX_SEEDS = 1000  # the most seeds of one benchmark (each its own 512 stochastic runs)
MAX_SEED = 2**63 - 1  # the largest seed (numpy's SeedSequence takes any non-negative int; the CSV column an int64)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,7"`` or a mix (``"0-2,5"``) -> distinct seeds in the order given; one-line error."""
    seeds: list[int] = []
    text = str(text)
    if len(text) > 10_000:
        raise HarnessError(f"--seeds: a text of {len(text)} characters (at most {MAX_SEEDS} seeds)")
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise HarnessError(f"--seeds {shown(text)}: expected seeds such as 0-9 or 0,3,7") from None
        if b < a:
            raise HarnessError(f"--seeds {shown(text)}: range {part[:40]} is empty")
        if b - a + 1 + len(seeds) > MAX_SEEDS or b > MAX_SEED:
            raise HarnessError(f"--seeds {shown(text)}: more than {MAX_SEEDS} seeds, or a seed above {MAX_SEED}")
        seeds += range(a, b + 1)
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
    try:
        out = list(itertools.islice(seeds, MAX_SEEDS + 1))
    except TypeError:
        raise HarnessError(f"seeds must be an int, a text such as 0-4 or a list of ints, got {shown(seeds)}") from None
    if len(out) > MAX_SEEDS or any(_is_int(s) and s > MAX_SEED for s in out):
        raise HarnessError(f"seeds: more than {MAX_SEEDS} seeds, or a seed above {MAX_SEED}")
    if not out or not all(_is_int(s) and s >= 0 for s in out) or len(set(out)) != len(out):
        raise HarnessError(f"seeds must be distinct integers >= 0, got {shown(out)}")
    return [int(s) for s in out]


def _is_int(value: Any) -> bool:
    """An int or a numpy integer (numbers.Integral, which numpy's integers register as), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
