"""The in-model check (controllers.mcpilco.learning.selection.model_check) with particles that diverge in the
model, and where the particles start along the last trial (learning.loop.Data)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from controllers.mcpilco.learning import selection
from controllers.mcpilco.learning.costs import saturated_cost
from controllers.mcpilco.learning.settings import base_opt


class _Policy:
    def __init__(self, arrays: dict) -> None:
        self.name = arrays["name"]


def _states(offset: float, diverge_at: int | None = None, H: int = 5, N: int = 4) -> torch.Tensor:
    """[H, N, 4] states offset from the goal; particle 0 non-finite from step ``diverge_at`` on."""
    x = torch.zeros(H, N, 4, dtype=torch.float64)
    x[:, :, 0] = math.pi + offset * torch.linspace(0.5, 1.5, N, dtype=torch.float64)
    if diverge_at is not None:
        x[diverge_at:, 0, 2] = math.nan
    return x


@pytest.fixture
def check(monkeypatch):
    """model_check with a fake rollout: candidate name -> its states; J is the saturated cost as the rollout sums
    it (NaN where a state is)."""

    def run(table: dict[str, torch.Tensor], rand: dict | None = None):
        def fake_rollout(model, pol, starts, cfg, gen, p_drop, rand, region, return_states=False):
            x = table[pol.name]
            J = sum(saturated_cost(x[t], cfg.cost_lc).mean() for t in range(x.shape[0]))
            J = J + (x[..., 2].sum() * 0.0)  # NaN where a state is
            return J, (x if return_states else None)

        monkeypatch.setattr(selection, "rollout_cost", fake_rollout)
        monkeypatch.setattr(selection.TorchPolicy, "from_arrays", staticmethod(lambda arrays, u: _Policy(arrays)))
        cands = [(k, {"name": name}, {}) for k, name in enumerate(table, 1)]
        best = selection.model_check(None, cands, None, base_opt(), 4, 1.0, 100, rand, None, lambda s: None)
        return best, [e["model_check_cost"] for _, _, e in cands]

    return run


def test_finite_costs_are_the_rollouts_sums():
    x = _states(0.4)
    want = float(sum(saturated_cost(x[t], 3.0).mean() for t in range(x.shape[0])))
    assert selection.diverged_cost(x, 3.0) == (pytest.approx(want, rel=1e-12), 0)


def test_a_diverged_particle_costs_one_from_its_first_non_finite_state(check):
    best, costs = check({"a": _states(0.3), "b": _states(0.1, diverge_at=3), "c": _states(0.2)})
    x = _states(0.1)
    c = torch.stack([saturated_cost(x[t], 3.0) for t in range(5)])
    c[3:, 0] = 1.0
    assert costs[1] == pytest.approx(float(c.mean(1).sum()), rel=1e-12) and all(map(math.isfinite, costs))
    assert best == (min(costs), [1, 2, 3][costs.index(min(costs))])
    # one diverged particle of four costs more than the steps it had left: b, close to the goal, now loses to c
    assert costs[1] > costs[2] and best[1] == 3


def test_with_score_terms_only_finite_costs_are_compared(check):
    rand = {"cost": {"velocity": 1.0}}
    best, costs = check({"a": _states(0.1, diverge_at=1), "b": _states(0.3)}, rand)
    assert math.isnan(costs[0]) and best == (costs[1], 2)
    best, _ = check({"a": _states(0.1, diverge_at=1)}, rand)
    assert best is None


def test_the_particles_start_along_the_policys_part_of_the_last_trial():
    """Data.last_states: the states before the trial's switch to the stabiliser (all of them without a switch)."""
    from controllers.mcpilco.learning.loop import Data, policy_steps

    class Switched:
        on_steps = (0, 0, 0, 1, 1)

    X = np.arange(24.0).reshape(6, 4)
    data = Data()
    data.add((X[:5], np.zeros(5), X[1:]), policy_steps(Switched()))
    assert policy_steps(Switched()) == 3 and np.array_equal(data.last_states(), X[:3])
    data.add((X[:5], np.zeros(5), X[1:]), policy_steps(lambda x: x))  # a plain policy: no switch
    assert data.policy_steps is None and np.array_equal(data.last_states(), X[:5])
