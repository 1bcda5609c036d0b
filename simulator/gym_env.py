"""Gymnasium environment over the project's simulator (optional extra: ``pip install .[gym]``).

``DoublePendulumEnv(robot="pendubot")``

* Observation: the measured state [q1, q2, q1', q2'] (rad, rad/s), float64, q1 measured from hanging down, q2
  relative to link 1; optional "vel" measurement noise (``meas_noise_sigma``) drawn from the env's seeded generator.
* Action: the torque of the actuated joint, Box(-tl, tl) in Nm, shape (1,) (joint 1 for the pendubot, joint 2 for
  the acrobot); held for one step of ``dt`` (stage v2: 2 ms, RK4).
* Start: x0 = [0, 0, 0, 0] (hanging), or ``reset(options={"x0": ...})``.
* Reward: minus the stage's quadratic free-cost weights, -(e^T Q e + u^T R u) dt with e the state error to the
  goal (angles wrapped to the top), so the optimum is balancing upright with no torque.
* Episode: never terminates; truncated after t_final (stage v2: 10 s = 5000 steps).

Version history: v0 (this one).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from simulator.integrators import INTEGRATORS
from simulator.plant import constants
from simulator.simulate import rhs_rows
from simulator.stage import load_stage, time_grid

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError("the gymnasium environment needs the optional extra: pip install 'dpbench[gym]'") from err


class DoublePendulumEnv(gym.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, robot: str = "pendubot", stage: str = "v2", meas_noise_sigma: float = 0.0):
        self.stage = load_stage(stage)
        self.params = self.stage.robot_parameters(robot)
        self.c = constants([self.params])
        self.joint = 0 if self.params.actuation[0] else 1
        tl = self.params.torque_limit[self.joint]
        self.action_space = spaces.Box(-tl, tl, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float64)
        self.step_fn = INTEGRATORS[self.stage.integrator]
        self.times = time_grid(self.stage.t0, self.stage.t_final, self.stage.dt)
        cost = self.stage.robustness["cost"]
        self.Q = np.asarray(cost["Q"], dtype=float)
        self.R = float(np.asarray(cost["R"])[self.joint])
        self.goal = np.asarray(self.stage.goal)
        self.meas_noise_sigma = float(meas_noise_sigma)
        self.x = np.zeros(4)
        self.k = 0

    def _observe(self) -> np.ndarray:
        obs = self.x.copy()
        if self.meas_noise_sigma > 0.0:
            obs[2:] += self.meas_noise_sigma * self.np_random.standard_normal(2)
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        x0 = (options or {}).get("x0", self.stage.x0)
        self.x = np.asarray(x0, dtype=float).reshape(4).copy()
        self.k = 0
        return self._observe(), {"t": float(self.times[0])}

    def step(self, action):
        u = np.zeros(2)
        tl = self.params.torque_limit[self.joint]
        u[self.joint] = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -tl, tl))
        dt = self.stage.dt
        x = self.step_fn(lambda xx, uu: rhs_rows(xx, uu, self.c), self.x[:, None], u[:, None], dt)[:, 0]
        e = x - self.goal
        e[0] = np.mod(x[0], 2 * np.pi) - np.pi
        e[1] = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
        reward = -float((e @ (self.Q * e) + self.R * u[self.joint] ** 2) * dt)
        self.x = x
        self.k += 1
        truncated = self.k >= len(self.times) - 1
        return self._observe(), reward, False, truncated, {"t": float(self.times[self.k])}
