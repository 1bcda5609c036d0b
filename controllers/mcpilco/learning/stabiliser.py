"""A stabiliser learnt with the robot: the LQR of the learnt GP model at the goal, with both motors, and its switch
region from the same model (issue 29, deliverable 3).

* **The two-input model** (:func:`model_step`): the speed-integration model's mean 20 ms step with the active
  joint's torque (the prior mean on the design model plus the GP's mean, which has learnt the robot's friction and
  motor inertia from the trials), plus the design model's response to the passive joint's torque (the data's
  transitions have that response taken out: :class:`~.data.RobotTrial`). What is learnt is in the GP; what the
  passive motor adds is the equations' ``M(q)^-1`` column.
* **Linearised at the goal** (:func:`linearise`): central finite differences of that step around the goal with
  u = 0, steps ``dx`` in the state and ``du`` in the torques (wide enough that the Coulomb friction the GP has
  learnt shows as a slope, as an identified model's arctan does), A [4, 4], B [4, 2].
* **The gain** (:func:`design`): the discrete-time LQR of (A, B) with ``Q Ts`` and ``R Ts`` (the continuous weights
  of ``controllers/lqr.yml`` over a period); S = P / Ts, the cost-to-go in the continuous LQR's units.
* **The deployment's level from the robot** (:func:`held_level`, with ``held_seconds``): a trial that switched to
  its stabiliser at level L, stayed on it at least ``held_seconds`` and ended inside e^T S e < L *held* the robot
  from L; one that switched and ended outside *lost* it. The deployment switches at the largest level a trial held
  below every level a trial lost, where that is above the model's level: what the robot did outranks the model's
  check (a learnt Coulomb friction makes that check reject levels the robot holds). With ``choose_held`` the kept
  trial is chosen among those trials (:func:`held_trials`), where any held: their policies reached the switch
  region on the robot and the stabiliser held it there, which the in-model check's position cost does not see.
* **The switch level** (:func:`switch_level`): the largest of ``levels`` from which the model's closed loop (the
  nonlinear GP-mean step less its value at the goal at rest, which is an equilibrium of every double pendulum: far
  from the data the GP's mean extrapolates a bias there; the torques clipped to the robot's limits) brings every one of ``n_starts`` states drawn
  on the boundary e^T S e = level back to within half the level in ``seconds`` (a learnt Coulomb friction leaves the loop a small set, not a
  point, to converge to); the states from a fixed
  generator (``SWITCH_SEED``). Nothing runs on the robot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg
import torch

from controllers.lqr import wrap_to_goal
from controllers.mcpilco.learning.data import both_motors
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from simulator import plant

GOAL = np.array([math.pi, 0.0, 0.0, 0.0])
SWITCH_SEED = 290_029


@dataclasses.dataclass(frozen=True)
class StabiliserConfig:
    """A recipe's ``stabiliser`` settings (module docstring)."""

    Q: tuple[float, ...]  # the state weights (diagonal, 4), per second
    R: tuple[float, ...]  # the torque weights (diagonal, 2: joint 1, joint 2), per second
    dx: tuple[float, ...]  # the finite-difference steps in the state (rad, rad, rad/s, rad/s)
    du: float  # the finite-difference step in the torques [Nm]
    levels: tuple[float, ...]  # the switch levels tried (of e^T S e), the largest the model holds is kept
    n_starts: int  # states drawn on each level's boundary
    seconds: float  # the model's closed loop from each of them [s]
    in_trials: bool  # the trials run the policy switched to the stabiliser of that trial's model (data at the top)
    trial_level: float | None  # in the trials: switch at the larger of this and the model's level (null: the model's)
    held_seconds: float | None  # the deployment: at the largest level the robot's trials held (held_level)
    choose_held: bool  # the kept trial: the in-model check among the trials that held (held_trials), if any did


@dataclasses.dataclass(frozen=True)
class Stabiliser:
    """u = -K (y - goal) [Nm, both joints] clipped to ``limit``; switch region e^T S e < ``level``."""

    K: np.ndarray
    S: np.ndarray
    limit: np.ndarray
    level: float
    A: np.ndarray
    B: np.ndarray

    def torques(self, X: np.ndarray) -> np.ndarray:
        E = wrap_to_goal(np.asarray(X, dtype=float), GOAL) - GOAL
        return np.clip(-E @ self.K.T, -self.limit, self.limit)

    def value(self, X: np.ndarray) -> np.ndarray:
        E = wrap_to_goal(np.asarray(X, dtype=float), GOAL) - GOAL
        return np.einsum("ni,ij,nj->n", E, self.S, E)

    def options(self) -> dict[str, Any]:
        """The deployment options (controllers/mcpilco/deployment/options.py) of this stabiliser."""
        return {"stabiliser_K": [float(v) for v in self.K.reshape(-1)],
                "stabiliser_S": [float(v) for v in self.S.reshape(-1)],
                "stabiliser_limit": [float(v) for v in self.limit], "rho": float(self.level), "rho_factor": 1.0,
                "use_lqr": True}


def model_step(model: SpeedIntegrationModel, X: torch.Tensor, U2: torch.Tensor) -> torch.Tensor:
    """The two-input model's mean step (module docstring): X [N, 4], U2 [N, 2] -> [N, 4]."""
    active = model.active
    passive = 1 - active
    with torch.no_grad():
        nxt = model.step(X, U2[:, active], None)
        zero = torch.zeros_like(U2[:, 0])
        u1, u2 = (zero, U2[:, 1]) if passive == 1 else (U2[:, 0], zero)
        c = plant.constants(both_motors(model.params))
        a_p = torch.stack(plant.accelerations(X[:, 0], X[:, 1], X[:, 2], X[:, 3], u1, u2, c, torch), 1)
        a_0 = torch.stack(plant.accelerations(X[:, 0], X[:, 1], X[:, 2], X[:, 3], zero, zero, c, torch), 1)
        d = model.config.Ts * (a_p - a_0)
        return nxt + torch.cat([0.5 * model.config.Ts * d, d], 1)


def linearise(model: SpeedIntegrationModel, dx: Sequence[float], du: float) -> tuple[np.ndarray, np.ndarray]:
    """(A [4, 4], B [4, 2]) of :func:`model_step` at the goal with u = 0 by central differences (module docstring)."""
    cols = []
    for i in range(6):
        h = float(dx[i]) if i < 4 else float(du)
        P = np.zeros((2, 6))
        P[0, i], P[1, i] = h, -h
        Z = torch.as_tensor(np.concatenate([GOAL, np.zeros(2)])[None, :] + P)
        Y = model_step(model, Z[:, :4], Z[:, 4:]).numpy()
        cols.append((Y[0] - Y[1]) / (2.0 * h))
    J = np.stack(cols, 1)
    return J[:, :4], J[:, 4:]


def design(A: np.ndarray, B: np.ndarray, Q: Sequence[float], R: Sequence[float], Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(K [2, 4], S [4, 4]) of the discrete-time LQR (module docstring)."""
    Qm, Rm = np.diag(np.asarray(Q, float)) * Ts, np.diag(np.asarray(R, float)) * Ts
    P = scipy.linalg.solve_discrete_are(A, B, Qm, Rm)
    K = np.linalg.solve(Rm + B.T @ P @ B, B.T @ P @ A)
    return K, 0.5 * (P + P.T) / Ts


def closed_loop_holds(model: SpeedIntegrationModel, K: np.ndarray, S: np.ndarray, limit: np.ndarray, level: float,
                      n_starts: int, seconds: float) -> float:
    """The fraction of ``n_starts`` states on e^T S e = ``level`` that the model's closed loop brings within half
    the level in ``seconds``."""
    g = np.random.default_rng(SWITCH_SEED)
    Z = g.normal(size=(n_starts, 4))
    L = np.linalg.cholesky(S)
    E = np.linalg.solve(L.T, (Z / np.linalg.norm(Z, axis=1, keepdims=True)).T).T * math.sqrt(level)
    X = torch.as_tensor(GOAL + E)
    St, Kt, lim = torch.as_tensor(S), torch.as_tensor(K), torch.as_tensor(limit)
    goal = torch.as_tensor(GOAL)
    offset = model_step(model, goal[None, :], torch.zeros(1, 2)) - goal  # the top at rest is an equilibrium
    for _ in range(round(seconds / model.config.Ts)):
        e = X - goal
        e = torch.cat([torch.remainder(e[:, :2] + math.pi, 2 * math.pi) - math.pi, e[:, 2:]], 1)
        U = torch.clamp(-e @ Kt.T, -lim, lim)
        X = model_step(model, X, U) - offset
        if not torch.isfinite(X).all():
            return 0.0
    e = X - goal
    e = torch.cat([torch.remainder(e[:, :2] + math.pi, 2 * math.pi) - math.pi, e[:, 2:]], 1)
    V = torch.einsum("ni,ij,nj->n", e, St, e)
    return float((V < 0.5 * level).double().mean())


def switch_level(model: SpeedIntegrationModel, K: np.ndarray, S: np.ndarray, limit: np.ndarray,
                 levels: Sequence[float], n_starts: int, seconds: float) -> float:
    """The largest of ``levels`` whose boundary the model's closed loop holds from every start (the smallest
    level if none holds)."""
    held = [c for c in levels if closed_loop_holds(model, K, S, limit, c, n_starts, seconds) == 1.0]
    return float(max(held) if held else min(levels))


def held_trials(trials: Sequence[dict[str, Any]], held_seconds: float) -> list[dict[str, Any]]:
    """The trials that held the robot from their switch level below every level a trial lost (module docstring),
    from the trials' records (``stabiliser_level``, ``stabilised_s``, ``end_value``: e^T S e at the trial's end)."""
    on = [e for e in trials if e.get("stabilised_s", 0.0) > 0.0 and "end_value" in e]
    lost = min((e["stabiliser_level"] for e in on if e["end_value"] >= e["stabiliser_level"]), default=math.inf)
    return [e for e in on if e["end_value"] < e["stabiliser_level"] and e["stabilised_s"] >= held_seconds
            and e["stabiliser_level"] < lost]


def held_level(trials: Sequence[dict[str, Any]], held_seconds: float) -> float | None:
    """The largest level a trial held below every level a trial lost (:func:`held_trials`); None if none held."""
    held = [e["stabiliser_level"] for e in held_trials(trials, held_seconds)]
    return float(max(held)) if held else None


def learnt_stabiliser(model: SpeedIntegrationModel, limit: Sequence[float], cfg: Any) -> Stabiliser:
    """The stabiliser of the learnt ``model`` (module docstring) with the recipe's ``stabiliser`` settings."""
    A, B = linearise(model, cfg.dx, cfg.du)
    K, S = design(A, B, cfg.Q, cfg.R, model.config.Ts)
    lim = np.asarray(limit, dtype=float)
    level = switch_level(model, K, S, lim, cfg.levels, cfg.n_starts, cfg.seconds)
    return Stabiliser(K, S, lim, level, A, B)


class SwitchedPolicy:
    """A trial's controller on the robot: the policy (active joint) until the state enters the stabiliser's region,
    then the stabiliser (both joints) for the rest of the trial."""

    two_inputs = True

    def __init__(self, policy: Any, stabiliser: Stabiliser, active: int):
        self.policy, self.stab, self.active = policy, stabiliser, active
        self.on: np.ndarray | None = None
        self.on_steps: list[int] = []  # per call: how many rows are on the stabiliser

    def reset(self) -> None:
        self.on, self.on_steps = None, []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        if self.on is None:
            self.on = np.zeros(len(X), dtype=bool)
        self.on |= self.stab.value(X) < self.stab.level
        self.on_steps.append(int(self.on.sum()))
        U = np.zeros((len(X), 2))
        U[:, self.active] = self.policy(X)
        U[self.on] = self.stab.torques(X[self.on])
        return U
