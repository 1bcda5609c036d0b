"""Train an MC-PILCO policy on the project's simulator and save it as npz + json.

    python -m controllers.mcpilco.train --robot pendubot|acrobot [--variant robust|report] [--seed N] [--out DIR]
    python -m controllers.mcpilco.train --robot R --stage v3 [--init POLICY] [--seed N] [--region-factor F]  # global
    python -m controllers.mcpilco.train --robot R --stage hw --init trained_policies/R [--seed N]   # hw retraining

Variants: ``report`` = the report-faithful MC-PILCO (nominal particles, saturated cost, u_M = 1.5 Nm; registry name
``mcpilco_report``); ``robust`` (default) = randomised particles, score-following cost and start-state spread from
``controllers/mcpilco/robust.yml`` (registry name ``mcpilco``). Default out: ``trained_policies/<robot>/<variant>``.
``--stage v3``: the global policy of :mod:`controllers.mcpilco.global_v3` (registry ``mcpilco_global``, default out
``trained_policies/<robot>/global``).

Single-threaded float64 torch (the same seed gives the same policy bytes on the same machine). Shows a tqdm bar
(trial, step, cost) and writes ``train.log`` next to the policy (default out: ``trained_policies/
<robot>``). The per-robot settings are in ``train.yml`` (:func:`settings`) (u_M = 1.5 Nm as in the report; horizon 2 s at 50 Hz for
both robots, see trained_policies/README.md for why not the report's 3 s for the pendubot).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch
import yaml

from controllers.mcpilco.io import HEAD_KEYS, PolicyFileError, git_commit, load_policy, save_policy
from controllers.mcpilco.loop import LoopConfig, learn
from controllers.mcpilco.model import ModelConfig
from controllers.mcpilco.particles import OptConfig
from controllers.mcpilco.randomise import RandomiseConfigError, default_config, validate_config

VARIANTS = ("robust", "report")

#: per-robot training settings of the report variant
SETTINGS_FILE = Path(__file__).with_name("train.yml")
ROBOTS = ("acrobot", "pendubot")
ROOT_POLICIES = Path(__file__).resolve().parents[2] / "trained_policies"


def settings(variant: str, robot: str) -> LoopConfig:
    """The training settings of ``variant`` for ``robot`` from ``train.yml`` (``common``, then the robot's entry)."""
    raw = yaml.safe_load(SETTINGS_FILE.read_text())[variant]
    values: dict = {}
    for part in (raw.get("common") or {}, raw.get(robot) or {}):
        for key, value in part.items():
            values[key] = {**values.get(key, {}), **value} if isinstance(value, dict) else value
    model = ModelConfig(**values.pop("model", {}))
    opt = OptConfig(**values.pop("opt", {}))
    if "steps" in values:
        values["steps"] = tuple(int(v) for v in values["steps"])
    return LoopConfig(robot=robot, model=model, opt=opt, **values)


HEAD_FILE = Path(__file__).with_name("selfbalance") / "head.yml"


class HeadConfigError(ValueError):
    """A balance-head file (``--balance-head``) that cannot be used; the message is one line."""


def load_head_config(path: Path) -> dict:
    """The balance head's settings (``sigma``: 4 positive gate widths [rad, rad, rad/s, rad/s]; ``freeze_rbf``:
    bool; optional ``n_trials`` and ``steps`` per trial for the run; optional ``init_lqr`` {Q [4], R}: the initial
    gain from the LQR of the learnt model, :func:`controllers.mcpilco.loop.model_lqr_gain`); raises
    :class:`HeadConfigError` with a one-line message."""
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise HeadConfigError(f"{path}: {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise HeadConfigError(f"{path}: expected a mapping with sigma and freeze_rbf")
    known = ("sigma", "freeze_rbf", "freeze_widths", "freeze_gain", "n_trials", "steps", "init_lqr")
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise HeadConfigError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
    init = raw.get("init_lqr")
    if init is not None:
        q, r = (init.get("Q"), init.get("R")) if isinstance(init, dict) else (None, None)
        model = init.get("model", "learnt") if isinstance(init, dict) else None
        if (not isinstance(init, dict) or not {"Q", "R"} <= set(init) <= {"Q", "R", "model"} or not isinstance(q, list)
                or len(q) != 4 or not all(_positive(v, zero_ok=True) for v in q) or not _positive(r)
                or model not in ("learnt", "prior")):
            raise HeadConfigError(f"{path}: init_lqr must be a mapping with Q (4 numbers >= 0), R (> 0) and optionally "
                                  f"model (learnt or prior), got {init!r}")
        init = {"Q": [float(v) for v in q], "R": float(r), **({"model": model} if "model" in init else {})}
    for key in ("n_trials", "steps"):
        v = raw.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10000):
            raise HeadConfigError(f"{path}: {key} must be an integer in [1, 10000], got {v!r}")
    sigma = raw.get("sigma")
    if (not isinstance(sigma, list) or len(sigma) != 4
            or not all(_positive(v) for v in sigma)):
        raise HeadConfigError(f"{path}: sigma must be a list of 4 positive numbers, got {sigma!r}")
    freeze, freeze_w, freeze_g = (raw.get(k, False) for k in ("freeze_rbf", "freeze_widths", "freeze_gain"))
    for key, v in (("freeze_rbf", freeze), ("freeze_widths", freeze_w), ("freeze_gain", freeze_g)):
        if not isinstance(v, bool):
            raise HeadConfigError(f"{path}: {key} must be true or false, got {v!r}")
    if freeze and freeze_w and freeze_g:
        raise HeadConfigError(f"{path}: freeze_rbf, freeze_widths and freeze_gain together leave nothing to train")
    out = {"sigma": [float(v) for v in sigma], "freeze_rbf": freeze, "freeze_widths": freeze_w,
           "n_trials": raw.get("n_trials"), "steps": raw.get("steps"), "init_lqr": init}
    return {**out, "freeze_gain": True} if freeze_g else out  # (absent when false: earlier runs' configs unchanged)


def _positive(v, zero_ok: bool = False) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool) and v < float("inf")
            and (v >= 0 if zero_ok else v > 0))


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def robust_settings(robot: str, init: str | None = None, randomise: dict | None = None) -> LoopConfig:
    """The robust variant (``train.yml``) with randomised particles and score cost (``randomise``, default
    ``robust.yml``); ``init``: start from that policy file (default: the report variant's policy of the robot)."""
    return dataclasses.replace(settings("robust", robot), randomise=randomise or default_config(), init_policy=init)


def main(argv: Sequence[str] | None = None) -> None:
    """The command (see the module docstring). Training sets torch's process-wide settings (one thread, float64,
    flushed subnormals); they are restored on return, so that ``main(argv)`` called in a process (the tests, a
    notebook) leaves no flushed subnormals behind (torch has no getter for that flag: back to its default, off)."""
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    try:
        return _main(argv)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)
        torch.set_default_dtype(dtype)


def _main(argv: Sequence[str] | None) -> None:
    # --- issue 12 item 5: --stage hw retrains a shipped policy on the hardware-like plant (retrain_hw.py) ---
    from controllers.mcpilco import retrain_hw

    if retrain_hw.wants_hw(sys.argv[1:] if argv is None else argv):
        return retrain_hw.main(list(sys.argv[1:] if argv is None else argv))
    # --- end of the hw stage's part ---
    parser = argparse.ArgumentParser(description="Train an MC-PILCO swing-up policy on the stage-v2 simulator.")
    parser.add_argument("--robot", required=True, choices=ROBOTS)
    parser.add_argument("--variant", choices=VARIANTS, default="robust",
                        help="robust (registry mcpilco, default) or report (registry mcpilco_report)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--randomise", type=Path, default=None,
                        help="robust variant: a YAML in the layout of controllers/mcpilco/robust.yml (default: that file); "
                             "e.g. for ablations")
    parser.add_argument("--init", default=None,
                        help="robust variant: initial policy npz (default: trained_policies/<robot>/report/policy.npz; "
                             "'none': a random policy)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: trained_policies/<robot>/<variant>)")
    parser.add_argument("--no-compile", action="store_true", help="eager torch (slower, no compile step)")
    parser.add_argument("--hold-mode", choices=("zoh", "ramp"), default="zoh",
                        help="robust variant, stage v2: ramp = first-order hold of the commands in the real trials "
                        "and the particles (recorded in the policy json; deploy.yml hold_mode: null reads it)")
    parser.add_argument("--horizon", type=int, default=None,
                        help="robust variant, stage v2: particle horizon in 50 Hz states (train.yml's opt.horizon, 100 = "
                        "2 s, by default; recorded in the policy json's config.opt.horizon), e.g. 150 for a policy that "
                        "must stay up")
    parser.add_argument("--balance-head", nargs="?", type=Path, const=HEAD_FILE, default=None, metavar="YAML",
                        help="robust variant, stage v2: add a balance head (gated linear feedback about the top, "
                        "controllers/mcpilco/policy.py) to the policy; YAML: gate widths, initial gain (0, or the LQR of "
                        "the learnt or the prior-mean model), whether it is frozen, what is trained, trials and steps "
                        f"(default {HEAD_FILE.relative_to(ROOT_POLICIES.parent)})")
    parser.add_argument("--stage", choices=("v2", "v3", "hw"), default="v2",
                        help="hw: retrain a shipped policy on the hardware-like plant (needs --init; "
                        "controllers/mcpilco/retrain_hw.py, registry mcpilco_hw); v3: the global policy "
                        "(controllers/mcpilco/global_v3.py, registry mcpilco_global, default out "
                        "trained_policies/<robot>/global)")
    parser.add_argument("--region-factor", type=float, default=None,
                        help="--stage v3: the LQR switch region (this x the ROA level) absorbing in the particle cost "
                        "(global_v3.yml region_rho_factor; default: off)")
    parser.add_argument("--region-softness", type=float, default=None,
                        help="--stage v3 with --region-factor: sigmoid mask width x the level (default 0: hard)")
    parser.add_argument("--u-max", type=float, default=None,
                        help="--stage v3 or the robust variant on v2: the policy's torque bound u_M [Nm] (global_v3.yml's / "
                        "train.yml's u_max, 1.5, by default; at most the stage's 6 Nm); a warm start keeps its weights "
                        "under the new bound")
    parser.add_argument("--n-starts", type=int, default=None,
                        help="stage v2, a run from a random policy (the report variant, or --init none): random "
                        "policies optimised in the model before the first trial, the best kept (train.yml's n_starts "
                        "by default: 4 on the pendubot, 1 on the acrobot); compute only, no interaction")
    args = parser.parse_args(argv)
    if args.n_starts is not None and (
            not 1 <= args.n_starts <= 100 or args.stage != "v2"
            or (args.variant == "robust" and (args.init is None or args.init.lower() != "none"))):
        parser.error(f"--n-starts is for a stage-v2 run from a random policy (the report variant or --init none) "
                     f"and must be in [1, 100], got {args.n_starts}")
    if args.stage != "v3" and (args.region_factor is not None or args.region_softness is not None):
        parser.error("--region-factor and --region-softness are for --stage v3")
    if args.u_max is not None and (args.stage == "hw" or (args.stage == "v2" and args.variant != "robust")
                                   or not 0.0 < args.u_max <= 6.0):
        parser.error(f"--u-max is for --stage v3 or the robust variant on v2 and must be in (0, 6] Nm, got {args.u_max}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.hold_mode != "zoh" and (args.stage != "v2" or args.variant != "robust"):
        parser.error("--hold-mode ramp is for the robust variant on stage v2")
    if args.horizon is not None and (args.stage != "v2" or args.variant != "robust"):
        parser.error("--horizon is for the robust variant on stage v2")
    if args.balance_head is not None and (args.stage != "v2" or args.variant != "robust"):
        parser.error("--balance-head is for the robust variant on stage v2")
    head_cfg = None
    if args.balance_head is not None:
        try:
            head_cfg = load_head_config(args.balance_head)
        except HeadConfigError as err:
            print(f"error: --balance-head: {err}", file=sys.stderr)
            sys.exit(2)
    if args.horizon is not None and not 2 <= args.horizon <= 1000:
        parser.error(f"--horizon must be an integer in [2, 1000], got {args.horizon}")
    if args.stage == "v3":  # --- the global v3 policy (issue 12): its own loop and settings (global_v3.yml)
        if args.variant != "robust" or args.randomise is not None:
            parser.error("--stage v3 trains the global policy: --variant and --randomise do not apply")
        init = None if args.init is None or args.init.lower() == "none" else Path(args.init)
        if init is not None:
            try:
                if HEAD_KEYS[0] in load_policy(init)[0]:
                    raise PolicyFileError(f"{init}: a policy with a balance head; --stage v3 trains the plain form")
            except PolicyFileError as err:
                print(f"error: --init: {err}", file=sys.stderr)
                sys.exit(2)
        from controllers.mcpilco.global_v3 import train_main

        overrides = {}
        if args.region_factor is not None:
            if not args.region_factor > 0:
                parser.error(f"--region-factor must be positive, got {args.region_factor}")
            overrides["region_rho_factor"] = args.region_factor
        if args.region_softness is not None:
            if args.region_factor is None or not args.region_softness >= 0:
                parser.error("--region-softness must be >= 0 and needs --region-factor")
            overrides["region_softness"] = args.region_softness
        if args.u_max is not None:
            overrides["u_max"] = args.u_max

        torch.set_num_threads(1)
        torch.set_flush_denormal(True)
        torch.set_default_dtype(torch.float64)
        command = "python -m controllers.mcpilco.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
        train_main(args.robot, args.seed, args.out or ROOT_POLICIES / args.robot / "global", command, args.no_compile,
                   init=init, overrides=overrides or None)
        return  # --- end of the v3 branch

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    torch.set_default_dtype(torch.float64)
    root = Path(__file__).resolve().parents[2]
    init_meta: dict = {}
    if args.variant == "report":
        if args.init is not None:
            parser.error("--init is for the robust variant")
        cfg = settings("report", args.robot)
    else:
        init = args.init or str(Path("trained_policies") / args.robot / "report" / "policy.npz")
        init_path = None
        if init.lower() != "none":
            init_path = Path(init) if Path(init).is_absolute() else root / init
            try:
                _, init_meta = load_policy(init_path)
            except PolicyFileError as err:
                print(f"error: --init: {err}", file=sys.stderr)
                sys.exit(2)
        rand = None
        if args.randomise is not None:
            try:
                rand = validate_config(yaml.safe_load(args.randomise.read_text()) or {}, str(args.randomise))
            except (OSError, yaml.YAMLError, RandomiseConfigError) as err:
                print(f"error: --randomise: {str(err).splitlines()[0]}", file=sys.stderr)
                sys.exit(2)
        cfg = robust_settings(args.robot, None if init_path is None else str(init_path), rand)
    if args.no_compile:
        cfg = dataclasses.replace(cfg, opt=dataclasses.replace(cfg.opt, compile=False))
    if args.hold_mode != "zoh":
        cfg = dataclasses.replace(cfg, opt=dataclasses.replace(cfg.opt, hold_mode=args.hold_mode))
    if args.horizon is not None:
        cfg = dataclasses.replace(cfg, opt=dataclasses.replace(cfg.opt, horizon=args.horizon))
    if args.u_max is not None:
        cfg = dataclasses.replace(cfg, u_max=args.u_max)
    if args.n_starts is not None:
        cfg = dataclasses.replace(cfg, n_starts=args.n_starts)
    if head_cfg is not None:  # the head file may also set the number of trials and steps per trial
        cfg = dataclasses.replace(cfg, balance_head=head_cfg)
        if head_cfg["n_trials"] is not None:
            cfg = dataclasses.replace(cfg, n_trials=head_cfg["n_trials"])
        if head_cfg["steps"] is not None:
            cfg = dataclasses.replace(cfg, steps=(head_cfg["steps"],))
    out = args.out or Path(__file__).resolve().parents[2] / "trained_policies" / args.robot / args.variant
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m controllers.mcpilco.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    log_path = out / "train.log"
    log_file = log_path.open("w")

    from controllers.mcpilco.trainlog import training_log

    bar, log, progress = training_log(log_file, f"{args.robot}")

    log(f"command: {command}")
    result = learn(cfg, args.seed, log=log, progress=progress)
    bar.close()
    meta = {
        "u_max": cfg.u_max,
        "robot": args.robot,
        "variant": args.variant,
        "active_joint": 0 if args.robot == "pendubot" else 1,
        "control_period_s": cfg.model.Ts,
        "hold_mode": cfg.opt.hold_mode,
        "training_command": command,
        "seed": args.seed,
        # totals include the initial policy's own training (robust variant started from the report's policy)
        "wall_time_s": round(result["wall_seconds"] + float(init_meta.get("wall_time_s", 0.0)), 1),
        "interaction_s": result["interaction_seconds"] + float(init_meta.get("interaction_s", 0.0)),
        "own_wall_time_s": round(result["wall_seconds"], 1),
        "own_interaction_s": result["interaction_seconds"],
        "init_policy": None if not cfg.init_policy else {
            "path": str(Path(cfg.init_policy).relative_to(root)) if Path(cfg.init_policy).is_relative_to(root) else cfg.init_policy,
            "sha256": _sha256(Path(cfg.init_policy)), "wall_time_s": init_meta.get("wall_time_s"),
            "interaction_s": init_meta.get("interaction_s"), "commit": init_meta.get("commit"),
            "training_command": init_meta.get("training_command")},
        "commit": git_commit(),
        "chosen_trial": result["chosen_trial"],
        "config": cfg.to_dict(),
        "history": result["history"],
    }
    save_policy(out / "policy.npz", result["arrays"], meta)
    if result.get("initial_arrays") is not None:  # the balance head's initial policy, the in-model check's trial 0
        save_policy(out / "trials" / "trial_0.npz", result["initial_arrays"],
                    {"u_max": cfg.u_max, "trial": 0, "seed": args.seed, "hold_mode": cfg.opt.hold_mode})
    for k, arrays in enumerate(result["trial_arrays"], 1):  # every trial's policy, for inspection
        save_policy(out / "trials" / f"trial_{k}.npz", arrays, {"u_max": cfg.u_max, "trial": k, "seed": args.seed,
                                                                     "hold_mode": cfg.opt.hold_mode})
    log(f"saved {out / 'policy.npz'} (wall {meta['wall_time_s']:.0f} s, interaction {meta['interaction_s']:.1f} s, "
        f"of which this run {result['wall_seconds']:.0f} s, {result['interaction_seconds']:.1f} s)")
    log_file.close()


if __name__ == "__main__":
    main()
