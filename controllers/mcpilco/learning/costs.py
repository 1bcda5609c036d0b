"""The particle cost of MC-PILCO's policy update, per 50 Hz state of every particle:

* the saturated distance of the report, on the positions with the unwrapped first angle,
  c(x) = 1 - exp(-((|q1| - pi)^2 + q2^2) / l_c), l_c = 3 (Sigma_c = diag(1/l_c, 1/l_c), no 1/2): the |q1| form has a
  non-zero gradient at the hanging rest state (the cos form has none) and keeps penalising full turns;
* optionally the score-following terms of a particle distribution (:func:`score_cost`, weights in its ``cost``);
* optionally the deployment's LQR switch region as an absorbing set (:class:`AbsorbingRegion`): from the first state
  of a particle inside it, its costs are the goal's (0), i.e. the LQR is taken to hold it.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from controllers.lqr import LQRController
from controllers.registry import controller_config
from controllers.roa import region_of_attraction
from simulator.stage import load_stage


def saturated_cost(x: torch.Tensor, lc: float) -> torch.Tensor:
    """c(x) [N] for x [N, 4]: 1 - exp(-((|q1| - pi)^2 + q2^2) / lc)."""
    d2 = (torch.abs(x[:, 0]) - math.pi) ** 2 + x[:, 1] ** 2
    return 1.0 - torch.exp(-d2 / lc)


def score_cost(
    x: torch.Tensor, xn: torch.Tensor, u_cmd: torch.Tensor, u_cmd_prev: torch.Tensor, u_app: torch.Tensor,
    weights: dict[str, float], Ts: float, active: int, lc: float = 3.0,
) -> torch.Tensor:
    """The score-following terms of one particle step [N] (RealAI criteria, benchmark.md C.7, per 50 Hz step):

    velocity      w_v Ts (q1'^2 + q2'^2) of the new state  (velocity cost, Q = I)
    torque        w_t Ts u_app^2                           (torque cost; u_app = mean applied torque of the step)
    change        w_c (u_cmd - u_cmd_prev)^2               (smoothness; commanded torques, u_cmd_prev = 0 at t = 0)
    energy        w_e |(q_a(t+Ts) - q_a(t)) u_app|         (energy; q_a = the actuated joint's angle)
    top_velocity  exp(-d^2 / lc) - exp(-(d^2 + k |q'|^2) / lc), k = w_tv, d^2 = (|q1| - pi)^2 + q2^2 of the new
                  state: added to the saturated cost it gives 1 - exp(-(d^2 + k |q'|^2) / lc), the saturated cost
                  of the state with its velocities, so only near the top does speed cost (arrive slowly)

    Terms with weight 0 are left out."""
    out = torch.zeros_like(u_app)
    w = weights
    if w.get("velocity", 0.0):
        out = out + w["velocity"] * Ts * (xn[:, 2] ** 2 + xn[:, 3] ** 2)
    if w.get("torque", 0.0):
        out = out + w["torque"] * Ts * u_app**2
    if w.get("torque_change", 0.0):
        out = out + w["torque_change"] * (u_cmd - u_cmd_prev) ** 2
    if w.get("energy", 0.0):
        out = out + w["energy"] * torch.abs((xn[:, active] - x[:, active]) * u_app)
    if w.get("top_velocity", 0.0):
        d2 = (torch.abs(xn[:, 0]) - math.pi) ** 2 + xn[:, 1] ** 2
        v2 = xn[:, 2] ** 2 + xn[:, 3] ** 2
        out = out + torch.exp(-d2 / lc) - torch.exp(-(d2 + w["top_velocity"] * v2) / lc)
    return out


@dataclasses.dataclass
class AbsorbingRegion:
    """The deployment's LQR switch region {(y-g)^T S (y-g) < level} (y: q1 mod 2 pi, q2 into [-pi, pi), as
    :func:`controllers.switching.in_region`) as an absorbing set of the particle cost (module docstring)."""

    S: torch.Tensor  # [4, 4]
    goal: torch.Tensor  # [4]
    level: float  # region_rho_factor x rho
    softness: float = 0.0

    @classmethod
    def for_robot(cls, robot: str, rho_factor: float, softness: float = 0.0, stage: str = "v3") -> AbsorbingRegion:
        """The switch region of the deployment (:mod:`controllers.mcpilco.deployment.deploy`) for the stage's
        controller plant: the LQR of ``lqr.yml``, the level of :func:`controllers.roa.region_of_attraction` times
        ``rho_factor``."""
        params = load_stage(stage).controller_parameters(robot)
        lcfg = controller_config("lqr", robot)
        lqr = LQRController(params, Q=lcfg["Q"], R=lcfg["R"], goal=lcfg.get("goal", (math.pi, 0.0, 0.0, 0.0)))
        rho = float(region_of_attraction(robot, params=params))
        return cls(torch.as_tensor(lqr.S, dtype=torch.float64), torch.as_tensor(lqr.goal, dtype=torch.float64),
                   float(rho_factor) * rho, float(softness))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        """(y-g)^T S (y-g) [N] of x [N, 4]."""
        two_pi = 2.0 * math.pi
        e = torch.stack([torch.remainder(x[:, 0], two_pi) - self.goal[0],
                         torch.remainder(x[:, 1] + math.pi, two_pi) - math.pi - self.goal[1],
                         x[:, 2] - self.goal[2], x[:, 3] - self.goal[3]], 1)
        return torch.einsum("ni,ij,nj->n", e, self.S.to(x.dtype), e)

    def inside(self, x: torch.Tensor) -> torch.Tensor:
        """[N] in [0, 1]: 1 inside (hard: V < level, no gradient; soft: sigmoid((level - V) / (s level)))."""
        V = self.value(x)
        if self.softness > 0.0:
            return torch.sigmoid((self.level - V) / (self.softness * self.level))
        return (V.detach() < self.level).to(x.dtype)
