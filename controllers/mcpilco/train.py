"""Train an MC-PILCO policy on the project's simulator and save it as npz + json.

    python -m controllers.mcpilco.train --robot pendubot|acrobot [--variant robust|report] [--seed N] [--out DIR]

Variants: ``report`` = the report-faithful MC-PILCO (nominal particles, saturated cost, u_M = 1.5 Nm; registry name
``mcpilco_report``); ``robust`` (default) = randomised particles, score-following cost and start-state spread from
``controllers/mcpilco/robust.yml`` (registry name ``mcpilco``). Default out: ``trained_policies/<robot>/<variant>``.

Single-threaded float64 torch (the same seed gives the same policy bytes on the same machine). Shows a tqdm bar
(trial, step, cost) and writes ``train.log`` next to the policy (default out: ``trained_policies/
<robot>``). The per-robot settings are :data:`SETTINGS` (u_M = 1.5 Nm as in the report; horizon 2 s at 50 Hz for
both robots, see trained_policies/README.md for why not the report's 3 s for the pendubot).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch

from controllers.mcpilco.io import git_commit, save_policy
from controllers.mcpilco.loop import LoopConfig, learn
from controllers.mcpilco.model import ModelConfig
from controllers.mcpilco.particles import OptConfig
from controllers.mcpilco.randomise import default_config

VARIANTS = ("robust", "report")

#: per-robot training settings of the report variant
SETTINGS: dict[str, LoopConfig] = {
    "pendubot": LoopConfig(
        robot="pendubot",
        explore_seconds=3.0,
        trial_seconds=3.0,
        n_trials=6,
        steps=(350, 300),
        n_starts=4,
        start_steps=150,
        model=ModelConfig(n_inducing=100, hyper_max_points=500, hyper_steps=200),
        # horizon 2.0 s, not the report's 3.0 s: with 3.0 s the optimisation settled on swing-ups at 2.0-2.2 s
        # (three seeds/settings); with 2.0 s it found 1.1 s (see trained_policies/README.md)
        opt=OptConfig(n_particles=200, horizon=100, lr=0.02, min_step=150, num_min_diff_cost=100, compile=True),
    ),
    "acrobot": LoopConfig(
        robot="acrobot",
        explore_seconds=3.0,
        trial_seconds=2.0,
        n_trials=6,
        steps=(500, 350),
        model=ModelConfig(n_inducing=100, hyper_max_points=500, hyper_steps=200),
        opt=OptConfig(n_particles=200, horizon=100, lr=0.02, min_step=150, num_min_diff_cost=100, compile=True),
    ),
}


def robust_settings(robot: str) -> LoopConfig:
    """The robust variant: u_M = 3 Nm (a faster swing-up and room against pulses and torque noise; stage limit
    6 Nm), horizon 2.5 s (the swing-up plus time to balance), 3 s trials (the real runs show the balancing),
    randomised particles and score cost from ``robust.yml``."""
    opt = OptConfig(n_particles=200, horizon=125, lr=0.02, min_step=150, num_min_diff_cost=100, compile=True)
    model = ModelConfig(n_inducing=100, hyper_max_points=500, hyper_steps=200)
    common = dict(robot=robot, u_max=3.0, explore_seconds=3.0, trial_seconds=3.0, n_trials=6, model=model, opt=opt,
                  randomise=default_config())
    if robot == "pendubot":
        return LoopConfig(steps=(350, 300), n_starts=2, start_steps=150, **common)
    return LoopConfig(steps=(450, 300), **common)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Train an MC-PILCO swing-up policy on the stage-v2 simulator.")
    parser.add_argument("--robot", required=True, choices=sorted(SETTINGS))
    parser.add_argument("--variant", choices=VARIANTS, default="robust",
                        help="robust (registry mcpilco, default) or report (registry mcpilco_report)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: trained_policies/<robot>/<variant>)")
    parser.add_argument("--no-compile", action="store_true", help="eager torch (slower, no compile step)")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    torch.set_default_dtype(torch.float64)
    cfg = SETTINGS[args.robot] if args.variant == "report" else robust_settings(args.robot)
    if args.no_compile:
        cfg = dataclasses.replace(cfg, opt=dataclasses.replace(cfg.opt, compile=False))
    out = args.out or Path(__file__).resolve().parents[2] / "trained_policies" / args.robot / args.variant
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m controllers.mcpilco.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    log_path = out / "train.log"
    log_file = log_path.open("w")

    from tqdm import tqdm

    bar = tqdm(total=None, desc=f"{args.robot}", unit="step", dynamic_ncols=True)

    def log(msg: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        log_file.write(f"{stamp} {msg}\n")
        log_file.flush()
        bar.write(msg)

    def progress(trial: int, step: int, J: float) -> None:
        bar.update(1)
        bar.set_postfix(trial=trial, step=step, cost=f"{J:.2f}")
        if step % 50 == 0:
            log_file.write(f"{time.strftime('%H:%M:%S')} trial {trial} step {step} J {J:.3f}\n")
            log_file.flush()

    log(f"command: {command}")
    result = learn(cfg, args.seed, log=log, progress=progress)
    bar.close()
    meta = {
        "u_max": cfg.u_max,
        "robot": args.robot,
        "variant": args.variant,
        "active_joint": 0 if args.robot == "pendubot" else 1,
        "control_period_s": cfg.model.Ts,
        "training_command": command,
        "seed": args.seed,
        "wall_time_s": round(result["wall_seconds"], 1),
        "interaction_s": result["interaction_seconds"],
        "commit": git_commit(),
        "chosen_trial": result["chosen_trial"],
        "config": cfg.to_dict(),
        "history": result["history"],
    }
    save_policy(out / "policy.npz", result["arrays"], meta)
    for k, arrays in enumerate(result["trial_arrays"], 1):  # every trial's policy, for inspection
        save_policy(out / "trials" / f"trial_{k}.npz", arrays, {"u_max": cfg.u_max, "trial": k, "seed": args.seed})
    log(f"saved {out / 'policy.npz'} (wall {result['wall_seconds']:.0f} s, interaction "
        f"{result['interaction_seconds']:.1f} s)")
    log_file.close()


if __name__ == "__main__":
    main()
