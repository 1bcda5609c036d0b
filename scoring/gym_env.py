"""Gymnasium environment over the project's simulator (optional extra: ``pip install .[gym]``), and
:func:`from_policy`, which makes a trained observation -> action policy a controller the full benchmark scores.

``DoublePendulumEnv(robot="pendubot", stage="v2")``

* Observation: the measured state [q1, q2, q1', q2'] (rad, rad/s), float64, q1 measured from hanging down, q2
  relative to link 1 (what a controller's ``get_control(t, x)`` gets); optional "vel" measurement noise
  (``meas_noise_sigma``) drawn from the env's seeded generator.
* Action: the torque of the actuated joint, Box(-tl, tl) in Nm, shape (1,) (joint 1 for the pendubot, joint 2 for
  the acrobot); held for one step of ``dt`` (stage v2: 2 ms, RK4).
* Start: the stage's x0 (hanging), or ``reset(options={"x0": ...})``.
* Reward: minus the stage's quadratic free-cost weights, -(e^T Q e + u^T R u) dt with e the state error to the
  goal (angles wrapped to the top), so the optimum is balancing upright with no torque.
* Episode: never terminates; truncated after t_final (stage v2: 10 s = 5000 steps). The final step's ``info``
  has ``score`` (the episode's RealAI performance score, scored as the stage's nominal run is) and
  ``performance`` (its criteria, scoring.performance.score_trajectory); every step's ``info`` has ``t``.
* Rendering: ``render_mode="rgb_array"`` returns the two links as a (500, 500, 3) uint8 image.

Ids: ``dpbench/Pendubot-v0`` and ``dpbench/Acrobot-v0`` (``-v0``: the version of this env, gymnasium's
convention); the stage is a make argument (``stage="v2"``, the default, or a stage file of kind v2)::

    import gymnasium
    env = gymnasium.make("dpbench/Pendubot-v0", render_mode="rgb_array")  # dpbench installed: no import first
    env = gymnasium.make("scoring.gym_env:dpbench/Pendubot-v0", stage="v2")  # wherever scoring imports

Stages v3 (resets between control segments) and hw (torque pulses, a passive motor) are not environments: a
policy trained here is scored on them with the full benchmark, ``scoring.evaluate(from_policy(fn, robot),
robot, stage="v3")``. (Gymnasium 1.x loads no ``gymnasium.envs`` entry points: the plain id works through the
install's import hook, :mod:`scoring.gym_hook`, which registers the ids when gymnasium is imported; the
module-prefixed id imports this module itself, installed or not.)

Version history: v0 (this one; the ids were ``-v2`` before, which gymnasium read as a version).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from scoring import gym_hook
from simulator.errors import shown
from simulator.integrators import INTEGRATORS
from simulator.plant import constants
from simulator.simulate import rhs_rows
from simulator.stage import load_stage, time_grid
from simulator.trajectory import Trajectory

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError("the gymnasium environment needs the optional extra: pip install 'dpbench[gym]'") from err


class DoublePendulumEnv(gym.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, robot: str = "pendubot", stage: str = "v2", meas_noise_sigma: float = 0.0,
                 render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.stage = load_stage(stage)
        if self.stage.kind != "v2":
            raise ValueError(f"stage {self.stage.name} is of kind {self.stage.kind}: the env runs stages of kind v2; "
                             "score a policy on it with scoring.evaluate(from_policy(fn, robot), robot, "
                             f"stage={self.stage.name!r})")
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
        self._running = False  # between reset() and the episode's last step
        n = len(self.times)
        self._X, self._U, self._X_meas = np.zeros((n, 4)), np.zeros((n - 1, 2)), np.zeros((n - 1, 4))

    def _observe(self) -> np.ndarray:
        obs = self.x.copy()
        if self.meas_noise_sigma > 0.0:
            obs[2:] += self.meas_noise_sigma * self.np_random.standard_normal(2)
        if self.k < len(self._X_meas):
            self._X_meas[self.k] = obs
        return obs

    def episode(self) -> Trajectory:
        """The episode so far (true states, applied torques, observations) as a trajectory."""
        k = self.k
        return Trajectory(T=self.times[: k + 1].copy(), X=self._X[: k + 1].copy(), U=self._U[:k].copy(),
                          X_meas=self._X_meas[:k].copy(), U_con=self._U[:k].copy())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        x0 = (options or {}).get("x0", self.stage.x0)
        try:
            x = np.array(x0, dtype=float).reshape(4)
        except (TypeError, ValueError):
            raise ValueError(f"reset: options x0 must be 4 numbers, got {shown(x0)}") from None
        if not np.isfinite(x).all():
            raise ValueError(f"reset: options x0 must be finite, got {shown(x0)}")
        self.x = x
        self.k = 0
        self._running = True
        self._X[0] = self.x
        return self._observe(), {"t": float(self.times[0])}

    def step(self, action):
        if not self._running:
            raise gym.error.ResetNeeded("step() after the episode's last step (or before reset()): call reset()")
        try:
            a = np.asarray(action)
            value = float(a.reshape(-1)[0]) if a.size == 1 and a.dtype.kind in "iuf" else None
        except (TypeError, ValueError):
            value = None
        if value is None or not np.isfinite(value):
            raise gym.error.InvalidAction(f"action must be one finite real number (shape (1,)), got "
                                                f"{shown(action)}")
        u = np.zeros(2)
        tl = self.params.torque_limit[self.joint]
        u[self.joint] = float(np.clip(value, -tl, tl))
        dt = self.stage.dt
        x = self.step_fn(lambda xx, uu: rhs_rows(xx, uu, self.c), self.x[:, None], u[:, None], dt)[:, 0]
        e = x - self.goal
        e[0] = np.mod(x[0], 2 * np.pi) - np.pi
        e[1] = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
        reward = -float((e @ (self.Q * e) + self.R * u[self.joint] ** 2) * dt)
        self._U[self.k] = u
        self.x = x
        self.k += 1
        self._X[self.k] = x
        truncated = self.k >= len(self.times) - 1
        self._running = not truncated
        info: dict[str, Any] = {"t": float(self.times[self.k])}
        if truncated:
            from scoring.performance import score_trajectory

            with np.errstate(over="ignore", invalid="ignore"):
                perf = score_trajectory(self.episode(), self.params, stage=self.stage.source)
            info |= {"score": perf["realai_score"], "performance": perf}
        return self._observe(), reward, False, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB image (500, 500, 3) of the pendulum (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        p = self.params
        q1, q2 = self.x[0], self.x[0] + self.x[1]
        elbow = np.array([p.l1 * np.sin(q1), -p.l1 * np.cos(q1)])
        tip = elbow + np.array([p.l2 * np.sin(q2), -p.l2 * np.cos(q2)])
        fig = Figure(figsize=(5, 5), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        reach = 1.15 * (p.l1 + p.l2)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "-o", color="C0", linewidth=4, markersize=8)
        ax.plot([0], [0], "ks", markersize=8)
        ax.text(-0.95 * reach, 0.9 * reach, f"t = {self.times[self.k]:.2f} s", fontsize=12)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def register_envs() -> list[str]:
    """Register ``dpbench/<Robot>-v0`` for each robot (the stage: a make argument) unless registered already (by
    the install's hook, scoring/gym_hook.py); returns the ids."""
    return gym_hook.register(gym)


ENV_IDS = register_envs()
