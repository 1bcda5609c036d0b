"""Particle-based policy optimisation (MC-PILCO policy update): Monte-Carlo rollouts through the GP model with the
reparameterisation trick, back-propagation through time, Adam, dropout, and the MERL lr/dropout schedule driven by
a smoothed (EMA) plateau monitor.

Cost (documented choice): saturated distance on the positions with the *unwrapped* first angle,

    c(x) = 1 - exp(-((|q1| - pi)^2 + q2^2) / l_c),   l_c = 3   (report's Sigma_c = diag(1/l_c, 1/l_c), no 1/2)

The |q1| form has a non-zero gradient at the hanging rest state (the cos form 2 - 2 cos(q1 - pi) has none) and keeps
penalising full turns. J = sum over the H states (t = 0 .. H-1) of the particle mean of c.

Robust variant (``rand``, the dict of ``robust.yml``, see ``randomise.py``): every particle draws its own plant,
noise, responsiveness, delay and pulse per rollout, starts from the hanging state, near the top or from a state of
the last real trial, and the cost adds the score-following terms of :func:`score_cost`. With every family off, no
cost term and all particles hanging, the randomised rollout computes today's rollout bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from controllers.mcpilco import randomise
from controllers.mcpilco.model import SpeedIntegrationModel
from controllers.mcpilco.policy import TorchPolicy, policy_apply
from simulator import plant


@dataclasses.dataclass
class OptConfig:
    """Policy-optimisation settings (MERL names in brackets).

    particles N, horizon H (states incl. x0), initial variance; cost length l_c; Adam lr and steps; dropout p and
    its reduction; EMA monitor alpha [alpha_diff_cost], sigma_s [min_diff_cost], n_s [num_min_diff_cost],
    min_step, lr_reduction_ratio, lr_min; gradient clip factor (x the median of recent gradient norms);
    ``compile``: torch.compile the particle step (training runs; tests stay eager); ``hold_mode``: ``zoh`` (the
    command held for the 20 ms) or ``ramp`` (first-order hold from each particle's previous command, sub-stepped
    in :func:`torque_channel`; randomised rollouts only)."""

    n_particles: int = 200
    horizon: int = 150
    x0_var: float = 1e-4
    cost_lc: float = 3.0
    lr: float = 0.01
    max_steps: int = 600
    p_drop: float = 0.25
    p_drop_reduction: float = 0.125
    alpha: float = 0.99
    min_diff_cost: float = 0.08
    num_min_diff_cost: int = 200
    min_step: int = 200
    lr_reduction_ratio: float = 0.5
    lr_min: float = 0.0025
    clip_factor: float = 5.0
    max_nan_retries: int = 10
    compile: bool = False
    hold_mode: str = "zoh"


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


def torque_channel(
    u_cmd: torch.Tensor, u_last: torch.Tensor, k: torch.Tensor | None, sigma: torch.Tensor | None,
    z: torch.Tensor | None, pulse: torch.Tensor | None, limit: float, u_from: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The simulator's torque path stepped at 2 ms for one held command (simulator.simulate: responsiveness ->
    torque noise -> clip -> pulse; ``u_last`` = the previous applied torque, pulse included). z, pulse [10, N].
    ``u_from`` (the previous command): the first-order hold, the command at sub-step j is (1 - a) u_from + a u_cmd,
    a = (j + 1) / 10 (as :func:`controllers.mcpilco.kernels.ramp_output` deploys it). Returns (mean applied torque over the 20 ms
    [N], last applied torque [N])."""
    acc = torch.zeros_like(u_cmd)
    ul = u_last
    for j in range(randomise.SUBSTEPS):
        uc = u_cmd
        if u_from is not None:
            a = (j + 1) / randomise.SUBSTEPS
            uc = (1.0 - a) * u_from + a * u_cmd
        nu = uc if k is None else ul + k * (uc - ul)
        if sigma is not None:
            nu = nu + sigma * z[j]
        nu = torch.clamp(nu, -limit, limit)
        if pulse is not None:
            nu = nu + pulse[j]
        acc = acc + nu
        ul = nu
    return acc / randomise.SUBSTEPS, ul


def make_robust_step(model: SpeedIntegrationModel, u_max: float, lc: float, weights: dict[str, float],
                     pattern: tuple[bool, ...], compile: bool = False, hold_mode: str = "zoh", n_head: int = 0) -> Callable:
    """One randomised particle step as a pure function (see :func:`rollout_cost`); ``pattern`` = which optional
    inputs are present (delay, velocity noise, torque channel, per-particle constants), part of the cache key;
    ``hold_mode`` ``ramp``: the torque channel always runs, from the particle's previous command ``u_prev``;
    ``n_head``: the number of balance-head tensors (0 or 2) that follow the policy's three arrays."""
    if hold_mode not in ("zoh", "ramp"):
        raise ValueError(f"hold_mode must be zoh or ramp, got {hold_mode!r}")
    ramp = hold_mode == "ramp"
    key = ("robust", u_max, lc, tuple(sorted(weights.items())), pattern, compile) + (("ramp",) if ramp else ()) + (
        (("head", n_head),) if n_head else ())
    cache = model.__dict__.setdefault("_step_cache", {})
    if key in cache:
        return cache[key]
    limit = float(model.params.torque_limit[model.active])
    Ts = model.config.Ts
    active = model.active

    def step(x, xh1, xh2, u_last, u_prev, mask, eps, dw, vs, vz, k, ts, tz, pulse, cst, log_ls, centers, weights_, *rest):
        head, gpt = rest[:n_head], rest[n_head:]
        xin = x
        if dw is not None:
            xin = dw[:, 0:1] * x + dw[:, 1:2] * xh1 + dw[:, 2:3] * xh2
        if vs is not None:
            xin = torch.cat([xin[:, :2], xin[:, 2:] + vs[:, None] * vz], 1)
        u = policy_apply(xin, log_ls, centers, weights_, u_max, mask, head)
        if ramp:
            ua, ul = torque_channel(u, u_last, k, ts, tz, pulse, limit, u_from=u_prev)
        elif k is not None or ts is not None or pulse is not None:
            ua, ul = torque_channel(u, u_last, k, ts, tz, pulse, limit)
        else:
            ua, ul = u, u
        c = None if cst is None else plant.PlantConstants(*cst)
        xn = model.step(x, ua, eps, gpt if gpt else None, c)
        cost = saturated_cost(xn, lc)
        if any(weights.values()):
            cost = cost + score_cost(x, xn, u, u_prev, ua, weights, Ts, active, lc)
        return xn, ul, u, cost.mean()

    fn = torch.compile(step, dynamic=False) if compile else step
    cache[key] = fn
    return fn


def make_step(model: SpeedIntegrationModel, u_max: float, lc: float, compile: bool = False, n_head: int = 0) -> Callable:
    """One particle time step as a pure function ``step(x, mask, eps, log_ls, centers, weights, *head,
    *gp_tensors) -> (x_next, mean cost of x_next)`` (``n_head`` balance-head tensors, 0 or 2); with ``compile`` it
    is ``torch.compile``-d once per model object and shape (about a minute; then ~4x faster than eager on the CPU).
    The GP tensors are arguments, so refitting the GP does not recompile."""
    key = (u_max, lc, compile) + ((("head", n_head),) if n_head else ())
    cache = model.__dict__.setdefault("_step_cache", {})
    if key in cache:
        return cache[key]

    def step(x, mask, eps, log_ls, centers, weights, *rest):
        head, gp_tensors = rest[:n_head], rest[n_head:]
        u = policy_apply(x, log_ls, centers, weights, u_max, mask, head)
        xn = model.step(x, u, eps, gp_tensors if gp_tensors else None)
        return xn, saturated_cost(xn, lc).mean()

    fn = torch.compile(step, dynamic=False) if compile else step
    cache[key] = fn
    return fn


def _model_noise_and_masks(N: int, H: int, nb: int, p_drop: float, gen: torch.Generator, dt) -> tuple:
    """The model noise eps [H-1, 2, N] and the dropout masks [H-1, N, nb] (scaled by 1/(1-p)), in this order."""
    eps = torch.randn(H - 1, 2, N, generator=gen, dtype=dt)
    if p_drop > 0.0:
        keep = torch.rand(H - 1, N, nb, generator=gen, dtype=dt) >= p_drop
        return eps, keep.to(dt) / (1.0 - p_drop)
    return eps, torch.ones(H - 1, N, nb, dtype=dt)


def rollout_cost(
    model: SpeedIntegrationModel,
    policy: TorchPolicy,
    x0: torch.Tensor,
    cfg: OptConfig,
    gen: torch.Generator,
    p_drop: float,
    return_states: bool = False,
    rand: dict | None = None,
    along: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """J = sum_t mean_n c(x_t^n) over H states of N particles; x0 [4]. Random numbers (initial states, model
    noise, dropout masks, then the randomisation draws) are drawn from ``gen`` up front. ``rand``: the robust
    variant's randomisation/cost dict (None: the report's rollout); ``along`` [K, 4]: states of the last real
    trial for the ``starts.along`` particles. Returns (J, states [H, N, 4] if requested)."""
    if rand is not None:
        return _rollout_cost_randomised(model, policy, x0, cfg, gen, p_drop, return_states, rand, along)
    if cfg.hold_mode != "zoh":
        raise ValueError("hold_mode ramp needs the randomised rollout (rand; randomise.all_off for none)")
    N, H = cfg.n_particles, cfg.horizon
    dt = x0.dtype
    x = x0[None, :] + math.sqrt(cfg.x0_var) * torch.randn(N, 4, generator=gen, dtype=dt)
    eps, masks = _model_noise_and_masks(N, H, policy.linear_weights.shape[0], p_drop, gen, dt)
    ll, c, w, *head = policy.parameters()
    step = make_step(model, policy.u_max, cfg.cost_lc, cfg.compile, len(head))
    gpt = model.gp.tensors() if model.gp is not None else ()
    cost = saturated_cost(x, cfg.cost_lc).mean()
    states = [x] if return_states else None
    for t in range(H - 1):
        x, ct = step(x, masks[t], eps[t], ll, c, w, *head, *gpt)
        cost = cost + ct
        if states is not None:
            states.append(x)
    return cost, (torch.stack(states, 0) if states is not None else None)


def _rollout_cost_randomised(model, policy, x0, cfg, gen, p_drop, return_states, rand, along):
    N, H = cfg.n_particles, cfg.horizon
    dt = x0.dtype
    x = randomise.start_states(rand, x0, cfg.x0_var, N, gen, along)
    eps, masks = _model_noise_and_masks(N, H, policy.linear_weights.shape[0], p_drop, gen, dt)
    d = randomise.draw(rand, model.params, N, H, model.config.Ts, gen)
    cst = None
    if d.constants is not None:
        cst = tuple(v if torch.is_tensor(v) else torch.full((N,), float(v), dtype=dt) for v in d.constants)
    pattern = (d.delay_w is not None, d.vel_sigma is not None, d.k is not None, d.torque_sigma is not None,
               d.pulse is not None, cst is not None)
    ll, c, w, *head = policy.parameters()
    step = make_robust_step(model, policy.u_max, cfg.cost_lc, rand["cost"], pattern, cfg.compile, cfg.hold_mode,
                            len(head))
    gpt = model.gp.tensors() if model.gp is not None else ()
    cost = saturated_cost(x, cfg.cost_lc).mean()
    states = [x] if return_states else None
    xh1 = xh2 = x
    zero = torch.zeros(N, dtype=dt)
    u_last, u_prev = zero, zero
    for t in range(H - 1):
        xn, u_last, u_prev, ct = step(
            x, xh1, xh2, u_last, u_prev, masks[t], eps[t], d.delay_w, d.vel_sigma,
            None if d.vel_z is None else d.vel_z[t], d.k, d.torque_sigma,
            None if d.torque_z is None else d.torque_z[t], None if d.pulse is None else d.pulse[t], cst,
            ll, c, w, *head, *gpt,
        )
        xh2, xh1, x = xh1, x, xn
        cost = cost + ct
        if states is not None:
            states.append(x)
    return cost, (torch.stack(states, 0) if states is not None else None)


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


def optimise_policy(
    model: SpeedIntegrationModel,
    policy: TorchPolicy,
    x0: np.ndarray,
    cfg: OptConfig,
    gen: torch.Generator,
    progress: Callable[[int, float, float], None] | None = None,
    rand: dict | None = None,
    along: np.ndarray | None = None,
    rollout: Callable[[TorchPolicy, torch.Generator, float], torch.Tensor] | None = None,
) -> dict[str, list[float]]:
    """Adam on J(theta) with the lr/dropout schedule; updates ``policy`` in place.

    Schedule: after ``min_step`` steps, when |r| < sigma_s for the last n_s steps, lr <- max(ratio lr, lr_min),
    sigma_s <- max(sigma_s/2, 0.01), p <- max(p - reduction, 0), a fresh Adam; at lr_min the optimisation stops.
    NaN guard: a non-finite cost or gradient is redrawn up to ``max_nan_retries`` times, then the last finite
    parameters are restored and Adam is reset. Gradients are clipped at ``clip_factor`` x the median of the last
    50 norms. ``progress(step, J, lr)`` is called every step. Returns traces of J, lr, p and gradient norm.
    ``rand``/``along``: the randomised rollout of the robust variant (see :func:`rollout_cost`); ``rollout``:
    another rollout ``rollout(policy, gen, p_drop) -> J`` instead (the global v3 particles, ``global_v3.py``).
    """
    x0t = torch.as_tensor(np.asarray(x0, dtype=float))
    along_t = None if along is None else torch.as_tensor(np.asarray(along, dtype=float))
    params = policy.trainable() if hasattr(policy, "trainable") else policy.parameters()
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
            if rollout is not None:
                J = rollout(policy, gen, p)
            else:
                J, _ = rollout_cost(model, policy, x0t, cfg, gen, p, rand=rand, along=along_t)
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
