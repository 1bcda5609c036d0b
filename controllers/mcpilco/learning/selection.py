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

from controllers.mcpilco.learning.optimise import OptConfig
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy

#: the generator seed of the in-model check per stage kind
CHECK_SEEDS = {"v2": 900_009, "v3": 900_019, "hw": 900_009}
#: draws of the in-model check before it compares only the finite costs
CHECK_REDRAWS = 5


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

    All candidates are compared on the same particles: where a particle of that draw diverges in the model for one
    of them (a non-finite cost, which would make every comparison false and keep the first candidate), the next
    seed's draw is taken for all, up to :data:`CHECK_REDRAWS` draws; then only the finite costs are compared (None
    if there is none)."""
    check = dataclasses.replace(opt, n_particles=check_particles, compile=False)
    costs: list[float] = []
    for draw in range(CHECK_REDRAWS):
        costs = []
        for k, arrays, _entry in candidates:
            pol = TorchPolicy.from_arrays(arrays, u_max)
            with torch.no_grad():
                J, _ = rollout_cost(model, pol, starts, check, torch.Generator().manual_seed(seed + draw), 0.0, rand,
                                    region)
            costs.append(float(J))
            log(f"in-model check, trial {k}: particle cost {float(J):.2f}" + (f" (draw {draw + 1})" if draw else ""))
        if all(math.isfinite(J) for J in costs):
            break
    best: tuple[float, int] | None = None
    for (k, _arrays, entry), J in zip(candidates, costs, strict=True):
        entry["model_check_cost"] = J
        if math.isfinite(J) and (best is None or J < best[0]):
            best = (J, k)
    return best


def reached_the_top(entry: dict[str, Any]) -> bool:
    """Whether a trial's run got the end effector above 0.9 (l1 + l2) (a swing-up candidate of stage v2)."""
    return math.isfinite(entry["t_up"])
