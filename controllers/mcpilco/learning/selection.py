"""Which trial's policy a training run keeps (a recipe's ``choice``), decided without the scored benchmark:

* ``real_cost``: the trial whose run on the plant had the lowest saturated cost (the report recipe);
* ``model_check``: every candidate policy rolled out in the model learnt from all data, from the same particles of a
  fixed generator (:data:`CHECK_SEEDS`, not a benchmark stream), no interaction; the lowest mean cost is kept.

There is no choice by simulated runs on the true plant: on a robot (stage hw, a user's stage file) that would be
robot time its clock does not count (the issue-29 rule); the in-model check runs on the learnt model alone.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from controllers.mcpilco.learning.costs import saturated_cost
from controllers.mcpilco.learning.optimise import OptConfig
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy

#: the generator seed of the in-model check per stage kind
CHECK_SEEDS = {"v2": 900_009, "v3": 900_019, "hw": 900_009}


def by_real_cost(history: Sequence[dict[str, Any]]) -> int:
    """The trial (its number) with the lowest ``real_cost`` among the history's trials (the first of equals)."""
    best: tuple[float, int] | None = None
    for entry in history:
        if entry["trial"] >= 1 and (best is None or entry["real_cost"] < best[0]):
            best = (entry["real_cost"], entry["trial"])
    assert best is not None
    return best[1]


def model_check(model: SpeedIntegrationModel, candidates: Sequence[tuple[int, dict[str, np.ndarray], dict]],
                starts: Any, opt: OptConfig, check_particles: int, u_max: float, seed: int,
                rand: dict | None, region: Any, log: Callable[[str], None]) -> tuple[float, int] | None:
    """The candidate (trial number, arrays, its history entry) with the lowest in-model cost: each rolled out with
    ``check_particles`` particles of ``starts`` from ``torch.Generator().manual_seed(seed)``, no dropout, eager;
    writes ``model_check_cost`` into the entries. Returns (cost, trial) or None without candidates.

    A particle that diverges in the model (a non-finite state: the GP mean far from its data, or a randomised plant)
    makes that candidate's mean cost NaN, and every comparison with NaN is false, so the first candidate would be
    kept whatever the others do. Where the saturated cost is the whole cost (no score terms, no absorbing region),
    such a candidate's cost is then the saturated cost with a diverged particle at the cost's maximum, 1, from its
    first non-finite state on (:func:`diverged_cost`); otherwise only finite costs are compared (None if none)."""
    check = dataclasses.replace(opt, n_particles=check_particles, compile=False)
    plain = region is None and (rand is None or not any(rand["cost"].values()))
    best: tuple[float, int] | None = None
    for k, arrays, entry in candidates:
        pol = TorchPolicy.from_arrays(arrays, u_max)
        with torch.no_grad():
            J, states = rollout_cost(model, pol, starts, check, torch.Generator().manual_seed(seed), 0.0, rand,
                                     region, return_states=True)
        cost, note = float(J), ""
        if not math.isfinite(cost) and plain and states is not None:
            cost, n_bad = diverged_cost(states, opt.cost_lc)
            note = f" ({n_bad} of {states.shape[1]} particles diverged, at cost 1)"
        entry["model_check_cost"] = cost
        log(f"in-model check, trial {k}: particle cost {cost:.2f}{note}")
        if math.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, k)
    return best


def diverged_cost(states: torch.Tensor, lc: float) -> tuple[float, int]:
    """The saturated cost summed over the steps of the particles' mean, states [H, N, 4], a particle costing 1 from
    its first non-finite state on; and how many particles diverged."""
    H, N, _ = states.shape
    c = saturated_cost(states.reshape(H * N, 4), lc).reshape(H, N)
    bad = torch.cummax((~torch.isfinite(states).all(-1)).to(torch.int8), 0).values.bool()
    c = torch.where(bad, torch.ones_like(c), c)
    return float(c.mean(1).sum()), int(bad[-1].sum())


def reached_the_top(entry: dict[str, Any]) -> bool:
    """Whether a trial's run got the end effector above 0.9 (l1 + l2) (a swing-up candidate of stage v2)."""
    return math.isfinite(entry["t_up"])
