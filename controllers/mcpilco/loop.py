"""The MC-PILCO learning loop on the project's own simulator.

1. exploration trial: uniform random torques in [-u_M, u_M], a new value every Ts;
2. for each trial: model learning (GPs on all data so far) -> policy update (particles, warm-started policy) ->
   the policy runs on the 500 Hz RK4 simulator (stage-v2 nominal plant) with a zero-order hold of Ts (10 steps);
   all data are kept.

Data are sampled at the control instants: x_k = X[10 k], u_k the held torque, next state x_{k+1}. With
``opt.hold_mode`` ``ramp`` (first-order hold) every real trial ramps the commands and u_k is the mean applied
torque over the 20 ms (0.45 u_{k-1} + 0.55 u_k of the commands), the torque the particles' model gets, too.
The returned policy is the one whose *real* trial had the lowest cost (the same saturated cost as in the
particles, on the 50 Hz samples of the trial), so a late trial that got worse does not replace a better one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from controllers.mcpilco.deploy import PolicyController
from controllers.mcpilco.model import ModelConfig, SpeedIntegrationModel
from controllers.mcpilco.particles import OptConfig, optimise_policy, rollout_cost
from controllers.mcpilco.policy import NumpyPolicy, TorchPolicy
from simulator import plant
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage

HOLD = 10  # simulator steps per control period
CHECK_SEED = 900_009  # generator seed of the robust variant's in-model policy check (not a benchmark stream)


@dataclasses.dataclass
class LoopConfig:
    """Everything one training run needs. Times in s; ``steps`` = max optimisation steps per trial (the last
    entry repeats). ``n_starts`` > 1: before the first trial, that many random policies are each optimised for
    ``start_steps`` steps and the one with the lowest cost (mean of its last 10 steps) is kept (multi-start against
    the local minima of slow swing-ups)."""

    robot: str = "pendubot"
    stage: str = "v2"
    u_max: float = 1.5
    n_basis: int = 200
    explore_seconds: float = 3.0
    trial_seconds: float = 3.0
    n_trials: int = 5
    steps: tuple[int, ...] = (600, 400)
    n_starts: int = 1
    start_steps: int = 150
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    opt: OptConfig = dataclasses.field(default_factory=OptConfig)
    #: robust variant: the randomisation/cost dict of ``robust.yml`` (None: the report's particles and cost)
    randomise: dict[str, Any] | None = None
    #: robust variant: particles and seed of the final in-model check of every trial's policy (see :func:`learn`)
    check_particles: int = 400
    #: robust variant: the first this many trials optimise with the randomisation probabilities halved and without
    #: the score-cost terms (a curriculum: find the swing-up first, then make it robust and cheap)
    curriculum_trials: int = 0
    #: robust variant: start from this policy file (the report variant's policy) instead of a random policy; its
    #: policy is run once on the simulator after the exploration (a data trial), and no multi-start is done
    init_policy: str | None = None
    #: robust variant: add a balance head to the policy (controllers.mcpilco.policy; the dict of
    #: train.load_head_config: ``sigma`` [4] gate widths, ``freeze_rbf`` / ``freeze_widths``, ``init_lqr``). The gain
    #: starts at 0, or with ``init_lqr`` at the learnt model's LQR after the first fit; an initial policy that has a
    #: head already keeps it. None: the plain policy.
    balance_head: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict; the hold mode (``opt.hold_mode``) as the top-level ``hold_mode``."""
        out = dataclasses.asdict(self)
        out["hold_mode"] = out["opt"].pop("hold_mode")
        return out


class _Sequence:
    """Open-loop torques, one value per call (the hold controller calls it once per control period)."""

    def __init__(self, values: np.ndarray):
        self.values = values
        self.k = 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        v = self.values[min(self.k, len(self.values) - 1)]
        self.k += 1
        return np.full(len(X), v)


def run_trial(fn: Callable[[np.ndarray], np.ndarray], params, seconds: float, hold_mode: str = "zoh") -> dict[str, np.ndarray]:
    """Run ``fn`` (states [n, 4] -> active torques [n]) on the simulator for ``seconds`` with the 50 Hz hold
    (``hold_mode`` zoh or ramp). Returns the 50 Hz samples: X [K+1, 4], U [K] (zoh: the held torque; ramp: the
    mean applied torque of each 20 ms) and the full 500 Hz trajectory (T, X500)."""
    active = 0 if params.actuation[0] == 1.0 else 1
    ctrl = PolicyController(fn, active=active, hold=HOLD, mode=hold_mode)
    traj = simulate(ctrl, params, config=SimConfig(t_final=seconds))
    K = len(traj.U) // HOLD
    if hold_mode == "zoh":
        U = traj.U[: K * HOLD : HOLD, active].copy()
    else:
        U = traj.U[: K * HOLD, active].reshape(K, HOLD).mean(axis=1)
    return {
        "X": traj.X[: K * HOLD + 1 : HOLD].copy(),
        "U": U,
        "T500": traj.T,
        "X500": traj.X,
    }


def real_cost(X: np.ndarray, lc: float, H: int) -> float:
    """The particles' saturated cost summed over the first H 50 Hz samples of a real trial."""
    Xh = X[:H]
    d2 = (np.abs(Xh[:, 0]) - math.pi) ** 2 + Xh[:, 1] ** 2
    return float((1.0 - np.exp(-d2 / lc)).sum())


def trial_summary(trial: dict[str, np.ndarray], params) -> dict[str, float]:
    """Max end-effector height [m] and the first time above 0.9 (l1 + l2) = 0.45 m [s] (nan if never)."""
    h = plant.end_effector_height(trial["X500"], params)
    up = np.flatnonzero(h > 0.9 * (params.l1 + params.l2))
    return {"max_height": float(h.max()), "t_up": float(trial["T500"][up[0]]) if len(up) else float("nan")}


def _multi_start(cfg: LoopConfig, model, first: TorchPolicy, gen: torch.Generator, log, prog, along=None) -> TorchPolicy:
    """Optimise ``cfg.n_starts`` random policies (``first`` and new ones) for ``start_steps``; return the best."""
    short = dataclasses.replace(cfg.opt, max_steps=cfg.start_steps, min_step=cfg.start_steps)
    best: tuple[float, TorchPolicy] | None = None
    for k in range(cfg.n_starts):
        cand = first if k == 0 else TorchPolicy.random(cfg.n_basis, cfg.u_max, gen)
        if k and cfg.balance_head is not None:
            cand = TorchPolicy.from_arrays(with_balance_head(cand.arrays(), cfg.balance_head), cfg.u_max,
                                           **_freeze(cfg))
        trace = optimise_policy(model, cand, np.zeros(4), short, gen, prog, rand=cfg.randomise, along=along)
        score = float(np.mean(trace["J"][-10:]))
        log(f"start {k + 1}/{cfg.n_starts}: J {trace['J'][0]:.2f} -> {score:.2f}")
        if best is None or score < best[0]:
            best = (score, cand)
    assert best is not None
    return best[1]


def _freeze(cfg: LoopConfig) -> dict[str, bool]:
    """The balance head's freeze flags of ``cfg`` as TorchPolicy keyword arguments (all False without a head)."""
    head = cfg.balance_head or {}
    return {"freeze_rbf": bool(head.get("freeze_rbf", False)), "freeze_widths": bool(head.get("freeze_widths", False)),
            "freeze_gain": bool(head.get("freeze_gain", False))}


def with_balance_head(arrays: dict[str, np.ndarray], head: dict[str, Any]) -> dict[str, np.ndarray]:
    """``arrays`` with a balance head: kept where the file has one, else gain 0 and gate widths ``head['sigma']``."""
    from controllers.mcpilco.policy import HEAD_KEYS

    if HEAD_KEYS[0] in arrays:
        return dict(arrays)
    sigma = np.asarray(head["sigma"], dtype=float)
    return {**arrays, "balance_gain": np.zeros(4), "balance_log_width": np.log(sigma)}


def model_lqr_gain(model: SpeedIntegrationModel, Q, R: float) -> np.ndarray:
    """The balance head's initial gain from the *learnt* model: the model's mean 20 ms transition linearised at
    the upright (autograd), then the discrete-time LQR with state weights ``Q`` [4] and torque weight ``R``.
    Returns k [4] with u = k.e, e = x - [pi, 0, 0, 0] (k = -K)."""
    import scipy.linalg

    xs = torch.tensor([[math.pi, 0.0, 0.0, 0.0]], dtype=torch.float64)
    us = torch.zeros(1, dtype=torch.float64)

    gpt = model.gp.tensors() if model.gp is not None else None

    def f(x, u):
        return model.step(x[None, :], u, None, gpt)[0]

    A, B = torch.autograd.functional.jacobian(f, (xs[0], us))
    A, B = A.detach().numpy(), B.detach().numpy().reshape(4, 1)
    Qm, Rm = np.diag(np.asarray(Q, dtype=float)), np.array([[float(R)]])
    P = scipy.linalg.solve_discrete_are(A, B, Qm, Rm)
    K = np.linalg.solve(Rm + B.T @ P @ B, B.T @ P @ A)
    return -K[0]


def curriculum(rand: dict[str, Any]) -> dict[str, Any]:
    """The early trials' randomisation: every family's probability halved, no score-cost terms."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in rand.items()}
    for fam in ("params", "velocity_noise", "torque_noise", "responsiveness", "delay", "pulses"):
        out[fam]["probability"] = 0.5 * out[fam]["probability"]
    out["cost"] = {k: 0.0 for k in out["cost"]}
    return out


def _choose_in_model(cfg, params, data_X, data_U, data_Xn, trial_arrays, history, rng, log, first=1):
    """Robust variant: the policy of every trial whose real run got the end effector above 0.45 m is rolled out
    in the model learnt from *all* data with randomised particles (``check_particles``, generator seeded from a
    fixed validation seed, no interaction); the one with the lowest mean cost is kept. Returns (cost, arrays,
    trial) or None if no trial reached the top."""
    model = SpeedIntegrationModel(params, cfg.model)
    model.fit(np.concatenate(data_X), np.concatenate(data_U), np.concatenate(data_Xn), rng)
    ocfg = dataclasses.replace(cfg.opt, n_particles=cfg.check_particles, compile=False)
    along = torch.as_tensor(data_X[-1])
    best = None
    for k, (arrays, entry) in enumerate(zip(trial_arrays, history), first):
        if not math.isfinite(entry["t_up"]) and not entry.get("initial"):
            continue
        pol = TorchPolicy.from_arrays(arrays, cfg.u_max)
        with torch.no_grad():
            J, _ = rollout_cost(model, pol, torch.zeros(4, dtype=torch.float64), ocfg,
                                torch.Generator().manual_seed(CHECK_SEED), 0.0, rand=cfg.randomise, along=along)
        entry["model_check_cost"] = float(J)
        log(f"in-model check, trial {k}: randomised particle cost {float(J):.2f}")
        if best is None or float(J) < best[0]:
            best = (float(J), arrays, k)
    return best


def learn(
    cfg: LoopConfig,
    seed: int,
    log: Callable[[str], None] = print,
    progress: Callable[[int, int, float], None] | None = None,
) -> dict[str, Any]:
    """Run the whole loop. ``progress(trial, step, J)`` per optimisation step. Returns the chosen policy arrays
    (and those of every trial), the history per trial, the interaction time [s] and the wall time [s]."""
    t_start = time.perf_counter()
    ss = np.random.SeedSequence(seed)
    rng = np.random.default_rng(ss.spawn(1)[0])
    gen = torch.Generator().manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] % (2**63)))
    params = load_stage(cfg.stage).robot_parameters(cfg.robot)
    Ts = cfg.model.Ts
    data_X: list[np.ndarray] = []
    data_U: list[np.ndarray] = []
    data_Xn: list[np.ndarray] = []

    def add(trial: dict[str, np.ndarray]) -> None:
        data_X.append(trial["X"][:-1])
        data_U.append(trial["U"])
        data_Xn.append(trial["X"][1:])

    n_explore = round(cfg.explore_seconds / Ts)
    hm = cfg.opt.hold_mode
    explore = run_trial(_Sequence(rng.uniform(-cfg.u_max, cfg.u_max, n_explore)), params, cfg.explore_seconds, hm)
    add(explore)
    interaction = cfg.explore_seconds
    log(f"exploration: {cfg.explore_seconds:.1f} s, max height {trial_summary(explore, params)['max_height']:.3f} m")

    policy = TorchPolicy.random(cfg.n_basis, cfg.u_max, gen)
    if cfg.balance_head is not None and not cfg.init_policy:
        policy = TorchPolicy.from_arrays(with_balance_head(policy.arrays(), cfg.balance_head), cfg.u_max,
                                         **_freeze(cfg))
    if cfg.init_policy:
        from controllers.mcpilco.io import load_policy

        init_arrays, _ = load_policy(cfg.init_policy)
        if cfg.balance_head is not None:
            init_arrays = with_balance_head(init_arrays, cfg.balance_head)
        policy = TorchPolicy.from_arrays(init_arrays, cfg.u_max,
                                         **_freeze(cfg))
        first = run_trial(NumpyPolicy.from_arrays(init_arrays, cfg.u_max), params, cfg.trial_seconds, hm)
        add(first)
        interaction += cfg.trial_seconds
        log(f"initial policy {cfg.init_policy} at u_M {cfg.u_max}: {cfg.trial_seconds:.1f} s, "
            f"t_up {trial_summary(first, params)['t_up']:.2f} s")
    model = SpeedIntegrationModel(params, cfg.model)
    history: list[dict[str, Any]] = []
    best: tuple[float, dict[str, np.ndarray], int] | None = None
    trial_arrays: list[dict[str, np.ndarray]] = []
    initial_candidate: dict[str, np.ndarray] | None = None
    for trial_k in range(cfg.n_trials):
        t0 = time.perf_counter()
        stats = model.fit(np.concatenate(data_X), np.concatenate(data_U), np.concatenate(data_Xn), rng)
        t_fit = time.perf_counter() - t0
        log(f"trial {trial_k + 1}: model n={stats['n']:.0f} prior_rms={stats['prior_rms']:.4g} "
            f"gp_rms={stats['gp_rms']:.4g} sigma_n=({stats['sigma_n0']:.3g}, {stats['sigma_n1']:.3g}) "
            f"M={stats['inducing']:.0f} fit {t_fit:.1f} s")
        head_init = (cfg.balance_head or {}).get("init_lqr")
        if trial_k == 0 and head_init and policy.head and not float(torch.abs(policy.head[0].detach()).max()):
            from controllers.mcpilco.policy import GAIN_SCALE

            prior = head_init.get("model", "learnt") == "prior"  # the prior mean alone: the GP left out
            k0 = model_lqr_gain(SpeedIntegrationModel(params, cfg.model) if prior else model, head_init["Q"],
                                head_init["R"])
            with torch.no_grad():
                policy.head[0].copy_(torch.as_tensor(k0) / GAIN_SCALE)
            which = "the prior-mean model's" if prior else "the learnt model's"
            log(f"balance head: initial gain from {which} LQR at the top: {np.round(k0, 2).tolist()}")
            # the head's initial policy is a candidate of the in-model check too (as trial 0, without a real run
            # of its own: its swing-up part is the initial policy's, which was run)
            initial_candidate = policy.arrays()
        steps = cfg.steps[min(trial_k, len(cfg.steps) - 1)]
        opt_cfg = dataclasses.replace(cfg.opt, max_steps=steps)

        def prog(step: int, J: float, lr: float, k: int = trial_k) -> None:
            if progress is not None:
                progress(k + 1, step, J)

        t0 = time.perf_counter()
        along = data_X[-1] if cfg.randomise is not None else None  # states of the last real trial
        rand = cfg.randomise
        if rand is not None and trial_k < cfg.curriculum_trials:
            rand = curriculum(rand)
        if trial_k == 0 and cfg.n_starts > 1 and not cfg.init_policy:
            policy = _multi_start(dataclasses.replace(cfg, randomise=rand), model, policy, gen, log, prog, along)
        trace = optimise_policy(model, policy, np.zeros(4), opt_cfg, gen, prog, rand=rand, along=along)
        t_opt = time.perf_counter() - t0
        arrays = policy.arrays()
        run = run_trial(NumpyPolicy.from_arrays(arrays, cfg.u_max), params, cfg.trial_seconds, hm)
        add(run)
        interaction += cfg.trial_seconds
        cost = real_cost(run["X"], cfg.opt.cost_lc, cfg.opt.horizon)
        summ = trial_summary(run, params)
        J = trace["J"]
        entry = {
            "trial": trial_k + 1,
            "model": stats,
            "steps": len(J),
            "J_first": J[0] if J else float("nan"),
            "J_last_mean10": float(np.mean(J[-10:])) if J else float("nan"),
            "lr_final": trace["lr"][-1] if J else float("nan"),
            "real_cost": cost,
            **summ,
            "fit_seconds": t_fit,
            "opt_seconds": t_opt,
        }
        history.append(entry)
        trial_arrays.append(arrays)
        log(f"trial {trial_k + 1}: {len(J)} steps in {t_opt:.0f} s, J {entry['J_first']:.2f} -> "
            f"{entry['J_last_mean10']:.2f}, real cost {cost:.2f}, max height {summ['max_height']:.3f} m, "
            f"t_up {summ['t_up']:.2f} s")
        if best is None or cost < best[0]:
            best = (cost, arrays, trial_k + 1)
    assert best is not None
    log(f"best real trial: {best[2]} (real cost {best[0]:.2f})")
    if cfg.randomise is not None:
        cands, first = trial_arrays, 1
        if initial_candidate is not None:  # trial 0 first, in the candidates and in the history
            cands, first = [initial_candidate, *trial_arrays], 0
            history.insert(0, {"trial": 0, "initial": True, "t_up": float("nan")})
        best = _choose_in_model(cfg, params, data_X, data_U, data_Xn, cands, history, rng, log, first) or best
    log(f"chosen policy: trial {best[2]}")
    return {
        "arrays": best[1],
        "chosen_trial": best[2],
        "trial_arrays": trial_arrays,
        "initial_arrays": initial_candidate,  # the balance head's initial policy (trial 0), or None
        "history": history,
        "interaction_seconds": interaction,
        "wall_seconds": time.perf_counter() - t_start,
        "params": params,
    }
