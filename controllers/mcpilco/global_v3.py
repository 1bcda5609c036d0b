"""Global MC-PILCO for stage v3 (``python -m controllers.mcpilco.train --robot R --stage v3``; registry name
``mcpilco_global``): one policy that swings up from anywhere, since the v3 resets hand the pendulum over in random
poses (stages.md V3).

Differences from the v2 loop (:mod:`controllers.mcpilco.loop`), all settings in ``global_v3.yml``:

* **particles start from the whole state space** (:func:`start_states`), a mixture of
  - ``hanging``: x0 = 0 + N(0, x0_var) (the v3 run starts hanging);
  - ``pose``: q1, q2 ~ U[-pi, pi) as the v3 reset targets are drawn, velocities N(0, pose_velocity_sigma^2);
  - ``reset``: hand-over states of the v3 reset itself (:func:`reset_states`): the stage's PID with gravity
    compensation drives the plant from the top at rest (what a good controller holds before a reset; a fraction
    ``reset_from_top``) or from hanging at rest towards a target drawn like the stage's for ``reset_length`` s;
    the hand-over velocities are several rad/s (median |q1'| about 7 rad/s from the top), which poses at rest
    alone do not cover;
* the plant is the v3 stage's (the v2 nominal parameters, torque limit 6 Nm); the model (:class:`RK4PriorModel`)
  is the speed-integration GP model whose prior mean is the plant's velocity change over Ts by ``prior_substeps``
  RK4 steps with the torque held (instead of Ts q''(x): on 3 s of random 6 Nm torques the prior's residual RMS
  drops from 0.24 / 1.5 rad/s per step (pendubot / acrobot) to 4e-5 / 1e-3 with 2 substeps), so the model is
  good far from the data, at the hand-over speeds too;
* every real trial starts from a state drawn from the same mixture (seeded), so the data spread over the space;
* the kept policy: every trial's policy is rolled out in the model learnt from all data from ``check_particles``
  start states of a fixed generator (no interaction); the lowest mean cost is kept (``trials/`` has every trial);
* optional (``region_rho_factor``, default null = off): the deployment's LQR switch region is **absorbing** in the
  particle cost (:class:`AbsorbingRegion`): from the first state of a particle inside (y-g)^T S (y-g) <
  region_rho_factor x rho (the project's LQR S and computed ROA level rho of the stage's controller plant, the wrap
  of :func:`controllers.switching.in_region`), its per-step costs are the goal's (0), i.e. the LQR is assumed to
  hold it; the particles need not balance with the policy alone. The mask is hard (no gradient) or, with
  ``region_softness`` s > 0, the product of 1 - sigmoid((level - V) / (s level)) over the states so far.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from importlib import resources
from typing import Any

import numpy as np
import torch
import yaml

from controllers.mcpilco.loop import HOLD, LoopConfig, _Sequence, real_cost, trial_summary
from controllers.mcpilco.model import ModelConfig, SpeedIntegrationModel
from controllers.mcpilco.particles import (
    OptConfig,
    _model_noise_and_masks,
    make_step,
    optimise_policy,
    saturated_cost,
)
from controllers.mcpilco.policy import NumpyPolicy, TorchPolicy
from simulator import plant
from simulator.stage import load_stage

SETTINGS_FILE = "global_v3.yml"
START_KINDS = ("hanging", "pose", "reset")
CHECK_SEED = 900_019  # generator of the in-model check of every trial's policy (not a benchmark stream)


@dataclasses.dataclass
class Starts:
    """Start-state mixture: fractions of ``hanging``, ``pose`` and ``reset`` particles (sum 1)."""

    hanging: float = 0.15
    pose: float = 0.35
    reset: float = 0.5
    pose_velocity_sigma: float = 1.0
    reset_pool: int = 2000  # hand-over states simulated once per training run (resampled per rollout)
    reset_from_top: float = 0.75  # of the pool, from the top at rest (the rest from hanging at rest)
    reset_sigma: tuple[float, float, float, float] = (0.02, 0.02, 0.2, 0.2)

    def __post_init__(self) -> None:
        fr = [self.hanging, self.pose, self.reset]
        if any(not (0.0 <= f <= 1.0) for f in fr) or abs(sum(fr) - 1.0) > 1e-9:
            raise ValueError(f"starts: hanging + pose + reset must be fractions summing to 1, got {fr}")
        self.reset_sigma = tuple(float(v) for v in self.reset_sigma)


@dataclasses.dataclass
class GlobalConfig:
    """The loop settings (:class:`LoopConfig`, stage v3) plus the start mixture and the check."""

    loop: LoopConfig
    starts: Starts
    check_particles: int = 1000
    prior_substeps: int = 2
    region_rho_factor: float | None = None  # the absorbing LQR region in the particle cost (None: off)
    region_softness: float = 0.0  # 0: hard mask; s > 0: sigmoid mask of width s x the level

    def __post_init__(self) -> None:
        if self.region_rho_factor is not None and not (float(self.region_rho_factor) > 0.0):
            raise ValueError(f"region_rho_factor must be positive or null, got {self.region_rho_factor}")
        if not (float(self.region_softness) >= 0.0):
            raise ValueError(f"region_softness must be >= 0, got {self.region_softness}")

    def to_dict(self) -> dict[str, Any]:
        out = {**self.loop.to_dict(), "starts": dataclasses.asdict(self.starts), "check_particles": self.check_particles,
               "prior_substeps": self.prior_substeps}
        if self.region_rho_factor is not None:  # records of runs without the option stay as they were
            out.update(region_rho_factor=self.region_rho_factor, region_softness=self.region_softness)
        return out


def settings(robot: str, overrides: dict[str, Any] | None = None) -> GlobalConfig:
    """``global_v3.yml`` (``common``, then the robot's entry, then ``overrides`` with the same layout)."""
    raw = yaml.safe_load(resources.files("controllers.mcpilco").joinpath(SETTINGS_FILE).read_text())
    values: dict[str, Any] = {}
    for part in (raw.get("common") or {}, raw.get(robot) or {}, overrides or {}):
        for key, value in part.items():
            values[key] = {**values.get(key, {}), **value} if isinstance(value, dict) else value
    model = ModelConfig(**values.pop("model", {}))
    opt = OptConfig(**values.pop("opt", {}))
    starts = Starts(**values.pop("starts", {}))
    check = int(values.pop("check_particles", 1000))
    substeps = int(values.pop("prior_substeps", 2))
    region = values.pop("region_rho_factor", None)
    softness = float(values.pop("region_softness", 0.0))
    if "steps" in values:
        values["steps"] = tuple(int(v) for v in values["steps"])
    loop = LoopConfig(robot=robot, stage="v3", model=model, opt=opt, **values)
    return GlobalConfig(loop=loop, starts=starts, check_particles=check, prior_substeps=substeps,
                        region_rho_factor=None if region is None else float(region), region_softness=softness)


class RK4PriorModel(SpeedIntegrationModel):
    """:class:`SpeedIntegrationModel` with the prior mean q'(t + Ts) - q'(t) of ``substeps`` RK4 steps of the
    plant's equations (torque held over Ts); the GPs model the residual as before."""

    def __init__(self, params, config: ModelConfig | None = None, substeps: int = 2):
        super().__init__(params, config)
        self.substeps = int(substeps)

    def prior_mean(self, x: torch.Tensor, u: torch.Tensor, c=None) -> torch.Tensor:
        c = self.c if c is None else c
        zero = torch.zeros_like(u)
        u1, u2 = (u, zero) if self.active == 0 else (zero, u)
        h = self.config.Ts / self.substeps

        def f(q1, q2, v1, v2):
            a1, a2 = plant.accelerations(q1, q2, v1, v2, u1, u2, c, torch)
            return v1, v2, a1, a2

        s = (x[:, 0], x[:, 1], x[:, 2], x[:, 3])
        for _ in range(self.substeps):
            k1 = f(*s)
            k2 = f(*(a + 0.5 * h * b for a, b in zip(s, k1)))
            k3 = f(*(a + 0.5 * h * b for a, b in zip(s, k2)))
            k4 = f(*(a + h * b for a, b in zip(s, k3)))
            s = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
        return torch.stack([s[2] - x[:, 2], s[3] - x[:, 3]], 0)


# ------------------------------------------------------------------------------------------------ start states
def reset_states(robot: str, n: int, rng: np.random.Generator, stage: str = "v3", x0=(math.pi, 0.0, 0.0, 0.0)) -> np.ndarray:
    """[n, 4] hand-over states of the v3 reset (module docstring): from ``x0``, the stage's reset
    (:class:`scoring.v3_resets.ResetController`, a fresh PID per run: the stage's never-cleared error history
    is not carried over) towards a target drawn like the stage's, for its reset length; the state at the first
    step back to the controller under test."""
    from scoring.v3_resets import ResetController, ResetSchedule
    from simulator.controller import ZeroController
    from simulator.simulate import SimConfig, simulate_batch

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


def reset_pool(robot: str, starts: Starts, rng: np.random.Generator, stage: str = "v3") -> np.ndarray:
    """[reset_pool, 4]: :func:`reset_states` from the top (``reset_from_top`` of them), then from hanging."""
    n_top = round(starts.reset_from_top * starts.reset_pool)
    parts = [reset_states(robot, n_top, rng, stage, (math.pi, 0.0, 0.0, 0.0)) if n_top else np.zeros((0, 4)),
             reset_states(robot, starts.reset_pool - n_top, rng, stage, (0.0, 0.0, 0.0, 0.0))
             if starts.reset_pool > n_top else np.zeros((0, 4))]
    return np.concatenate(parts, 0)


def start_states(starts: Starts, pool: torch.Tensor, N: int, x0_var: float, gen: torch.Generator) -> torch.Tensor:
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
        """The region of ``deploy.build`` for the stage's controller plant: LQR of ``lqr.yml``, ROA level of
        :func:`controllers.roa.region_of_attraction`, times ``rho_factor``."""
        from controllers.lqr import LQRController
        from controllers.registry import controller_config
        from controllers.roa import region_of_attraction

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


def rollout_cost_global(model: SpeedIntegrationModel, policy: TorchPolicy, x: torch.Tensor, cfg: OptConfig,
                        gen: torch.Generator, p_drop: float, region: AbsorbingRegion | None = None) -> torch.Tensor:
    """J = sum over the H states of the particle mean of the saturated cost, from the start states ``x`` [N, 4].
    ``region``: absorbing (module docstring): a state's cost is weighted by the particle's probability of not yet
    having entered it, i.e. the cost from the first state inside on is the goal's (0)."""
    N, H = x.shape[0], cfg.horizon
    eps, masks = _model_noise_and_masks(N, H, policy.linear_weights.shape[0], p_drop, gen, x.dtype)
    step = make_step(model, policy.u_max, cfg.cost_lc, cfg.compile)
    gpt = model.gp.tensors() if model.gp is not None else ()
    ll, c, w = policy.parameters()
    if region is None:
        cost = saturated_cost(x, cfg.cost_lc).mean()
        for t in range(H - 1):
            x, ct = step(x, masks[t], eps[t], ll, c, w, *gpt)
            cost = cost + ct
        return cost
    costs = particle_costs(model, policy, x, cfg, gen, p_drop, region, (eps, masks))[0]
    cost = costs[0].mean()
    for t in range(1, H):  # summed in the order of the loop above
        cost = cost + costs[t].mean()
    return cost


def particle_costs(model: SpeedIntegrationModel, policy: TorchPolicy, x: torch.Tensor, cfg: OptConfig,
                   gen: torch.Generator, p_drop: float, region: AbsorbingRegion | None = None,
                   draws: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The rollout of :func:`rollout_cost_global` per particle: (costs [H, N], states [H, N, 4]); with ``region``
    each state's saturated cost times the particle's weight of not yet having entered the region (that state
    included). ``draws``: (model noise, dropout masks) already drawn from ``gen``."""
    N, H = x.shape[0], cfg.horizon
    eps, masks = draws if draws is not None else _model_noise_and_masks(N, H, policy.linear_weights.shape[0],
                                                                         p_drop, gen, x.dtype)
    step = make_step(model, policy.u_max, cfg.cost_lc, cfg.compile)
    gpt = model.gp.tensors() if model.gp is not None else ()
    ll, c, w = policy.parameters()
    outside = None if region is None else 1.0 - region.inside(x)  # [N]: not yet absorbed
    costs = [saturated_cost(x, cfg.cost_lc) * (1.0 if outside is None else outside)]
    states = [x]
    for t in range(H - 1):
        x, _ = step(x, masks[t], eps[t], ll, c, w, *gpt)
        if outside is not None:
            outside = outside * (1.0 - region.inside(x))
        costs.append(saturated_cost(x, cfg.cost_lc) * (1.0 if outside is None else outside))
        states.append(x)
    return torch.stack(costs, 0), torch.stack(states, 0)


def _rollout(gcfg: GlobalConfig, model, pool, opt: OptConfig, region: AbsorbingRegion | None = None):
    def rollout(policy, gen, p_drop):
        x = start_states(gcfg.starts, pool, opt.n_particles, opt.x0_var, gen)
        return rollout_cost_global(model, policy, x, opt, gen, p_drop, region)

    return rollout


# ------------------------------------------------------------------------------------------------ the loop
def run_trial_from(fn: Callable[[np.ndarray], np.ndarray], params, seconds: float, x0: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`controllers.mcpilco.loop.run_trial` from the start state ``x0``."""
    from controllers.mcpilco.deploy import PolicyController
    from simulator.simulate import SimConfig, simulate

    active = 0 if params.actuation[0] == 1.0 else 1
    ctrl = PolicyController(fn, active=active, hold=HOLD)
    traj = simulate(ctrl, params, config=SimConfig(t_final=seconds, x0=tuple(float(v) for v in x0)))
    K = len(traj.U) // HOLD
    return {"X": traj.X[: K * HOLD + 1 : HOLD].copy(), "U": traj.U[: K * HOLD : HOLD, active].copy(),
            "T500": traj.T, "X500": traj.X}


def learn_global(gcfg: GlobalConfig, seed: int, log: Callable[[str], None] = print,
                 progress: Callable[[int, int, float], None] | None = None) -> dict[str, Any]:
    """The global loop (module docstring); the same return layout as :func:`controllers.mcpilco.loop.learn`."""
    cfg = gcfg.loop
    t_start = time.perf_counter()
    ss = np.random.SeedSequence(seed)
    rng_model, rng_starts, rng_pool, rng_explore = (np.random.default_rng(s) for s in ss.spawn(4))
    gen = torch.Generator().manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] % (2**63)))
    params = load_stage(cfg.stage).robot_parameters(cfg.robot)
    pool = torch.as_tensor(reset_pool(cfg.robot, gcfg.starts, rng_pool, cfg.stage))
    log(f"reset hand-over pool: {len(pool)} states, median |q1'| {float(pool[:, 2].abs().median()):.1f} rad/s, "
        f"|q2'| {float(pool[:, 3].abs().median()):.1f} rad/s")
    region = None
    if gcfg.region_rho_factor is not None:
        region = AbsorbingRegion.for_robot(cfg.robot, gcfg.region_rho_factor, gcfg.region_softness, cfg.stage)
        log(f"absorbing LQR region in the particle cost: level {region.level:.4g} ({gcfg.region_rho_factor:g} x ROA), "
            f"softness {gcfg.region_softness:g}")
    data: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def add(trial: dict[str, np.ndarray]) -> None:
        data.append((trial["X"][:-1], trial["U"], trial["X"][1:]))

    def stacked() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(np.concatenate([d[i] for d in data]) for i in range(3))  # type: ignore[return-value]

    n_explore = round(cfg.explore_seconds / cfg.model.Ts)
    explore = run_trial_from(_Sequence(rng_explore.uniform(-cfg.u_max, cfg.u_max, n_explore)), params,
                             cfg.explore_seconds, np.zeros(4))
    add(explore)
    interaction = cfg.explore_seconds
    log(f"exploration: {cfg.explore_seconds:.1f} s, max height {trial_summary(explore, params)['max_height']:.3f} m")
    policy = TorchPolicy.random(cfg.n_basis, cfg.u_max, gen)
    if cfg.init_policy:  # warm start (e.g. the report variant's policy; its u_M must be this run's)
        from controllers.mcpilco.io import load_policy

        init_arrays, _ = load_policy(cfg.init_policy)
        policy = TorchPolicy(*(torch.as_tensor(init_arrays[key]) for key in ("log_lengthscales", "centers",
                                                                                "linear_weights")), cfg.u_max)
        log(f"initial policy {cfg.init_policy}")
    model = RK4PriorModel(params, cfg.model, gcfg.prior_substeps)
    history: list[dict[str, Any]] = []
    trial_arrays: list[dict[str, np.ndarray]] = []
    for k in range(cfg.n_trials):
        t0 = time.perf_counter()
        stats = model.fit(*stacked(), rng_model)
        t_fit = time.perf_counter() - t0
        log(f"trial {k + 1}: model n={stats['n']:.0f} prior_rms={stats['prior_rms']:.4g} gp_rms={stats['gp_rms']:.4g} "
            f"fit {t_fit:.1f} s")
        opt = dataclasses.replace(cfg.opt, max_steps=cfg.steps[min(k, len(cfg.steps) - 1)])

        def prog(step: int, J: float, lr: float, k: int = k) -> None:
            if progress is not None:
                progress(k + 1, step, J)

        t0 = time.perf_counter()
        trace = optimise_policy(model, policy, np.zeros(4), opt, gen, prog, rollout=_rollout(gcfg, model, pool, opt, region))
        t_opt = time.perf_counter() - t0
        arrays = policy.arrays()
        x0 = start_states(gcfg.starts, pool, 1, opt.x0_var,
                          torch.Generator().manual_seed(int(rng_starts.integers(2**62))))[0].numpy()
        run = run_trial_from(NumpyPolicy.from_arrays(arrays, cfg.u_max), params, cfg.trial_seconds, x0)
        add(run)
        interaction += cfg.trial_seconds
        J = trace["J"]
        entry = {"trial": k + 1, "model": stats, "steps": len(J), "J_first": J[0] if J else float("nan"),
                 "J_last_mean10": float(np.mean(J[-10:])) if J else float("nan"), "x0": [float(v) for v in x0],
                 "real_cost": real_cost(run["X"], cfg.opt.cost_lc, cfg.opt.horizon), **trial_summary(run, params),
                 "fit_seconds": t_fit, "opt_seconds": t_opt}
        history.append(entry)
        trial_arrays.append(arrays)
        log(f"trial {k + 1}: {len(J)} steps in {t_opt:.0f} s, J {entry['J_first']:.2f} -> {entry['J_last_mean10']:.2f}; "
            f"real run from {np.round(x0, 2).tolist()}: cost {entry['real_cost']:.2f}, t_up {entry['t_up']:.2f} s")
    # in-model check of every trial's policy from the same fixed particles, in the model of all data
    model.fit(*stacked(), rng_model)
    check = dataclasses.replace(cfg.opt, n_particles=gcfg.check_particles, compile=False)
    best: tuple[float, int] | None = None
    for k, arrays in enumerate(trial_arrays):
        pol = TorchPolicy(*(torch.as_tensor(arrays[key]) for key in ("log_lengthscales", "centers", "linear_weights")),
                          cfg.u_max)
        g = torch.Generator().manual_seed(CHECK_SEED)
        with torch.no_grad():
            J = float(rollout_cost_global(model, pol, start_states(gcfg.starts, pool, check.n_particles, check.x0_var, g),
                                          check, g, 0.0, region))
        history[k]["model_check_cost"] = J
        log(f"in-model check, trial {k + 1}: global particle cost {J:.2f}")
        if best is None or J < best[0]:
            best = (J, k)
    assert best is not None
    log(f"chosen policy: trial {best[1] + 1}")
    return {"arrays": trial_arrays[best[1]], "chosen_trial": best[1] + 1, "trial_arrays": trial_arrays,
            "history": history, "interaction_seconds": interaction, "wall_seconds": time.perf_counter() - t_start,
            "params": params}


# ------------------------------------------------------------------------------------------------ CLI (train.py)
def train_main(robot: str, seed: int, out, command: str, no_compile: bool = False,
               overrides: dict[str, Any] | None = None, init=None) -> dict[str, Any]:
    """``train.py --stage v3``: learn, then write ``policy.npz`` + ``.json`` (training record), every trial's
    policy under ``trials/`` and ``train.log`` into ``out`` (default ``trained_policies/<robot>/global``).
    ``init``: start from that policy file (the report variant's; wall time and interaction of its training are added
    to the record)."""
    import hashlib
    from pathlib import Path

    from controllers.mcpilco.io import git_commit, save_policy

    gcfg = settings(robot, overrides)
    init_meta: dict[str, Any] = {}
    if init is not None:
        from controllers.mcpilco.io import load_policy

        _, init_meta = load_policy(init)
        gcfg.loop.init_policy = str(init)
    if no_compile:
        gcfg.loop.opt = dataclasses.replace(gcfg.loop.opt, compile=False)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from controllers.mcpilco.trainlog import training_log

    with (out / "train.log").open("w") as log_file:
        bar, log, progress = training_log(log_file, f"{robot} v3")
        log(f"command: {command}")
        result = learn_global(gcfg, seed, log=log, progress=progress)
        bar.close()
        cfg = gcfg.loop
        meta = {"u_max": cfg.u_max, "robot": robot, "variant": "global", "stage": "v3",
                "active_joint": 0 if robot == "pendubot" else 1, "control_period_s": cfg.model.Ts,
                "training_command": command, "seed": seed,
                "wall_time_s": round(result["wall_seconds"] + float(init_meta.get("wall_time_s", 0.0)), 1),
                "interaction_s": result["interaction_seconds"] + float(init_meta.get("interaction_s", 0.0)),
                "own_wall_time_s": round(result["wall_seconds"], 1), "own_interaction_s": result["interaction_seconds"],
                "init_policy": None if init is None else {"path": str(init), "training_command":
                                                          init_meta.get("training_command"),
                                                          "commit": init_meta.get("commit"),
                                                          "sha256": hashlib.sha256(Path(init).read_bytes()).hexdigest()},
                "commit": git_commit(),
                "chosen_trial": result["chosen_trial"], "config": gcfg.to_dict(), "history": result["history"]}
        save_policy(out / "policy.npz", result["arrays"], meta)
        for k, arrays in enumerate(result["trial_arrays"], 1):
            save_policy(out / "trials" / f"trial_{k}.npz", arrays, {"u_max": cfg.u_max, "trial": k, "seed": seed})
        log(f"saved {out / 'policy.npz'} (wall {meta['wall_time_s']:.0f} s, interaction {meta['interaction_s']:.1f} s)")
    return meta
