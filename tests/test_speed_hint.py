"""The speed hint: a plain (per-run) controller whose benchmark will take more than about 30 s gets one line
pointing to the batch interface; a batch controller, or a fast one, gets none. Real evaluations on a small stage
with the threshold lowered to 0 s (the estimate itself is checked on its own)."""

from __future__ import annotations

import numpy as np
import pytest

import scoring
from scoring import api
from scoring.api import SLOW_S, plain_controller, speed_hint
from tests.small_stage import small_stage_file


@pytest.fixture
def small(tmp_path, monkeypatch):
    monkeypatch.setattr(api, "SLOW_S", 0.0)
    return str(small_stage_file(tmp_path, reps=2, profiles=2))


class SlowPlain:
    """A per-run controller (no batch methods)."""

    def get_control(self, t, x):
        return np.zeros(2)


class Batch:
    def reset_batch(self, n):
        pass

    def get_control_batch(self, t, X):
        return np.zeros((len(X), 2))


def test_plain_slow_controller_gets_one_hint_line(small):
    lines: list[str] = []
    ev = scoring.evaluate(SlowPlain(), "pendubot", stage=small, criteria="performance", progress=False,
                          notice=lines.append)
    assert not lines  # no robustness runs: nothing to estimate
    ev = scoring.evaluate(SlowPlain(), "pendubot", stage=small, jobs=1, progress=False, notice=lines.append)
    hints = [ln for ln in lines if ln.startswith("hint:")]
    assert len(hints) == 1 and "get_control_batch" in hints[0] and "docs/controllers.md" in hints[0], lines
    assert ev.robustness is not None


def test_batch_and_fast_controllers_get_none(small):
    lines: list[str] = []
    scoring.evaluate(Batch(), "pendubot", stage=small, jobs=1, progress=False, notice=lines.append)
    assert not [ln for ln in lines if ln.startswith("hint:")]


def test_the_estimate():
    assert speed_hint("x", Batch(), 10.0, 722, 1) is None  # batched: never
    assert speed_hint("x", SlowPlain(), SLOW_S / 800, 722, 1) is None  # plain but fast
    assert "about 72 s" in speed_hint("x", SlowPlain(), 0.1, 722, 1)


def test_a_file_without_batch_methods_is_plain(tmp_path):
    plain = tmp_path / "plain.py"
    plain.write_text("class C:\n    def get_control(self, t, x):\n        return [0.0, 0.0]\nCONTROLLER = C()\n")
    assert plain_controller(f"{plain}:CONTROLLER", None)
    assert not plain_controller("tests/fixtures/zero_batch.py:CONTROLLER", None)
    assert not plain_controller("tvlqr", None)
