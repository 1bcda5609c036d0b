"""The MC-PILCO learning loop, one for every stage (its stage strategy, :mod:`.stages`, says what differs):

1. data first: random torques for ``explore_seconds`` and / or the initial policy's own run for ``init_seconds``
   (plus any transitions shipped with that policy);
2. ``n_trials`` times: the model learnt from all data so far (:mod:`controllers.mcpilco.model`) -> the policy
   optimised in it from the current policy (:mod:`.optimise`, the particles and cost of :mod:`.rollout`; before
   the first trial from a random policy, ``n_starts`` random policies optimised and the best kept) -> the policy run
   on the plant for ``trial_seconds`` (:mod:`.data`); every trial's data are kept;
3. the kept policy: the recipe's ``choice`` (:mod:`.selection`);
4. with the recipe's ``stabiliser`` (stage hw): the stabiliser designed on the model of all data
   (:mod:`.stabiliser`), with ``held_seconds`` switching where the robot's trials held the top if the model
   validates less (and with ``choose_held`` keeping one of those trials); with ``in_trials`` every trial runs the
   policy switched to the stabiliser of that trial's model, so the data reach the top.

On a robot (:class:`~.data.RobotTrials`) the budget stops the run: the trial that does not fit is cut to what is
left, and with nothing left the loop ends with the trials it has.

The data are the states at the 50 Hz control instants and the torques applied over each period (with the
first-order hold, their mean over the period, the torque the particles' model gets too). Every second on the plant
counts as interaction (``interaction_seconds``; on a robot, its clock); everything else runs on the learnt model.
"""

from __future__ import annotations

import dataclasses
import io
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from controllers.mcpilco.learning.data import Trial, exploration, real_cost, trial_summary
from controllers.mcpilco.learning.head import freeze_flags, model_lqr_gain, with_balance_head
from controllers.mcpilco.learning.optimise import OptConfig, Rollout, optimise_policy
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.learning.selection import by_real_cost, model_check
from controllers.mcpilco.learning.settings import Recipe
from controllers.mcpilco.learning.stabiliser import SwitchedPolicy, held_level, held_trials, learnt_stabiliser
from controllers.mcpilco.learning.stages import StageStrategy, strategy
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.files import load_policy, save_policy
from controllers.mcpilco.policy.sum_of_gaussians import GAIN_SCALE, NumpyPolicy, TorchPolicy
from simulator.errors import RobotBudgetError
from simulator.trajectory import write_atomic


@dataclasses.dataclass
class InitialPolicy:
    """The policy a run starts from: its file, arrays, json and the transitions shipped beside it (or None)."""

    path: Path
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    transitions: dict[str, np.ndarray] | None = None


def curriculum(rand: dict[str, Any]) -> dict[str, Any]:
    """The early trials' particle distribution: every family's probability halved, no score-cost terms."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in rand.items()}
    for fam in ("params", "velocity_noise", "torque_noise", "responsiveness", "delay", "pulses"):
        out[fam]["probability"] = 0.5 * out[fam]["probability"]
    out["cost"] = {k: 0.0 for k in out["cost"]}
    return out


class Data:
    """All transitions so far (X [n, 4], U [n], Xn [n, 4] per trial, in order)."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.policy_steps: int | None = None  # of the last part: the transitions the policy ran (None: all)

    def add(self, trial: Trial | tuple[np.ndarray, np.ndarray, np.ndarray], policy_steps: int | None = None) -> None:
        self.parts.append(trial.transitions() if isinstance(trial, Trial) else trial)
        self.policy_steps = policy_steps

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(np.concatenate([d[i] for d in self.parts]) for i in range(3))  # type: ignore[return-value]

    def last_states(self) -> np.ndarray:
        """The states of the last trial's transitions: those the policy ran, before a switch to the stabiliser (the
        policy's part of the trial; all of it without a switch)."""
        X = self.parts[-1][0]
        return X if self.policy_steps is None else X[: max(1, self.policy_steps)]


def policy_steps(fn: Any) -> int | None:
    """How many control steps of a trial the policy ran before its switch to the stabiliser (None: no switch)."""
    on = np.flatnonzero(np.asarray(getattr(fn, "on_steps", []), dtype=int) > 0)
    return int(on[0]) if len(on) else None


def learn(recipe: Recipe, seed: int, init: InitialPolicy | None = None, out: Path | None = None,
          log: Callable[[str], None] = print, progress: Callable[[int, int, float], None] | None = None,
          stage: Any = None, source: Any = None) -> dict[str, Any]:
    """Run the loop (module docstring). ``init``: the policy to start from (None: a random one); ``out``: where the
    trials' policy files go (``trials/trial_k.npz``, written as they are made; a temporary folder if None);
    ``progress(trial, step, J)`` per optimisation step; ``stage``: a stage file of the recipe's kind (default the
    recipe's stage); ``source``: another data source (default the stage's). Returns the kept policy's arrays and
    trial, every trial's arrays, the history per trial, the interaction and wall time [s]."""
    if out is None:
        with tempfile.TemporaryDirectory() as tmp:
            return learn(recipe, seed, init, Path(tmp), log, progress, stage, source)
    t_start = time.perf_counter()
    s = strategy(recipe, seed, stage, source)
    gen, rng = s.streams.torch, s.streams.model
    rand = recipe.particle_distribution()
    region = s.region()
    if region is not None:
        log(f"absorbing LQR region in the particle cost: level {region.level:.4g} ({recipe.region_rho_factor:g} x "
            f"ROA), softness {recipe.region_softness:g}")
    data = Data()
    if init is not None and init.transitions is not None:
        data.add((init.transitions["X"], init.transitions["U"], init.transitions["Xn"]))
        log(f"shipped transitions: {len(init.transitions['U'])}")
    if recipe.explore_seconds > 0:
        trial = s.source.run(exploration(recipe.u_max, recipe.explore_seconds, recipe.model.Ts, s.explore_rng),
                             recipe.explore_seconds)  # the first data: a budget too small for them stops here
        data.add(trial)
        log(f"exploration: {recipe.explore_seconds:.1f} s, max height "
            f"{trial_summary(trial, s.source.params)['max_height']:.3f} m")
    head = recipe.balance_head
    policy = TorchPolicy.random(recipe.n_basis, recipe.u_max, gen) if s.draws_random_policy or init is None else None
    history: list[dict[str, Any]] = []
    if init is None:
        if head is not None:
            policy = TorchPolicy.from_arrays(with_balance_head(policy.arrays(), head), recipe.u_max, **freeze_flags(head))
    else:
        arrays = init.arrays if head is None else with_balance_head(init.arrays, head)
        policy = TorchPolicy.from_arrays(arrays, recipe.u_max, **freeze_flags(head))
        log(f"initial policy {init.path} at u_M {recipe.u_max}")
        if recipe.init_seconds > 0:
            first = s.source.run(NumpyPolicy.from_arrays(arrays, recipe.u_max), recipe.init_seconds)
            data.add(first)
            summ = trial_summary(first, s.source.params)
            log(f"initial policy's run: {recipe.init_seconds:.1f} s, max height {summ['max_height']:.3f} m, "
                f"t_up {summ['t_up']:.2f} s")
    model = s.model()
    trial_arrays: list[dict[str, np.ndarray]] = []
    initial_candidate: dict[str, np.ndarray] | None = None
    for k in range(1, recipe.n_trials + 1):
        if s.source_left() <= 0.0:
            log(f"robot budget used ({s.source.seconds:g} s): no trial {k}")
            break
        t0 = time.perf_counter()
        stats = model.fit(*data.stacked(), rng)
        t_fit = time.perf_counter() - t0
        log(f"trial {k}: model n={stats['n']:.0f} prior_rms={stats['prior_rms']:.4g} gp_rms={stats['gp_rms']:.4g} "
            f"sigma_n=({stats['sigma_n0']:.3g}, {stats['sigma_n1']:.3g}) M={stats['inducing']:.0f} fit {t_fit:.1f} s")
        if k == 1 and head is not None and head.get("init_lqr") and not float(torch.abs(policy.head[0].detach()).max()):
            initial_candidate = _init_head_gain(policy, model, s, head["init_lqr"], log)
        opt = dataclasses.replace(recipe.opt, max_steps=recipe.steps[min(k - 1, len(recipe.steps) - 1)])

        def prog(step: int, J: float, lr: float, k: int = k) -> None:
            if progress is not None:
                progress(k, step, J)

        along = data.last_states() if rand is not None else None
        r = curriculum(rand) if rand is not None and k <= recipe.curriculum_trials else rand
        t0 = time.perf_counter()
        if k == 1 and recipe.n_starts > 1:  # (from an initial policy: it is the first start)
            policy = _multi_start(recipe, s, model, policy, r, along, region, gen, log, prog)
        trace = optimise_policy(policy, _rollout(model, s, opt, r, along, region), opt, gen, prog)
        t_opt = time.perf_counter() - t0
        arrays = policy.arrays()
        x0 = s.trial_start()
        fn, stab = _trial_policy(recipe, s, model, arrays, log)
        run = s.source.run(fn, recipe.trial_seconds, x0)
        data.add(run, policy_steps(fn) if recipe.along_policy_part else None)
        J = trace["J"]
        entry = {"trial": k, "seconds": float(run.U.shape[0] * recipe.model.Ts), "model": stats, "steps": len(J),
                 "J_first": J[0] if J else float("nan"), "J_last_mean10": float(np.mean(J[-10:])) if J else float("nan"),
                 "lr_final": trace["lr"][-1] if J else float("nan"),
                 **({} if x0 is None else {"x0": [float(v) for v in x0]}),
                 **({} if stab is None else {"stabiliser_level": stab.level,
                                             "stabilised_s": float(np.sum(fn.on_steps) * recipe.model.Ts),
                                             **_end_value(recipe, stab, run)}),
                 "real_cost": real_cost(run.X, recipe.opt.cost_lc, recipe.opt.horizon),
                 **trial_summary(run, s.source.params), "fit_seconds": t_fit, "opt_seconds": t_opt,
                 "wall_s_so_far": time.perf_counter() - t_start, "interaction_s_so_far": s.source.seconds}
        history.append(entry)
        trial_arrays.append(arrays)
        save_policy(Path(out) / "trials" / f"trial_{k}.npz", arrays, _trial_meta(recipe, k, seed))
        log(f"trial {k}: {len(J)} steps in {t_opt:.0f} s, J {entry['J_first']:.2f} -> {entry['J_last_mean10']:.2f}, "
            f"real cost {entry['real_cost']:.2f}, max height {entry['max_height']:.3f} m, t_up {entry['t_up']:.2f} s")
    if initial_candidate is not None:
        save_policy(Path(out) / "trials" / "trial_0.npz", initial_candidate, _trial_meta(recipe, 0, seed))
    result: dict[str, Any] = {"trial_arrays": trial_arrays, "initial_arrays": initial_candidate}
    if not trial_arrays:
        raise RobotBudgetError(f"the robot budget ({s.source.seconds:g} s used) leaves no time for a trial")
    chosen = _choose(recipe, s, model, data, history, trial_arrays, initial_candidate, rand, region, log)
    log(f"chosen policy: trial {chosen}")
    arrays = initial_candidate if chosen == 0 else trial_arrays[chosen - 1]
    if recipe.stabiliser is not None:
        if recipe.choice != "model_check":  # (the check fitted the model of all data)
            model.fit(*data.stacked(), s.streams.model)
        stab = learnt_stabiliser(model, s.source.torque_limit, recipe.stabiliser)
        log(f"stabiliser of the model of all data: K {np.round(stab.K, 3).tolist()}, switch level {stab.level:g}")
        if recipe.stabiliser.held_seconds is not None:
            result["model_level"] = stab.level
            held = held_level([e for e in history if e.get("trial", 0) >= 1], recipe.stabiliser.held_seconds)
            if held is not None and held > stab.level:
                stab = dataclasses.replace(stab, level=held)
                log(f"the deployment switches at level {held:g}, where the robot's trials held the top")
        result["stabiliser"] = stab
    if hasattr(s.source, "record"):  # a robot: its clock's record, and all data the model was learnt from
        result["robot"] = s.source.record()
        X, U, Xn = data.stacked()
        buf = io.BytesIO()
        np.savez(buf, X=X, U=U, Xn=Xn)
        write_atomic(Path(out) / "transitions.npz", buf.getvalue())
    return {**result, "arrays": arrays, "chosen_trial": chosen, "history": history,
            "interaction_seconds": s.source.seconds, "wall_seconds": time.perf_counter() - t_start}


def _end_value(recipe: Recipe, stab: Any, run: Trial) -> dict[str, float]:
    """With ``held_seconds``: e^T S e of the trial's stabiliser at its last state (``held_level``'s evidence)."""
    if recipe.stabiliser is None or recipe.stabiliser.held_seconds is None:
        return {}
    return {"end_value": float(stab.value(run.X[-1:])[0])}


def _trial_meta(recipe: Recipe, k: int, seed: int) -> dict[str, Any]:
    return {"u_max": recipe.u_max, "robot": recipe.robot, "trial": k, "seed": seed, "hold_mode": recipe.opt.hold_mode}


def _rollout(model: SpeedIntegrationModel, s: StageStrategy, opt: OptConfig, rand: dict | None,
             along: np.ndarray | None, region: Any) -> Rollout:
    starts = s.particle_starts(rand, along, opt.x0_var)

    def rollout(policy: TorchPolicy, gen: torch.Generator, p_drop: float) -> torch.Tensor:
        return rollout_cost(model, policy, starts, opt, gen, p_drop, rand, region)[0]

    return rollout


def _init_head_gain(policy: TorchPolicy, model: SpeedIntegrationModel, s: StageStrategy, init_lqr: dict,
                    log: Callable[[str], None]) -> dict[str, np.ndarray]:
    """The balance head's initial gain from the learnt model's (or the prior mean's) LQR at the top; the policy
    with it is the in-model check's trial 0 (its swing-up part is the initial policy's, which was run)."""
    prior = init_lqr.get("model", "learnt") == "prior"  # the prior mean alone: the GP left out
    k0 = model_lqr_gain(s.model() if prior else model, init_lqr["Q"], init_lqr["R"])
    with torch.no_grad():
        policy.head[0].copy_(torch.as_tensor(k0) / GAIN_SCALE)
    log(f"balance head: initial gain from {'the prior-mean' if prior else 'the learnt'} model's LQR at the top: "
        f"{np.round(k0, 2).tolist()}")
    return policy.arrays()


def _multi_start(recipe: Recipe, s: StageStrategy, model: SpeedIntegrationModel, first: TorchPolicy,
                 rand: dict | None, along: np.ndarray | None, region: Any, gen: torch.Generator,
                 log: Callable[[str], None], prog: Callable[[int, float, float], None]) -> TorchPolicy:
    """``n_starts`` policies (``first``: the random or initial policy, then new random ones) each optimised for
    ``start_steps``; the best (mean cost of its last 10 steps) is kept, so a random start replaces an initial
    policy only where it does better in the learnt model."""
    short = dataclasses.replace(recipe.opt, max_steps=recipe.start_steps, min_step=recipe.start_steps)
    head = recipe.balance_head
    best: tuple[float, TorchPolicy] | None = None
    for k in range(recipe.n_starts):
        cand = first if k == 0 else TorchPolicy.random(recipe.n_basis, recipe.u_max, gen)
        if k and head is not None:
            cand = TorchPolicy.from_arrays(with_balance_head(cand.arrays(), head), recipe.u_max, **freeze_flags(head))
        trace = optimise_policy(cand, _rollout(model, s, short, rand, along, region), short, gen, prog)
        score = float(np.mean(trace["J"][-10:]))
        log(f"start {k + 1}/{recipe.n_starts}: J {trace['J'][0]:.2f} -> {score:.2f}")
        if best is None or score < best[0]:
            best = (score, cand)
    assert best is not None
    return best[1]


def _trial_policy(recipe: Recipe, s: StageStrategy, model: SpeedIntegrationModel, arrays: dict[str, np.ndarray],
                  log: Callable[[str], None]) -> tuple[Any, Any]:
    """The controller a trial runs: the policy, or with the recipe's stabiliser ``in_trials`` the policy switched to
    the stabiliser of this trial's model (returns it as the second value, else None)."""
    fn = NumpyPolicy.from_arrays(arrays, recipe.u_max)
    cfg = recipe.stabiliser
    if cfg is None or not cfg.in_trials:
        return fn, None
    stab = learnt_stabiliser(model, s.source.torque_limit, cfg)
    log(f"  the trial's stabiliser: switch level {stab.level:g}")
    if cfg.trial_level is not None and cfg.trial_level > stab.level:  # the trial switches earlier (data at the top)
        stab = dataclasses.replace(stab, level=float(cfg.trial_level))
        log(f"  the trial switches at level {stab.level:g} (recipe stabiliser.trial_level)")
    return SwitchedPolicy(fn, stab, model.active), stab


def _choose(recipe: Recipe, s: StageStrategy, model: SpeedIntegrationModel, data: Data, history: list,
            trial_arrays: list, initial: dict | None, rand: dict | None, region: Any,
            log: Callable[[str], None]) -> int:
    """The kept trial by the recipe's choice (:mod:`.selection`)."""
    fallback = by_real_cost(history)
    log(f"best real trial: {fallback}")
    if recipe.choice == "real_cost":
        return fallback
    trials = [(k, a, e) for k, (a, e) in enumerate(zip(trial_arrays, history), 1)]
    candidates = [c for c in trials if s.is_check_candidate(c[2])]
    if recipe.stabiliser is not None and recipe.stabiliser.choose_held:
        held = {e["trial"] for e in held_trials([c[2] for c in trials], recipe.stabiliser.held_seconds)}
        if held:  # (a trial that held reached the top on the robot)
            candidates = [c for c in trials if c[0] in held]
            log(f"the choice among the trials that held the robot: {sorted(held)}")
    if initial is not None:  # trial 0 first, in the candidates and in the history
        history.insert(0, {"trial": 0, "initial": True, "t_up": float("nan")})
        candidates.insert(0, (0, initial, history[0]))
    model.fit(*data.stacked(), s.streams.model)  # the model of all data
    along = data.last_states() if rand is not None else None
    starts = s.particle_starts(rand, along, recipe.opt.x0_var)
    best = model_check(model, candidates, starts, recipe.opt, recipe.check_particles, recipe.u_max, s.check_seed, rand,
                       region, log)
    return fallback if best is None else best[1]


def load_init(path: Path) -> InitialPolicy:
    """An initial policy from its file (no transitions)."""
    arrays, meta = load_policy(path)
    return InitialPolicy(Path(path), arrays, meta)
