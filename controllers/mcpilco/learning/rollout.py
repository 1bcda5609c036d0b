"""MC-PILCO's particle rollouts: Monte-Carlo simulation of N particles through the learnt model for H states with
the reparameterisation trick (Delta = mean + sqrt(latent var) eps), the policy under dropout, and the particle cost
J = sum over the states of the particle mean of the cost (:mod:`.costs`).

A rollout draws its random numbers from one generator in a fixed order: the start states (:mod:`.starts`), the
model noise and the dropout masks, then (with a particle distribution, :mod:`.randomise`) every particle's plant,
noise, responsiveness, delay and pulse. With every family off, no cost term and all particles hanging, the
randomised rollout computes the nominal one bit for bit (tests/test_mcpilco_randomise.py).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from controllers.mcpilco.learning import randomise
from controllers.mcpilco.learning.costs import AbsorbingRegion, saturated_cost, score_cost
from controllers.mcpilco.learning.optimise import OptConfig
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy, policy_apply
from simulator import plant


def rollout_cost(model: SpeedIntegrationModel, policy: TorchPolicy, starts, cfg: OptConfig, gen: torch.Generator,
                 p_drop: float, rand: dict | None = None, region: AbsorbingRegion | None = None,
                 return_states: bool = False) -> tuple[torch.Tensor, torch.Tensor | None]:
    """J over ``cfg.horizon`` states of the particles ``starts`` draws (``sample(cfg.n_particles, gen)``,
    :mod:`.starts`). ``rand``: a particle distribution (:mod:`.randomise`; None: the nominal particles and the
    saturated cost); ``region``: the absorbing switch region (nominal particles only). Returns (J, states
    [H, N, 4] if requested)."""
    x = starts.sample(cfg.n_particles, gen)
    N, H = x.shape[0], cfg.horizon
    eps, masks = _model_noise_and_masks(N, H, policy.linear_weights.shape[0], p_drop, gen, x.dtype)
    if rand is not None:
        if region is not None:
            raise ValueError("an absorbing region needs the nominal particles (no particle distribution)")
        return _randomised(model, policy, x, eps, masks, cfg, gen, return_states, rand)
    if cfg.hold_mode != "zoh":
        raise ValueError("hold_mode ramp needs a particle distribution (randomise.all_off for none)")
    if region is not None:
        costs, states = particle_costs(model, policy, x, cfg, gen, p_drop, region, (eps, masks))
        cost = costs[0].mean()
        for t in range(1, H):  # summed in the order of the nominal loop
            cost = cost + costs[t].mean()
        return cost, (states if return_states else None)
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


def particle_costs(model: SpeedIntegrationModel, policy: TorchPolicy, x: torch.Tensor, cfg: OptConfig,
                   gen: torch.Generator, p_drop: float, region: AbsorbingRegion | None = None,
                   draws: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The nominal rollout from the start states ``x`` [N, 4] per particle: (costs [H, N], states [H, N, 4]); with
    ``region`` each state's saturated cost times the particle's weight of not yet having entered the region (that
    state included). ``draws``: (model noise, dropout masks) already drawn from ``gen``."""
    N, H = x.shape[0], cfg.horizon
    eps, masks = draws if draws is not None else _model_noise_and_masks(N, H, policy.linear_weights.shape[0],
                                                                         p_drop, gen, x.dtype)
    ll, c, w, *head = policy.parameters()
    step = make_step(model, policy.u_max, cfg.cost_lc, cfg.compile, len(head))
    gpt = model.gp.tensors() if model.gp is not None else ()
    outside = None if region is None else 1.0 - region.inside(x)  # [N]: not yet absorbed
    costs = [saturated_cost(x, cfg.cost_lc) * (1.0 if outside is None else outside)]
    states = [x]
    for t in range(H - 1):
        x, _ = step(x, masks[t], eps[t], ll, c, w, *head, *gpt)
        if outside is not None:
            outside = outside * (1.0 - region.inside(x))
        costs.append(saturated_cost(x, cfg.cost_lc) * (1.0 if outside is None else outside))
        states.append(x)
    return torch.stack(costs, 0), torch.stack(states, 0)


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


def _randomised(model, policy, x, eps, masks, cfg, gen, return_states, rand):
    """The rollout with per-particle disturbances and score-following cost terms (:func:`rollout_cost`)."""
    N, H = x.shape[0], cfg.horizon
    dt = x.dtype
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


def torque_channel(
    u_cmd: torch.Tensor, u_last: torch.Tensor, k: torch.Tensor | None, sigma: torch.Tensor | None,
    z: torch.Tensor | None, pulse: torch.Tensor | None, limit: float, u_from: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The simulator's torque path stepped at 2 ms for one held command (simulator.simulate: responsiveness ->
    torque noise -> clip -> pulse; ``u_last`` = the previous applied torque, pulse included). z, pulse [10, N].
    ``u_from`` (the previous command): the first-order hold, the command at sub-step j is (1 - a) u_from + a u_cmd,
    a = (j + 1) / 10 (as :func:`controllers.mcpilco.deployment.kernels.ramp_output` deploys it). Returns (mean applied torque over the 20 ms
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
