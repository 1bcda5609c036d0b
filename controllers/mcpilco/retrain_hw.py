"""Retraining a shipped MC-PILCO policy on the hardware-like plant (issue 12 item 5).

    python -m controllers.mcpilco.train --robot pendubot --stage hw --init trained_policies/pendubot [--seed N]
        [--out DIR] [--settings YAML] [--no-compile]

``--init``: a robot folder (``trained_policies/<robot>``: the policy the registry's ``mcpilco`` deploys, per
``deploy.yml``), a variant folder (its ``policy.npz``) or a policy npz. Training transitions shipped beside that
policy (``transitions.npz``: X, U, Xn) are used as data; none are shipped for the v2 policies.

The loop (settings in ``retrain_hw.yml``):

1. the initial policy runs ``init_seconds`` on the hw plant (data, no random exploration);
2. ``n_trials`` times: model learning (GPs on all hw data; prior mean = the design model the controllers know, the
   GP learns the rest: friction, motor inertia) -> policy update from the current policy (randomised particles of
   ``robust.yml``) -> a ``trial_seconds`` run of the policy (50 Hz hold, no LQR) on the hw plant.

A trial runs on the stage's robot (``Stage.robot_parameters``: the identified model with Ir, b, cf) with the
stage's velocity noise and delay (no torque pulses: those belong to the stage's experiments); the data are the
*measured* states at the 50 Hz control instants and the applied torques, as on a robot. Noise streams:
``SeedSequence([TRAIN_ENTROPY, seed], spawn_key=(trial,))``.

Choice of the trial's policy and the switch level: ``n_validation`` hw-plant runs per candidate (policy + LQR as
deployed, or the policy alone for ``rho_factor`` 0; the stage's pulses, noise and delay) from ``SeedSequence([VALIDATION_ENTROPY, seed], spawn_key=(200, e,
j))`` (the project's validation family; the stage's experiments are ``SeedSequence(seed, spawn_key=(e, j))``),
mean hw score. Validation runs are simulated evaluations and are not counted as interaction.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io as _io
import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from controllers.mcpilco.deploy import PolicyController
from controllers.mcpilco.io import HEAD_KEYS, PolicyFileError, git_commit, load_policy, save_policy
from controllers.mcpilco.loop import HOLD, real_cost, trial_summary
from controllers.mcpilco.model import ModelConfig, SpeedIntegrationModel
from controllers.mcpilco.particles import OptConfig, optimise_policy
from controllers.mcpilco.policy import NumpyPolicy, TorchPolicy
from controllers.mcpilco.randomise import RandomiseConfigError, validate_config
from controllers.mcpilco.validate import VALIDATION_ENTROPY
from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness, gaussian_pulses
from simulator.errors import HarnessError
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, StageError, load_stage_of_kind
from simulator.trajectory import write_atomic

SETTINGS_FILE = Path(__file__).with_name("retrain_hw.yml")
ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ("acrobot", "pendubot")
TRAIN_ENTROPY = 12_005_012  # noise streams of the training trials on the hw plant
VALIDATION_FAMILY = 200  # spawn-key family of the hw validation runs inside the project's validation entropy


class RetrainError(HarnessError, ValueError):
    """A bad --init, settings file or stage (one line)."""


@dataclasses.dataclass
class HWConfig:
    """One retraining run (see the module docstring and ``retrain_hw.yml``)."""

    robot: str = "pendubot"
    stage: str = "hw"
    u_max: float = 1.5
    n_basis: int = 200
    init_seconds: float = 2.5
    trial_seconds: float = 2.5
    n_trials: int = 3
    steps: tuple[int, ...] = (200,)
    randomise: dict[str, Any] | None = None
    n_validation: int = 20
    rho_factors: tuple[float, ...] | None = None
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    opt: OptConfig = dataclasses.field(default_factory=OptConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def settings(robot: str, path: str | Path | None = None) -> HWConfig:
    """The settings of ``robot`` from ``path`` (default ``retrain_hw.yml``): ``common``, then the robot's entry.
    ``randomise``: a YAML file name (relative to the settings file) in the layout of ``robust.yml``, or null."""
    path = Path(path) if path is not None else SETTINGS_FILE
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise RetrainError(f"settings '{path}': {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise RetrainError(f"settings '{path}': expected a mapping with 'common' and the robots")
    values: dict[str, Any] = {}
    for part in (raw.get("common") or {}, raw.get(robot) or {}):
        if not isinstance(part, dict):
            raise RetrainError(f"settings '{path}': 'common' and each robot entry must be mappings")
        for key, value in part.items():
            values[key] = {**values.get(key, {}), **value} if isinstance(value, dict) else value
    try:
        model = ModelConfig(**values.pop("model", {}))
        opt = OptConfig(**values.pop("opt", {}))
        rand = values.pop("randomise", None)
        if rand is not None:
            rfile = (path.parent / str(rand)) if not Path(str(rand)).is_absolute() else Path(str(rand))
            try:
                rand = validate_config(yaml.safe_load(rfile.read_text(encoding="utf-8")) or {}, str(rfile))
            except (OSError, UnicodeDecodeError, yaml.YAMLError, RandomiseConfigError) as err:
                raise RetrainError(f"settings '{path}': randomise: {str(err).splitlines()[0]}") from None
        if "steps" in values:
            values["steps"] = tuple(int(v) for v in values["steps"])
        if values.get("rho_factors") is not None:
            values["rho_factors"] = tuple(float(v) for v in values["rho_factors"])
        cfg = HWConfig(robot=robot, model=model, opt=opt, randomise=rand, **values)
    except (TypeError, ValueError) as err:
        if isinstance(err, RetrainError):
            raise
        raise RetrainError(f"settings '{path}': {str(err).splitlines()[0]}") from None
    if cfg.n_trials < 1 or not cfg.steps or min(cfg.steps) < 1 or cfg.n_validation < 1:
        raise RetrainError(f"settings '{path}': n_trials, steps and n_validation must be >= 1")
    if cfg.init_seconds <= 0 or cfg.trial_seconds <= 0 or cfg.u_max <= 0:
        raise RetrainError(f"settings '{path}': init_seconds, trial_seconds and u_max must be positive")
    return cfg


# ---------------------------------------------------------------------------------------------- the initial policy
@dataclasses.dataclass
class InitPolicy:
    path: Path
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    transitions: dict[str, np.ndarray] | None
    rho_factor: float  # the switch level deployed with it (deploy.yml), the default validation candidate


def _deployed(robot: str) -> tuple[Path, float]:
    from controllers.mcpilco.deploy import policy_path
    from controllers.registry import controller_config

    config = controller_config("mcpilco", robot)
    return policy_path(robot, config), float(config.get("rho_factor", 1.0))


def resolve_init(robot: str, spec: str) -> InitPolicy:
    """``spec``: a robot folder (the deployed robust policy), a variant folder (its policy.npz) or a policy npz;
    relative paths from the current folder, then from the project root. Raises :class:`RetrainError`."""
    given = Path(spec).expanduser()
    path = (given if given.is_absolute() or given.exists() else ROOT / given).resolve()
    if not path.exists():
        raise RetrainError(f"--init: '{spec}' does not exist (a robot folder, a variant folder or a policy .npz)")
    deployed, rho_factor = _deployed(robot)
    from controllers.mcpilco.deploy import POLICY_DIR

    robot_dir = (POLICY_DIR / robot).resolve()
    if path.is_dir():
        if (path / "policy.npz").is_file():
            path = path / "policy.npz"
        elif path == robot_dir:  # the policy deploy.yml deploys (e.g. trained_policies/<robot>/robust/trials/...)
            path = deployed.resolve()
        elif any((path / r).is_dir() for r in ROBOTS) or path.name in ROBOTS:
            raise RetrainError(f"--init: '{spec}' is not the robot folder of {robot} (expected "
                               f"{robot_dir}) and holds no policy.npz")
        else:
            raise RetrainError(f"--init: folder '{spec}' holds no policy.npz (a robot folder, a variant folder "
                               "or a policy .npz)")
    elif path.suffix != ".npz":
        raise RetrainError(f"--init: '{spec}' is not a policy .npz file")
    try:
        arrays, meta = load_policy(path)
    except PolicyFileError as err:
        raise RetrainError(f"--init: {err}") from None
    if HEAD_KEYS[0] in arrays:
        raise RetrainError(f"--init: '{spec}' has a balance head; the hw retraining trains the plain form")
    run_folder = path.parent.parent if path.parent.name == "trials" else path.parent
    if "wall_time_s" not in meta and path.parent.name == "trials":  # a trial file: its training run's record
        run_json = run_folder / "policy.json"
        if run_json.is_file():
            try:
                meta = {**json.loads(run_json.read_text(encoding="utf-8")), **meta}
            except (UnicodeDecodeError, json.JSONDecodeError) as err:
                raise RetrainError(f"--init: '{run_json}' is not valid json: {str(err).splitlines()[0]}") from None
    if meta.get("robot") not in (None, robot):
        raise RetrainError(f"--init: '{spec}' is a {meta['robot']} policy, not a {robot} one")
    return InitPolicy(path, arrays, meta, load_transitions(run_folder / "transitions.npz"), rho_factor)


def load_transitions(path: Path) -> dict[str, np.ndarray] | None:
    """Shipped training transitions (X [n, 4], U [n], Xn [n, 4]) or None when there is no such file (looked up
    beside the policy, or in the run folder of a ``trials/trial_K.npz``)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.array(z[k], dtype=float) for k in ("X", "U", "Xn")}
    except Exception as err:  # noqa: BLE001 - zipfile, EOF, format and key errors of a damaged file alike
        text = f"{type(err).__name__}: {err}".splitlines()[0]
        raise RetrainError(f"--init: transitions '{path}' is not readable ({text})") from None
    n = len(data["U"])
    if data["X"].shape != (n, 4) or data["Xn"].shape != (n, 4) or data["U"].shape != (n,):
        raise RetrainError(f"--init: transitions '{path}': expected X [n, 4], U [n], Xn [n, 4]")
    if not all(np.isfinite(v).all() for v in data.values()):
        raise RetrainError(f"--init: transitions '{path}' have non-finite values")
    return data


# ------------------------------------------------------------------------------------------------- the hw plant
def hw_stage(stage: str | Stage) -> Stage:
    try:
        return load_stage_of_kind(stage, "hw")
    except StageError as err:
        raise RetrainError(f"--stage: {err}") from None


def sensing(st: Stage) -> Disturbances:
    """The stage's velocity noise, delay and responsiveness, without pulses (a training run on the robot)."""
    cfg = st.hw
    mn, dl = cfg["measurement_noise"], cfg["delay"]
    return Disturbances(
        measurement_noise=MeasurementNoise(float(mn["sigma"]), mn["mode"]) if float(mn["sigma"]) > 0 else None,
        responsiveness=Responsiveness(float(cfg["responsiveness"]["k"])),
        delay=Delay(float(dl["seconds"]), dl["mode"]) if float(dl["seconds"]) > 0 else None,
    )


def run_hw_trial(fn: Callable[[np.ndarray], np.ndarray], st: Stage, robot: str, seconds: float,
                 rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Run ``fn`` (measured states [n, 4] -> active torques [n]) for ``seconds`` on the stage's robot with its
    sensing (50 Hz hold). Returns the data the learner sees: X [K, 4] measured states at the control instants, U [K]
    applied torques, and the true 500 Hz trajectory (T500, X500) for the summary."""
    params = st.robot_parameters(robot)
    active = 0 if params.actuation[0] == 1.0 else 1
    ctrl = PolicyController(fn, active=active, hold=HOLD)
    res = simulate_batch(ctrl, params, [sensing(st)], [rng], config=SimConfig(dt=st.dt, t_final=seconds))
    if res.failure[0] is not None:
        raise RuntimeError(f"hw trial failed: {res.failure[0]}")
    K = len(res.U[0]) // HOLD
    return {"X": res.X_meas[0][: K * HOLD : HOLD].copy(), "U": res.U[0][: K * HOLD : HOLD, active].copy(),
            "T500": res.T, "X500": res.X[0]}


def validation_disturbances(st: Stage, seed: int, n: int) -> tuple[list[Disturbances], list[np.random.Generator]]:
    """The hw validation runs: the stage's pulse distribution, noise and delay, from the validation family."""
    pc = st.hw["pulses"]
    base = sensing(st)
    dists, rngs = [], []
    for e in range(n):
        def g(j: int, e: int = e) -> np.random.Generator:
            return np.random.default_rng(np.random.SeedSequence([VALIDATION_ENTROPY, seed],
                                                                spawn_key=(VALIDATION_FAMILY, e, j)))
        pulses = gaussian_pulses(g(0), t_max=st.t_final, dt=st.dt, n_per_joint=int(pc["n_per_joint"]),
                                 min_t_dist=float(pc["min_t_dist"]), sigma=tuple(pc["sigma"]),
                                 amplitude=tuple(pc["amplitude"]))
        dists.append(dataclasses.replace(base, pulses=pulses))
        rngs.append(g(1))
    return dists, rngs


def validate_policy(policy: str | Path, st: Stage, robot: str, rho_factor: float, n: int, seed: int = 0,
                    u_max: float | None = None) -> dict:
    """Mean hw score and successes of ``policy`` deployed with the LQR at ``rho_factor`` (0: the policy alone, no
    LQR) and ``u_max`` (None: the policy's json) over ``n`` validation runs."""
    from controllers.mcpilco.deploy import build
    from controllers.registry import controller_config
    from scoring.hw import HWRun, limit_passive, score_hw

    robot_params = st.robot_parameters(robot)
    config = {**controller_config("mcpilco", robot), "policy": str(policy), "rho_factor": float(rho_factor),
              "u_max": u_max, "use_lqr": float(rho_factor) > 0.0}
    ctrl = limit_passive(build(robot, st.controller_parameters(robot), config), robot_params,
                         float(st.hw["controller_passive_limit"]))
    plant_params = robot_params
    if st.hw["pulses"]["on_both_joints"]:
        top = max(robot_params.tl1, robot_params.tl2)
        plant_params = robot_params.replace(tl1=robot_params.tl1 or top, tl2=robot_params.tl2 or top)
    dists, rngs = validation_disturbances(st, seed, n)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate_batch(ctrl, plant_params, dists, rngs, config=SimConfig.from_stage(st))
    summary = score_hw(HWRun(st, robot, robot_params, int(seed), res))
    return {"mean": summary["mean"], "successes": summary["successes"], "n": n}


# ------------------------------------------------------------------------------------------------------ the loop
def retrain(cfg: HWConfig, init: InitPolicy, seed: int, out: Path, log: Callable[[str], None] = print,
            progress: Callable[[int, int, float], None] | None = None) -> dict[str, Any]:
    """The loop of the module docstring; writes ``out/trials/trial_K.npz`` and ``out/transitions.npz``. Returns the
    chosen trial and switch level, the history, the validation table, interaction and wall seconds."""
    t_start = time.perf_counter()
    st = hw_stage(cfg.stage)
    ss = np.random.SeedSequence(seed)
    rng = np.random.default_rng(ss.spawn(1)[0])
    gen = torch.Generator().manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] % (2**63)))

    def trial_rng(k: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([TRAIN_ENTROPY, seed], spawn_key=(k,)))

    model_params = st.controller_parameters(cfg.robot)  # the prior mean: the design model (controllers' plant)
    robot_params = st.robot_parameters(cfg.robot)
    data: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    if init.transitions is not None:
        data.append((init.transitions["X"], init.transitions["U"], init.transitions["Xn"]))
        log(f"shipped transitions: {len(init.transitions['U'])}")

    def add(trial: dict[str, np.ndarray]) -> None:
        data.append((trial["X"][:-1], trial["U"][:-1], trial["X"][1:]))

    first = run_hw_trial(NumpyPolicy.from_arrays(init.arrays, cfg.u_max), st, cfg.robot, cfg.init_seconds, trial_rng(0))
    add(first)
    interaction = cfg.init_seconds
    s0 = trial_summary(first, robot_params)
    log(f"initial policy {init.path} on the hw plant: {cfg.init_seconds:.1f} s, max height {s0['max_height']:.3f} m, "
        f"t_up {s0['t_up']:.2f} s")
    policy = TorchPolicy(*(torch.as_tensor(init.arrays[k]) for k in ("log_lengthscales", "centers", "linear_weights")),
                         cfg.u_max)
    model = SpeedIntegrationModel(model_params, cfg.model)
    history: list[dict[str, Any]] = [{"trial": 0, "seconds": cfg.init_seconds, **s0,
                                      "real_cost": real_cost(first["X"], cfg.opt.cost_lc, cfg.opt.horizon)}]
    trial_files: list[Path] = []
    for k in range(1, cfg.n_trials + 1):
        t0 = time.perf_counter()
        X, U, Xn = (np.concatenate([d[i] for d in data]) for i in range(3))
        stats = model.fit(X, U, Xn, rng)
        t_fit = time.perf_counter() - t0
        log(f"trial {k}: model n={stats['n']:.0f} prior_rms={stats['prior_rms']:.4g} gp_rms={stats['gp_rms']:.4g} "
            f"fit {t_fit:.1f} s")
        opt_cfg = dataclasses.replace(cfg.opt, max_steps=cfg.steps[min(k - 1, len(cfg.steps) - 1)])

        def prog(step: int, J: float, lr: float, k: int = k) -> None:
            if progress is not None:
                progress(k, step, J)

        t0 = time.perf_counter()
        trace = optimise_policy(model, policy, np.zeros(4), opt_cfg, gen, prog, rand=cfg.randomise,
                                along=data[-1][0] if cfg.randomise is not None else None)
        t_opt = time.perf_counter() - t0
        arrays = policy.arrays()
        run = run_hw_trial(NumpyPolicy.from_arrays(arrays, cfg.u_max), st, cfg.robot, cfg.trial_seconds, trial_rng(k))
        add(run)
        interaction += cfg.trial_seconds
        summ = trial_summary(run, robot_params)
        J = trace["J"]
        entry = {"trial": k, "seconds": cfg.trial_seconds, "model": stats, "steps": len(J),
                 "J_first": J[0] if J else float("nan"), "J_last_mean10": float(np.mean(J[-10:])) if J else float("nan"),
                 "real_cost": real_cost(run["X"], cfg.opt.cost_lc, cfg.opt.horizon), **summ,
                 "fit_seconds": t_fit, "opt_seconds": t_opt, "wall_s_so_far": time.perf_counter() - t_start,
                 "interaction_s_so_far": interaction}
        history.append(entry)
        path = out / "trials" / f"trial_{k}.npz"
        save_policy(path, arrays, {"u_max": cfg.u_max, "robot": cfg.robot, "trial": k, "seed": seed})
        trial_files.append(path)
        log(f"trial {k}: {len(J)} steps in {t_opt:.0f} s, J {entry['J_first']:.2f} -> {entry['J_last_mean10']:.2f}, "
            f"real cost {entry['real_cost']:.2f}, max height {summ['max_height']:.3f} m, t_up {summ['t_up']:.2f} s")
    X, U, Xn = (np.concatenate([d[i] for d in data]) for i in range(3))
    buf = _io.BytesIO()
    np.savez(buf, X=X, U=U, Xn=Xn)
    write_atomic(out / "transitions.npz", buf.getvalue())
    wall_train = time.perf_counter() - t_start
    # the choice: validation runs of every trial's policy x switch level (the initial policy for reference)
    factors = cfg.rho_factors or (init.rho_factor,)
    table: list[dict[str, Any]] = []
    for k, path in [(0, init.path), *enumerate(trial_files, 1)]:
        for f in factors:
            v = validate_policy(path, st, cfg.robot, f, cfg.n_validation, seed)
            table.append({"trial": k, "rho_factor": f, **v})
            log(f"validation, trial {k}, rho_factor {f:g}: mean hw score {v['mean']:.3f}, "
                f"{v['successes']}/{v['n']} successes")
    best = max((r for r in table if r["trial"] > 0), key=lambda r: (r["mean"], -r["trial"], -r["rho_factor"]))
    log(f"chosen on validation: trial {best['trial']}, rho_factor {best['rho_factor']:g}"
        f"{' (policy alone, no LQR)' if best['rho_factor'] == 0 else ''} (mean {best['mean']:.3f})")
    return {"chosen_trial": best["trial"], "rho_factor": best["rho_factor"], "arrays":
            load_policy(trial_files[best["trial"] - 1])[0], "history": history, "validation": table,
            "interaction_seconds": interaction, "wall_seconds": time.perf_counter() - t_start,
            "train_wall_seconds": wall_train}


# -------------------------------------------------------------------------------------------------- command line
def wants_hw(argv: Sequence[str]) -> bool:
    """True when the train command line asks for ``--stage hw`` (this module's command)."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--stage" and i + 1 < len(argv) and argv[i + 1] == "hw":
            return True
        if a == "--stage=hw":
            return True
    return False


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: Sequence[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m controllers.mcpilco.train",
                                     description="Retrain a shipped MC-PILCO policy on the hardware-like plant.")
    parser.add_argument("--robot", required=True, choices=ROBOTS)
    parser.add_argument("--stage", required=True, choices=("hw",))
    parser.add_argument("--init", required=True,
                        help="trained_policies/<robot> (the deployed mcpilco policy), a variant folder or a policy npz")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: trained_policies/<robot>/hw)")
    parser.add_argument("--settings", type=Path, default=None, help="settings YAML (default: retrain_hw.yml)")
    parser.add_argument("--u-max", type=float, default=None, help="torque bound u_M [Nm] (default: the settings')")
    parser.add_argument("--no-compile", action="store_true", help="eager torch (slower, no compile step)")
    args = parser.parse_args(argv)
    try:
        init = resolve_init(args.robot, args.init)
        cfg = settings(args.robot, args.settings)
        hw_stage(cfg.stage)
    except RetrainError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    if args.u_max is not None:
        if not (math.isfinite(args.u_max) and 0 < args.u_max <= 6.0):
            print(f"error: --u-max must be in (0, 6] Nm (the stage's torque limit), got {args.u_max}", file=sys.stderr)
            sys.exit(2)
        cfg = dataclasses.replace(cfg, u_max=args.u_max)
    if args.no_compile:
        cfg = dataclasses.replace(cfg, opt=dataclasses.replace(cfg.opt, compile=False))
    out = args.out or ROOT / "trained_policies" / args.robot / "hw"
    try:
        out.mkdir(parents=True, exist_ok=True)
        log_file = (out / "train.log").open("w")
    except OSError as err:
        print(f"error: --out '{out}': {err.strerror or err}", file=sys.stderr)
        sys.exit(2)
    saved = (torch.get_num_threads(), torch.get_default_dtype())
    torch.set_num_threads(1)
    torch.set_default_dtype(torch.float64)
    command = "python -m controllers.mcpilco.train " + " ".join(shlex.quote(a) for a in argv)
    from controllers.mcpilco.trainlog import training_log

    bar, log, progress = training_log(log_file, f"{args.robot} hw")

    try:
        log(f"command: {command}")
        result = retrain(cfg, init, args.seed, out, log, progress)
    finally:
        bar.close()
        torch.set_num_threads(saved[0])
        torch.set_default_dtype(saved[1])
    im = init.meta
    rel = (lambda p: str(p.resolve().relative_to(ROOT)) if p.resolve().is_relative_to(ROOT) else str(p))
    meta = {
        "u_max": cfg.u_max, "robot": args.robot, "variant": "hw", "stage": cfg.stage,
        "active_joint": 0 if args.robot == "pendubot" else 1, "control_period_s": cfg.model.Ts,
        "training_command": command, "seed": args.seed,
        # totals include the initial policy's own training (its json: the robust variant and the report's)
        "wall_time_s": round(result["wall_seconds"] + float(im.get("wall_time_s", 0.0)), 1),
        "interaction_s": result["interaction_seconds"] + float(im.get("interaction_s", 0.0)),
        "own_wall_time_s": round(result["wall_seconds"], 1),
        "own_interaction_s": result["interaction_seconds"],
        "own_interaction_plant": "hw (the stage's robot, noise and delay; no pulses)",
        "init_policy": {"path": rel(init.path), "sha256": _sha256(init.path), "wall_time_s": im.get("wall_time_s"),
                        "interaction_s": im.get("interaction_s"), "commit": im.get("commit"),
                        "training_command": im.get("training_command"),
                        "shipped_transitions": 0 if init.transitions is None else len(init.transitions["U"])},
        "commit": git_commit(),
        "chosen_trial": result["chosen_trial"],
        "rho_factor": result["rho_factor"],
        "use_lqr": result["rho_factor"] > 0.0,  # rho_factor 0: the policy alone was the validated choice
        "choice": "best mean hw score over the validation runs (own seed family), not the stage's experiments",
        "validation": result["validation"],
        "config": cfg.to_dict(),
        "history": result["history"],
    }
    save_policy(out / "policy.npz", result["arrays"], meta)
    log(f"saved {out / 'policy.npz'} (own wall {result['wall_seconds']:.0f} s, own interaction "
        f"{result['interaction_seconds']:.1f} s on the hw plant; chosen trial {result['chosen_trial']}, "
        f"rho_factor {result['rho_factor']:g})")
    log_file.close()
