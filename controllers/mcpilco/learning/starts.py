"""Where MC-PILCO's particles start (the start-state strategy of a recipe), each drawn first from the rollout's
generator:

* :class:`GaussianStarts`: the report's p(x0) = N(0, x0_var I) (stage v2 and hw from rest);
* :class:`RandomisedStarts`: those, with fractions replaced by states near the top and along the last real trial
  (a particle distribution's ``starts``, :func:`controllers.mcpilco.learning.randomise.start_states`);
* :class:`MixtureStarts`: the whole state space for stage v3 (:class:`StartMixture`), a mixture of
  - ``hanging``: x0 = 0 + N(0, x0_var);
  - ``pose``: q1, q2 ~ U[-pi, pi) as the v3 reset targets are drawn, velocities N(0, pose_velocity_sigma^2);
  - ``reset``: hand-over states of the v3 reset itself (:func:`reset_states`): the stage's PID with gravity
    compensation drives the plant from the top at rest (a fraction ``reset_from_top``) or from hanging at rest
    towards a target drawn like the stage's for its reset length; the hand-over velocities are several rad/s
    (median |q1'| about 7 rad/s from the top), which poses at rest alone do not cover.
  The real trials of stage v3 start from a state of the same mixture.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from controllers.mcpilco.learning import randomise
from scoring.v3_resets import ResetController, ResetSchedule
from simulator.controller import ZeroController
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


@dataclasses.dataclass(frozen=True)
class StartMixture:
    """The v3 start-state mixture (module docstring): fractions ``hanging`` + ``pose`` + ``reset`` = 1; the poses'
    velocity std ``pose_velocity_sigma`` [rad/s]; ``reset_pool`` hand-over states simulated once per run (resampled
    per rollout), ``reset_from_top`` of them from the top; ``reset_sigma`` [4]: the noise added to a drawn
    hand-over state [rad, rad, rad/s, rad/s]."""

    hanging: float
    pose: float
    reset: float
    pose_velocity_sigma: float
    reset_pool: int
    reset_from_top: float
    reset_sigma: tuple[float, ...]


class GaussianStarts:
    """x0 + N(0, x0_var I), by default with x0 the hanging rest state."""

    def __init__(self, x0_var: float, x0=(0.0, 0.0, 0.0, 0.0)):
        self.x0_var = float(x0_var)
        self.x0 = torch.as_tensor(np.asarray(x0, dtype=float))

    def sample(self, N: int, gen: torch.Generator) -> torch.Tensor:
        x0 = self.x0
        return x0[None, :] + math.sqrt(self.x0_var) * torch.randn(N, 4, generator=gen, dtype=x0.dtype)


class GivenStates:
    """Particles at given states ``x`` [N, 4] (every rollout the same; nothing drawn)."""

    def __init__(self, x: torch.Tensor):
        self.x = x

    def sample(self, N: int, gen: torch.Generator) -> torch.Tensor:
        return self.x


class RandomisedStarts:
    """A particle distribution's start states (:func:`controllers.mcpilco.learning.randomise.start_states`);
    ``along`` [K, 4]: the states of the last real trial."""

    def __init__(self, config: dict, x0_var: float, along: torch.Tensor | None):
        self.config, self.x0_var, self.along = config, float(x0_var), along

    def sample(self, N: int, gen: torch.Generator) -> torch.Tensor:
        return randomise.start_states(self.config, torch.zeros(4, dtype=torch.float64), self.x0_var, N, gen,
                                      self.along)


class MixtureStarts:
    """:func:`mixture_states` of ``mixture`` with the hand-over ``pool`` [K, 4]."""

    def __init__(self, mixture: StartMixture, pool: torch.Tensor, x0_var: float):
        self.mixture, self.pool, self.x0_var = mixture, pool, float(x0_var)

    def sample(self, N: int, gen: torch.Generator) -> torch.Tensor:
        return mixture_states(self.mixture, self.pool, N, self.x0_var, gen)


def reset_states(robot: str, n: int, rng: np.random.Generator, stage: str = "v3", x0=(math.pi, 0.0, 0.0, 0.0)) -> np.ndarray:
    """[n, 4] hand-over states of the v3 reset (module docstring): from ``x0``, the stage's reset
    (:class:`scoring.v3_resets.ResetController`, a fresh PID per run: the stage's never-cleared error history
    is not carried over) towards a target drawn like the stage's, for its reset length; the state at the first
    step back to the controller under test."""
    st = load_stage(stage)
    cfg = st.v3
    robot_params = st.robot_parameters(robot)
    tl1, tl2 = (float(v) for v in cfg["plant_torque_limit"])
    plant_params = robot_params.replace(tl1=tl1, tl2=tl2)
    targets = rng.uniform(0.0, 2.0 * np.pi, (n, 4)) - np.pi
    targets[:, 2:] = 0.0
    schedules = [ResetSchedule(times=np.array([0.0, np.inf]), targets=targets[i : i + 1]) for i in range(n)]
    seconds = float(cfg["reset_length"]) + 5 * st.dt
    config = SimConfig(dt=st.dt, t_final=seconds, x0=tuple(float(v) for v in x0), integrator=st.integrator)
    n_steps = round(seconds / st.dt)
    wrapper = ResetController(ZeroController(), schedules, cfg, plant_params, robot_params, n_steps)
    res = simulate_batch(wrapper, plant_params, config=config, n=n)
    end = np.array([np.searchsorted(res.T, iv[0][1] - 1e-12) for iv in wrapper.intervals])
    return res.X[np.arange(n), end].copy()


def reset_pool(robot: str, starts: StartMixture, rng: np.random.Generator, stage: str = "v3") -> np.ndarray:
    """[reset_pool, 4]: :func:`reset_states` from the top (``reset_from_top`` of them), then from hanging."""
    n_top = round(starts.reset_from_top * starts.reset_pool)
    parts = [reset_states(robot, n_top, rng, stage, (math.pi, 0.0, 0.0, 0.0)) if n_top else np.zeros((0, 4)),
             reset_states(robot, starts.reset_pool - n_top, rng, stage, (0.0, 0.0, 0.0, 0.0))
             if starts.reset_pool > n_top else np.zeros((0, 4))]
    return np.concatenate(parts, 0)


def mixture_states(starts: StartMixture, pool: torch.Tensor, N: int, x0_var: float, gen: torch.Generator) -> torch.Tensor:
    """[N, 4] particles from the mixture (module docstring), drawn from ``gen`` in a fixed order; ``pool`` [K, 4]
    the hand-over states of :func:`reset_states`."""
    dt = torch.float64
    n_hang = round(starts.hanging * N)
    n_reset = round(starts.reset * N) if len(pool) else 0
    n_pose = N - n_hang - n_reset
    hang = math.sqrt(x0_var) * torch.randn(n_hang, 4, generator=gen, dtype=dt)
    q = (2.0 * torch.rand(n_pose, 2, generator=gen, dtype=dt) - 1.0) * math.pi
    v = starts.pose_velocity_sigma * torch.randn(n_pose, 2, generator=gen, dtype=dt)
    idx = torch.randint(0, max(len(pool), 1), (n_reset,), generator=gen)
    noise = torch.tensor(starts.reset_sigma, dtype=dt) * torch.randn(n_reset, 4, generator=gen, dtype=dt)
    reset = pool[idx] + noise if n_reset else torch.zeros(0, 4, dtype=dt)
    x = torch.cat([hang, torch.cat([q, v], 1), reset], 0)
    # angles into [-pi, pi): the cost's |q1| - pi and q2 measure the distance to the nearest top
    x[:, :2] = torch.remainder(x[:, :2] + math.pi, 2.0 * math.pi) - math.pi
    return x
