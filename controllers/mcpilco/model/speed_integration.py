"""Speed-integration GP model of the double pendulum at the control period Ts (MC-PILCO, report eq. 3).

State x = [q1, q2, q1', q2'] (rad, rad/s), one actuated torque u [Nm] (joint 0 pendubot, joint 1 acrobot).
One GP per joint models the velocity change over one control period, Delta_i = q_i'(t+Ts) - q_i'(t):

* GP input x~ = [q1', q2', sin q1, sin q2, cos q1, cos q2, u]  (sine before cosine; the policy features are in
  the other order, see ``policy.py``);
* prior mean m(x, u) = Ts * q''_nominal(x, u) = Ts M(q)^-1 (B u - n(q, q')) from ``simulator.plant`` (torch path,
  differentiable), on the design model the learner is given (the stage's controller plant); with
  ``prior_substeps`` n > 0 instead the velocity change of n RK4 steps of the same equations over Ts with the
  torque held (far from the data, e.g. at the v3 hand-over speeds, the Euler form is poor); the GP models the
  residual Delta - m;
* update: q' <- q' + Delta, q <- q + Ts q' + (Ts / 2) Delta, Delta = mean + sqrt(latent var) * eps.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from controllers.mcpilco.model import gp
from simulator import plant
from simulator.parameters import ModelParameters

GP_INPUT_DIM = 7


def gp_input(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """x [N, 4], u [N] -> x~ [N, 7] = [q1', q2', sin q1, sin q2, cos q1, cos q2, u]."""
    q = x[:, :2]
    return torch.cat([x[:, 2:], torch.sin(q), torch.cos(q), u[:, None]], 1)


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """The model's settings (values: ``controllers/mcpilco/learning/recipes.yml``): control period ``Ts`` [s];
    at most ``n_inducing`` inducing inputs per GP, chosen greedily until the latent std falls below
    ``inducing_threshold`` x sqrt(lambda); hyper-parameters by Adam (``hyper_steps`` steps at ``hyper_lr``) on the
    exact likelihood of at most ``hyper_max_points`` transitions; ``prior_substeps``: 0 for the Ts q'' prior mean,
    n > 0 for n RK4 steps over Ts (module docstring)."""

    Ts: float
    n_inducing: int
    hyper_max_points: int
    hyper_steps: int
    hyper_lr: float
    inducing_threshold: float
    prior_substeps: int


class SpeedIntegrationModel:
    """Prior-mean speed-integration model with (optionally) two SoR GPs on the residual velocity changes."""

    def __init__(self, params: ModelParameters, config: ModelConfig):
        self.params = params
        self.config = config
        self.c = plant.constants(params)
        self.active = 0 if params.actuation[0] == 1.0 else 1
        self.gp: gp.SoRGP | None = None
        self.hyper: gp.Hyper | None = None

    # ------------------------------------------------------------------ prior
    def prior_mean(self, x: torch.Tensor, u: torch.Tensor, c: plant.PlantConstants | None = None) -> torch.Tensor:
        """The prior mean of the velocity change over Ts: x [N, 4], u [N] (active torque) -> [2, N]; ``c``: other
        (per-particle) plant constants. Ts q''_nominal, or with ``prior_substeps`` n > 0 the change over n RK4 steps
        of the equations with the torque held."""
        c = self.c if c is None else c
        zero = torch.zeros_like(u)
        u1, u2 = (u, zero) if self.active == 0 else (zero, u)
        n = self.config.prior_substeps
        if n == 0:
            a1, a2 = plant.accelerations(x[:, 0], x[:, 1], x[:, 2], x[:, 3], u1, u2, c, torch)
            return self.config.Ts * torch.stack([a1, a2], 0)
        h = self.config.Ts / n

        def f(q1, q2, v1, v2):
            a1, a2 = plant.accelerations(q1, q2, v1, v2, u1, u2, c, torch)
            return v1, v2, a1, a2

        s = (x[:, 0], x[:, 1], x[:, 2], x[:, 3])
        for _ in range(n):
            k1 = f(*s)
            k2 = f(*(a + 0.5 * h * b for a, b in zip(s, k1)))
            k3 = f(*(a + 0.5 * h * b for a, b in zip(s, k2)))
            k4 = f(*(a + h * b for a, b in zip(s, k3)))
            s = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
        return torch.stack([s[2] - x[:, 2], s[3] - x[:, 3]], 0)

    # ------------------------------------------------------------------ learning
    def fit(self, X: np.ndarray, U: np.ndarray, Xn: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
        """Learn the GPs from transitions: X [n, 4] states, U [n] active torques, Xn [n, 4] next states.

        Hyper-parameters: exact marginal likelihood on at most ``hyper_max_points`` transitions (a seeded random
        subset); inducing inputs: greedy max-variance selection over all data; SoR posterior on all data.
        Returns a few diagnostics (residual RMS before/after, sigma_n, number of points)."""
        cfg = self.config
        Xt = torch.as_tensor(X, dtype=torch.float64)
        Ut = torch.as_tensor(U, dtype=torch.float64)
        Xnt = torch.as_tensor(Xn, dtype=torch.float64)
        delta = (Xnt[:, 2:] - Xt[:, 2:]).T  # [2, n]
        resid = delta - self.prior_mean(Xt, Ut)
        Z = gp_input(Xt, Ut)
        n = Z.shape[0]
        if n > cfg.hyper_max_points:
            sub = torch.as_tensor(np.sort(rng.choice(n, cfg.hyper_max_points, replace=False)))
        else:
            sub = torch.arange(n)
        hyp = gp.init_hyper(Z[sub], resid[:, sub])
        trace = gp.fit_hyper(Z[sub], resid[:, sub], hyp, steps=cfg.hyper_steps, lr=cfg.hyper_lr)
        idx = gp.select_inducing(Z, hyp, cfg.n_inducing, cfg.inducing_threshold)
        Uind = torch.stack([Z[idx[g]] for g in range(idx.shape[0])], 0)
        self.hyper = hyp
        self.gp = gp.SoRGP(Z, resid, hyp, Uind)
        with torch.no_grad():
            mean, _ = self.gp.predict(Z)
        return {
            "n": float(n),
            "nll": trace[-1] if trace else float("nan"),
            "prior_rms": float(torch.sqrt((resid**2).mean())),
            "gp_rms": float(torch.sqrt(((resid - mean) ** 2).mean())),
            "sigma_n0": float(hyp.sigma_n()[0]),
            "sigma_n1": float(hyp.sigma_n()[1]),
            "inducing": float(Uind.shape[1]),
        }

    # ------------------------------------------------------------------ prediction
    def delta(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        gp_tensors: tuple[torch.Tensor, ...] | None = None,
        c: plant.PlantConstants | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(mean [2, N], latent variance [2, N] or None without a GP) of the velocity change; ``gp_tensors`` overrides the GP's own
        (:meth:`gp.SoRGP.tensors`, passed explicitly by compiled rollouts); ``c``: plant constants of the prior mean
        (None: the nominal plant; randomised particles pass their own)."""
        m = self.prior_mean(x, u, c)
        if gp_tensors is None:
            if self.gp is None:
                return m, None
            gp_tensors = self.gp.tensors()
        mean, var = gp.sor_predict(gp_input(x, u), gp_tensors)
        return m + mean, var

    def step(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        eps: torch.Tensor | None,
        gp_tensors: tuple[torch.Tensor, ...] | None = None,
        c: plant.PlantConstants | None = None,
    ) -> torch.Tensor:
        """One sampled transition: x [N, 4], u [N], eps [2, N] standard normal (None: mean only) -> [N, 4]."""
        mean, var = self.delta(x, u, gp_tensors, c)
        d = mean if (eps is None or var is None) else mean + torch.sqrt(var) * eps
        d = d.T
        Ts = self.config.Ts
        return torch.cat([x[:, :2] + Ts * x[:, 2:] + 0.5 * Ts * d, x[:, 2:] + d], 1)
