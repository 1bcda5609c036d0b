"""The policy update of MC-PILCO: Adam on the particle cost J(theta) through the reparameterised rollouts, with
dropout on the policy's bases, gradient clipping and MERL's lr / dropout schedule driven by a smoothed (EMA) plateau
monitor (spec mcpilco.md section 3)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy


@dataclasses.dataclass(frozen=True)
class OptConfig:
    """Policy-optimisation settings (values: ``controllers/mcpilco/learning/recipes.yml``; MERL names in brackets):
    ``n_particles`` N and ``horizon`` H (states incl. x0; 50 per second at 50 Hz); ``x0_var``: the variance of the
    hanging start states; ``cost_lc``: the saturated cost's length l_c; Adam ``lr`` and ``max_steps`` (set per
    trial from the recipe's ``steps``); dropout ``p_drop`` and its reduction ``p_drop_reduction``; the EMA monitor's
    ``alpha`` [alpha_diff_cost], ``min_diff_cost`` sigma_s, ``num_min_diff_cost`` n_s; ``min_step``;
    ``lr_reduction_ratio`` and ``lr_min``; ``clip_factor`` (x the median of the last 50 gradient norms);
    ``max_nan_retries``; ``compile``: torch.compile the particle step (about a minute once, then faster);
    ``hold_mode``: ``zoh`` or ``ramp`` (the first-order hold of the commands, randomised rollouts only)."""

    n_particles: int
    horizon: int
    x0_var: float
    cost_lc: float
    lr: float
    max_steps: int
    p_drop: float
    p_drop_reduction: float
    alpha: float
    min_diff_cost: float
    num_min_diff_cost: int
    min_step: int
    lr_reduction_ratio: float
    lr_min: float
    clip_factor: float
    max_nan_retries: int
    compile: bool
    hold_mode: str


class PlateauMonitor:
    """MERL's early-stopping filter on the cost differences (spec mcpilco.md section 3)."""

    def __init__(self, alpha: float):
        self.alpha = alpha
        self.es1 = 0.0
        self.es2 = 0.0
        self.r = 0.0
        self.last: float | None = None

    def update(self, J: float) -> float:
        a = self.alpha
        if self.last is not None:
            dJ = J - self.last
            es1_old = self.es1
            self.es1 = a * self.es1 + (1 - a) * dJ
            self.es2 = a * (self.es2 + (1 - a) * (dJ - es1_old) ** 2)
            self.r = a * self.r + (1 - a) * (self.es1 / math.sqrt(self.es2) if self.es2 > 0 else 0.0)
        self.last = J
        return self.r


#: a particle rollout: (policy, generator, dropout probability) -> J, differentiable in the policy's parameters
Rollout = Callable[[TorchPolicy, torch.Generator, float], torch.Tensor]


def optimise_policy(policy: TorchPolicy, rollout: Rollout, cfg: OptConfig, gen: torch.Generator,
                    progress: Callable[[int, float, float], None] | None = None) -> dict[str, list[float]]:
    """Adam on J(theta) = ``rollout(policy, gen, p)`` with the lr/dropout schedule; updates ``policy`` in place.

    Schedule: after ``min_step`` steps, when |r| < sigma_s for the last n_s steps, lr <- max(ratio lr, lr_min),
    sigma_s <- max(sigma_s/2, 0.01), p <- max(p - reduction, 0), a fresh Adam; at lr_min the optimisation stops.
    NaN guard: a non-finite cost or gradient is redrawn up to ``max_nan_retries`` times, then the last finite
    parameters are restored and Adam is reset. Gradients are clipped at ``clip_factor`` x the median of the last
    50 norms. ``progress(step, J, lr)`` is called every step. Returns traces of J, lr, p and gradient norm."""
    params = policy.trainable()
    lr, p, sigma_s = cfg.lr, cfg.p_drop, cfg.min_diff_cost
    opt = torch.optim.Adam(params, lr=lr)
    monitor = PlateauMonitor(cfg.alpha)
    below = 0
    current_min_step = cfg.min_step
    norms: list[float] = []
    trace: dict[str, list[float]] = {"J": [], "lr": [], "p": [], "grad_norm": []}
    good_state = policy.state()
    for step in range(cfg.max_steps):
        for _attempt in range(cfg.max_nan_retries):
            opt.zero_grad()
            J = rollout(policy, gen, p)
            if not torch.isfinite(J):
                continue
            J.backward()
            gnorm = float(torch.sqrt(sum((q.grad**2).sum() for q in params)))
            if math.isfinite(gnorm):
                break
        else:
            policy.load_state(good_state)
            opt = torch.optim.Adam(params, lr=lr)
            continue
        if len(norms) >= 10:
            cap = cfg.clip_factor * float(np.median(norms[-50:]))
            if gnorm > cap:
                for q in params:
                    q.grad.mul_(cap / gnorm)
        norms.append(gnorm)
        opt.step()
        good_state = policy.state()
        Jf = float(J.detach())
        trace["J"].append(Jf)
        trace["lr"].append(lr)
        trace["p"].append(p)
        trace["grad_norm"].append(gnorm)
        if progress is not None:
            progress(step, Jf, lr)
        r = monitor.update(Jf)
        below = below + 1 if abs(r) < sigma_s else 0
        if step >= current_min_step and below >= cfg.num_min_diff_cost:
            if lr > cfg.lr_min + 1e-12:
                lr = max(cfg.lr_reduction_ratio * lr, cfg.lr_min)
                sigma_s = max(sigma_s / 2.0, 0.01)
                p = max(p - cfg.p_drop_reduction, 0.0)
                current_min_step = step + cfg.num_min_diff_cost
                below = 0
                opt = torch.optim.Adam(params, lr=lr)
            else:
                break
    return trace
