"""The in-model check (controllers.mcpilco.learning.selection.model_check): all candidates on the same particles,
a draw where one diverges (a non-finite cost) redrawn for all, only finite costs compared."""

from __future__ import annotations

import math

import pytest
import torch

from controllers.mcpilco.learning import selection
from controllers.mcpilco.learning.settings import base_opt


class _Policy:
    def __init__(self, arrays: dict) -> None:
        self.name = arrays["name"]


@pytest.fixture
def check(monkeypatch):
    """model_check with a fake rollout: candidate name -> {draw seed -> cost}; the seeds it was called with."""
    calls: list[tuple[str, int]] = []

    def run(table: dict[str, dict[int, float]], seed: int = 100):
        def fake_rollout(model, pol, starts, cfg, gen, p_drop, rand, region):
            draw = int(gen.initial_seed()) - seed
            calls.append((pol.name, draw))
            return torch.tensor(table[pol.name].get(draw, 1.0 + draw)), None

        monkeypatch.setattr(selection, "rollout_cost", fake_rollout)
        monkeypatch.setattr(selection.TorchPolicy, "from_arrays", staticmethod(lambda arrays, u: _Policy(arrays)))
        cands = [(k, {"name": name}, {}) for k, name in enumerate(table, 1)]
        best = selection.model_check(None, cands, None, base_opt(), 10, 1.0, seed, None, None, lambda s: None)
        return best, [e for _, _, e in cands]

    return run, calls


def test_finite_costs_are_compared_on_the_first_draw(check):
    run, calls = check
    best, entries = run({"a": {0: 5.0}, "b": {0: 3.0}, "c": {0: 4.0}})
    assert best == (3.0, 2) and [e["model_check_cost"] for e in entries] == [5.0, 3.0, 4.0]
    assert calls == [("a", 0), ("b", 0), ("c", 0)]


def test_a_diverging_draw_is_redrawn_for_every_candidate(check):
    run, calls = check
    best, entries = run({"a": {0: 5.0, 1: 9.0}, "b": {0: math.nan, 1: 2.0}, "c": {0: 1.0, 1: 4.0}})
    assert best == (2.0, 2) and [e["model_check_cost"] for e in entries] == [9.0, 2.0, 4.0]
    assert [d for _, d in calls] == [0, 0, 0, 1, 1, 1]


def test_only_finite_costs_count_when_every_draw_diverges(check):
    run, calls = check
    nan = dict.fromkeys(range(selection.CHECK_REDRAWS), math.nan)
    best, entries = run({"a": nan, "b": {d: 7.0 for d in range(selection.CHECK_REDRAWS)}})
    assert best == (7.0, 2) and math.isnan(entries[0]["model_check_cost"])
    assert len(calls) == 2 * selection.CHECK_REDRAWS
    best, _ = run({"a": nan, "b": dict.fromkeys(range(selection.CHECK_REDRAWS), math.inf)})
    assert best is None
