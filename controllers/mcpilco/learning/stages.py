"""How the learning loop (:mod:`.loop`) works on each kind of stage: one strategy per stage, for what differs
between them: where the trials come from and where they start, the model's prior mean, where the particles start,
the cost's absorbing region, which trials the in-model check compares, and the random streams.

Random streams (per training seed): ``SeedSequence(seed)`` spawns four children, the model fits' generator (0),
the trial start states' (1), the v3 hand-over pool's (2) and the exploration's (3); the torch generator (policy
initialisation, particles, dropout) is seeded from ``SeedSequence(seed).generate_state(1)``.

* :class:`V2Stage` (stage v2): the nominal plant, every trial from rest; the particles hang (or follow the particle
  distribution's starts); the in-model check compares the trials whose run reached the top (and the balance head's
  initial policy). The exploration draws from the model fits' generator (as the files of this stage were trained).
* :class:`V3Stage` (stage v3): the nominal plant, the trials and the particles from the start mixture with its pool
  of v3 reset hand-over states; the prior mean is the equations' RK4 (the recipe's ``model.prior_substeps``);
  optionally the deployment's switch region absorbing in the cost; the check compares every trial.
* :class:`HWStage` (stage hw or a user's stage file of that kind): the robot (:class:`simulator.robot.Robot`,
  through :class:`~.data.RobotTrials`) with the recipe's ``robot_budget_s``, its trials' noise from the training
  seed; a random policy only without an initial one; the prior mean is the design model, the only model of the
  robot the learner has.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from controllers.mcpilco.learning.costs import AbsorbingRegion
from controllers.mcpilco.learning.data import RobotTrials, SimulatorTrials
from controllers.mcpilco.learning.selection import CHECK_SEEDS, reached_the_top
from controllers.mcpilco.learning.settings import Recipe
from controllers.mcpilco.learning.starts import (
    GaussianStarts,
    MixtureStarts,
    RandomisedStarts,
    mixture_states,
    reset_pool,
)
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from simulator.errors import HarnessError
from simulator.robot import Robot
from simulator.stage import Stage, StageError, load_stage_of_kind


class Streams:
    """The random streams of one training run (module docstring)."""

    def __init__(self, seed: int):
        ss = np.random.SeedSequence(seed)
        self.model, self.starts, self.pool, self.explore = (np.random.default_rng(s) for s in ss.spawn(4))
        self.torch = torch.Generator().manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] % (2**63)))


class StageStrategy:
    """The v2 behaviour; the other stages override what differs (module docstring). ``stage``: the stage (a name
    or a stage file of the recipe's kind); ``source``: the data source (default: the stage's)."""

    #: draw a random policy from the torch generator first (also where an initial policy then replaces it)
    draws_random_policy = True

    def __init__(self, recipe: Recipe, seed: int, stage: str | Stage | None = None, source: Any = None):
        self.recipe, self.seed = recipe, seed
        self.streams = Streams(seed)
        try:
            self.stage = load_stage_of_kind(stage if stage is not None else recipe.stage, recipe.stage)
        except StageError as err:
            raise HarnessError(f"--stage: {err}") from None
        self.source = source if source is not None else self.make_source()
        self.check_seed = CHECK_SEEDS[recipe.stage]

    def make_source(self) -> Any:
        return SimulatorTrials(self.stage, self.recipe.robot, self.recipe.opt.hold_mode)

    @property
    def explore_rng(self) -> np.random.Generator:
        return self.streams.model

    def model(self) -> SpeedIntegrationModel:
        """The model, its prior mean on the design model the stage gives the learner."""
        return SpeedIntegrationModel(self.source.design, self.recipe.model)

    def particle_starts(self, rand: dict | None, along: np.ndarray | None, x0_var: float) -> Any:
        """Where the particles start: the distribution's starts (``along``: the last trial's states), or hanging."""
        if rand is None:
            return GaussianStarts(x0_var)
        return RandomisedStarts(rand, x0_var, None if along is None else torch.as_tensor(np.asarray(along, float)))

    def region(self) -> AbsorbingRegion | None:
        """The switch region absorbing in the particle cost (recipe ``region_rho_factor``), or None."""
        r = self.recipe
        if r.region_rho_factor is None:
            return None
        return AbsorbingRegion.for_robot(r.robot, r.region_rho_factor, r.region_softness, self.stage.name)

    def source_left(self) -> float:
        """The data source's time left [s] (a robot's budget; inf in simulation)."""
        return float(getattr(self.source, "remaining_s", math.inf))

    def trial_start(self) -> np.ndarray | None:
        """The start state of the next trial (None: the plant at rest)."""
        return None

    def is_check_candidate(self, entry: dict[str, Any]) -> bool:
        """Whether the in-model check compares the trial of this history entry."""
        return reached_the_top(entry)


class V2Stage(StageStrategy):
    """Stage v2 (module docstring)."""


class V3Stage(StageStrategy):
    """Stage v3 (module docstring)."""

    def __init__(self, recipe: Recipe, seed: int, stage: str | Stage | None = None, source: Any = None):
        super().__init__(recipe, seed, stage, source)
        self.pool = torch.as_tensor(reset_pool(recipe.robot, recipe.starts, self.streams.pool, self.stage.name))

    @property
    def explore_rng(self) -> np.random.Generator:
        return self.streams.explore

    def particle_starts(self, rand: dict | None, along: np.ndarray | None, x0_var: float) -> Any:
        if rand is not None:
            raise HarnessError("stage v3 starts its particles from the start mixture, not a particle distribution")
        return MixtureStarts(self.recipe.starts, self.pool, x0_var)

    def trial_start(self) -> np.ndarray:
        gen = torch.Generator().manual_seed(int(self.streams.starts.integers(2**62)))
        return mixture_states(self.recipe.starts, self.pool, 1, self.recipe.opt.x0_var, gen)[0].numpy()

    def is_check_candidate(self, entry: dict[str, Any]) -> bool:
        return True


class HWStage(StageStrategy):
    """Stage hw (module docstring)."""

    draws_random_policy = False

    def make_source(self) -> Any:
        return RobotTrials(Robot(self.stage, self.recipe.robot, budget_s=self.recipe.robot_budget_s,
                                 control_dt=self.recipe.model.Ts, seed=self.seed))


STAGES = {"v2": V2Stage, "v3": V3Stage, "hw": HWStage}


def strategy(recipe: Recipe, seed: int, stage: str | Stage | None = None, source: Any = None) -> StageStrategy:
    """The strategy of ``recipe``'s kind of stage."""
    return STAGES[recipe.stage](recipe, seed, stage, source)

