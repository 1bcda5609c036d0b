"""Shorthands of the MC-PILCO tests: a rollout and a policy optimisation from the hanging particles or a particle
distribution's starts, and a trial on the stage-v2 plant."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import yaml

from controllers.mcpilco.learning.data import SimulatorTrials, Trial
from controllers.mcpilco.learning.optimise import OptConfig, optimise_policy
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.learning.starts import GaussianStarts, RandomisedStarts
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy


def starts(cfg: OptConfig, rand: dict | None = None, along=None, x0=(0.0, 0.0, 0.0, 0.0)):
    """The particles' starts of the loop: about ``x0`` (hanging), or the distribution's (``along``: states of a
    trial)."""
    if rand is None:
        return GaussianStarts(cfg.x0_var, x0)
    return RandomisedStarts(rand, cfg.x0_var, None if along is None else torch.as_tensor(np.asarray(along, float)))


def rollout(model: SpeedIntegrationModel, pol: TorchPolicy, cfg: OptConfig, gen: torch.Generator, p_drop: float,
            rand: dict | None = None, along=None, return_states: bool = False, region=None):
    return rollout_cost(model, pol, starts(cfg, rand, along), cfg, gen, p_drop, rand, region, return_states)


def optimise(model: SpeedIntegrationModel, pol: TorchPolicy, cfg: OptConfig, gen: torch.Generator, progress=None,
             rand: dict | None = None, along=None, x0=(0.0, 0.0, 0.0, 0.0)) -> dict:
    s = starts(cfg, rand, along, x0)
    return optimise_policy(pol, lambda p, g, d: rollout_cost(model, p, s, cfg, g, d, rand)[0], cfg, gen, progress)


def particles_file(folder: Path, rand: dict) -> str:
    """A particle distribution written as a recipe's ``randomise`` file (its key order kept: the draws follow it)."""
    path = Path(folder) / "particles.yml"
    path.write_text(yaml.safe_dump(rand, sort_keys=False))
    return str(path)


def run_trial(fn, robot: str, seconds: float, hold_mode: str = "zoh") -> Trial:
    """``fn`` on the stage-v2 plant of ``robot`` for ``seconds`` from rest."""
    return SimulatorTrials("v2", robot, hold_mode).run(fn, seconds)
