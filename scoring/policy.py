"""A trained observation -> action policy as a controller: :func:`from_policy` (``scoring.from_policy``).

    import scoring
    controller = scoring.from_policy(lambda obs: model.predict(obs, deterministic=True), "pendubot", batch=True)
    for stage in ("v2", "v3", "hw"):
        print(stage, scoring.evaluate(controller, "pendubot", stage=stage).score)

The observation and action are those of the Gymnasium env (:mod:`scoring.gym_env`): the measured state
[q1, q2, dq1, dq2] and the actuated joint's torque.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simulator.stage import load_stage


class PolicyController:
    """A controller of an observation -> action policy (:func:`from_policy`)."""

    def __init__(self, fn: Any, robot: str, batch: bool):
        params = load_stage("v2").robot_parameters(robot)
        self.fn, self.robot, self.joint = fn, robot, 0 if params.actuation[0] else 1
        self.__name__ = getattr(fn, "__qualname__", type(fn).__name__)
        if batch:
            self.reset_batch = self._reset_batch
            self.get_control_batch = self._get_control_batch

    def __deepcopy__(self, memo: dict) -> PolicyController:
        return self  # the policy holds no state between steps: every run may share it

    def _act(self, obs: np.ndarray) -> np.ndarray:
        out = self.fn(obs)
        if isinstance(out, tuple):  # stable-baselines3's predict: (action, state)
            out = out[0]
        return np.asarray(out, dtype=float)

    def get_control(self, t: float, x: np.ndarray) -> np.ndarray:
        u = np.zeros(2)
        u[self.joint] = float(self._act(np.asarray(x, dtype=float)).reshape(-1)[0])
        return u

    def _reset_batch(self, n: int) -> None:
        pass

    def _get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        a = self._act(np.asarray(X, dtype=float)).reshape(len(X), -1)
        U = np.zeros((len(X), 2))
        U[:, self.joint] = a[:, 0]
        return U


def from_policy(fn: Any, robot: str, *, batch: bool = False) -> PolicyController:
    """A controller of ``fn``: an observation -> action policy of :class:`DoublePendulumEnv` (observation the
    measured state [q1, q2, dq1, dq2], action the actuated joint's torque, shape (1,)), e.g. a trained
    stable-baselines3 model's ``lambda obs: model.predict(obs, deterministic=True)`` (a returned (action, state)
    tuple is read as its action). ``batch=True``: ``fn`` takes the observations of n runs at once, (n, 4) ->
    (n, 1), as ``predict`` does, and the benchmark calls it once per step for all runs (much faster). The policy
    must hold no state between steps (every run shares it). Score it with ``scoring.evaluate(controller, robot,
    stage=...)`` on any stage; its torques are clipped to the robot's limits by the simulator."""
    return PolicyController(fn, robot, batch)
