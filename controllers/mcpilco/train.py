"""Train an MC-PILCO policy: one command, one learning loop (:mod:`controllers.mcpilco.learning.loop`), a recipe per
stage (``controllers/mcpilco/learning/recipes.yml``).

    python -m controllers.mcpilco.train --robot pendubot|acrobot [--stage v2|v3|hw|FILE] [--variant report|robust]
        [--init POLICY|none] [--seed N] [--out DIR] [--budget S] [--settings YAML] [--randomise YAML]
        [--balance-head [YAML]]
        [--horizon N] [--hold-mode zoh|ramp] [--u-max U] [--n-starts N] [--region-factor F]
        [--region-softness S] [--no-compile]

The recipe: stage v2 ``--variant report`` (from a random policy, nominal particles: ``mcpilco_report``) or
``robust`` (default; from ``--init``, by default the report deployment's policy, with randomised particles), stage
v3 ``global`` (``mcpilco_global``), stage hw or a user's stage file of kind hw: ``hw`` (learns the robot through
:class:`simulator.robot.Robot`, every second on its clock, at most ``--budget`` s, default the recipe's 60; from
``--init``, default ``trained_policies/<robot>``, or ``none``: a random policy). The flags replace recipe keys
(``--settings``: a YAML of recipe keys, ``common`` and / or a robot's entry). Writes ``DIR/policy.npz`` +
``policy.json`` (the record), ``DIR/trials/`` and ``DIR/train.log`` (default DIR:
``runs/train/<robot>_<recipe>_seed<N>``; never ``trained_policies/`` unless given), with a progress bar over the
recipe's optimisation steps (total and ETA; the first model fit and torch's compilation shown as their own step
before it); on a robot also ``DIR/deployment.yml`` (the deployment: ``python -m scoring.run --controller mcpilco
--robot R --stage STAGE --set deployment=DIR``) and ``DIR/deployment.json`` (command, seed, commit, wall time, the
robot time its clock counted). Single-threaded float64 torch: the same seed gives the same policy bytes on the same
machine. Bad input: a one-line error, exit status 2. Ctrl-C: one line, exit status 130; the finished trials stay in
``DIR/trials/``.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch

from controllers.mcpilco.learning.head import DEFAULT_HEAD, HeadConfigError, load_head_config
from controllers.mcpilco.learning.loop import learn
from controllers.mcpilco.learning.records import (
    PROJECT_ROOT,
    InitPolicyError,
    deployed_policy,
    resolve_init,
    training_record,
    write_deployment,
    write_outputs,
)
from controllers.mcpilco.learning.settings import SettingsError, overrides_file, recipe
from controllers.mcpilco.learning.trainlog import training_log
from simulator.errors import HarnessError, RobotError
from simulator.stage import load_stage

ROBOTS = ("acrobot", "pendubot")
VARIANTS = ("robust", "report")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m controllers.mcpilco.train",
                                description="Train an MC-PILCO policy (the recipes of controllers/mcpilco/learning/"
                                "recipes.yml).")
    p.add_argument("--robot", required=True, choices=ROBOTS)
    p.add_argument("--stage", default="v2", help="v2 (default), v3, hw, or a stage .yml file of one of these kinds")
    p.add_argument("--variant", choices=VARIANTS, default=None,
                   help="stage v2: robust (default, registry mcpilco's policies) or report (registry mcpilco_report)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init", default=None,
                   help="the initial policy: an npz, a run folder or trained_policies/<robot> (the deployed mcpilco "
                   "policy); 'none': a random one. Default: the report deployment's policy (robust), none (v3), "
                   "trained_policies/<robot> (hw)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/train/<robot>_<recipe>_seed<N>)")
    p.add_argument("--budget", type=float, default=None,
                   help="stage hw or a stage file: the robot time of the whole run [s] (default the recipe's, 60)")
    p.add_argument("--settings", type=Path, default=None, help="a YAML of recipe keys (common and / or per robot)")
    p.add_argument("--randomise", default=None, help="the particle distribution: a file of "
                   "controllers/mcpilco/learning/particles/ or a path (the robust and hw recipes)")
    p.add_argument("--balance-head", nargs="?", type=Path, const=DEFAULT_HEAD, default=None, metavar="YAML",
                   help="stage v2, robust: add a balance head to the policy (controllers/mcpilco/learning/head.py; "
                   "default file controllers/mcpilco/learning/heads/default.yml)")
    p.add_argument("--horizon", type=int, default=None, help="stage v2, robust: particle horizon in 50 Hz states")
    p.add_argument("--hold-mode", choices=("zoh", "ramp"), default=None,
                   help="stage v2, robust: ramp = first-order hold of the commands in the trials and the particles")
    p.add_argument("--u-max", type=float, default=None,
                   help="the policy's torque bound u_M [Nm], in (0, 6] (not for the report variant)")
    p.add_argument("--n-starts", type=int, default=None,
                   help="stage v2 from a random policy: random policies optimised in the model before the first "
                   "trial, the best kept (compute only, no interaction)")
    p.add_argument("--region-factor", type=float, default=None,
                   help="stage v3: the LQR switch region (this x the ROA level) absorbing in the particle cost")
    p.add_argument("--region-softness", type=float, default=None,
                   help="stage v3 with --region-factor: sigmoid mask width x the level (default 0: hard)")
    p.add_argument("--no-compile", action="store_true", help="eager torch (slower, no compile step)")
    return p


def _recipe_name(args: argparse.Namespace, kind: str) -> str:
    if kind == "v2":
        return args.variant or "robust"
    if args.variant is not None:
        raise HarnessError(f"--variant is for stage v2, not --stage {args.stage} (one recipe there)")
    return "global" if kind == "v3" else "hw"


def _overrides(args: argparse.Namespace, name: str, kind: str, head: dict | None) -> dict[str, Any]:
    """The recipe keys the flags replace (checked for the recipe they are given to)."""
    out: dict[str, Any] = {}
    robust_v2 = kind == "v2" and name == "robust"
    random_start = kind == "v2" and (name == "report" or (args.init is not None and args.init.lower() == "none"))
    if args.n_starts is not None:
        if not random_start or not 1 <= args.n_starts <= 100:
            raise HarnessError(f"--n-starts is for a stage-v2 run from a random policy (the report variant or --init "
                               f"none) and must be in [1, 100], got {args.n_starts}")
        out["n_starts"] = args.n_starts
    if kind != "v3" and (args.region_factor is not None or args.region_softness is not None):
        raise HarnessError("--region-factor and --region-softness are for --stage v3")
    if args.region_factor is not None:
        if not args.region_factor > 0:
            raise HarnessError(f"--region-factor must be positive, got {args.region_factor}")
        out["region_rho_factor"] = args.region_factor
    if args.region_softness is not None:
        if args.region_factor is None or not args.region_softness >= 0:
            raise HarnessError("--region-softness must be >= 0 and needs --region-factor")
        out["region_softness"] = args.region_softness
    if args.u_max is not None:
        if name == "report" or not 0.0 < args.u_max <= 6.0:
            where = "--stage v3 or the robust variant on v2" if kind != "hw" else "stage hw"
            raise HarnessError(f"--u-max is for {where} and must be in (0, 6] Nm, got {args.u_max}")
        out["u_max"] = args.u_max
    for flag, value, key in (("--horizon", args.horizon, "horizon"), ("--hold-mode", args.hold_mode, "hold_mode")):
        if value is not None:
            if not robust_v2:
                raise HarnessError(f"{flag} is for the robust variant on stage v2")
            out.setdefault("opt", {})[key] = value
    if args.horizon is not None and not 2 <= args.horizon <= 1000:
        raise HarnessError(f"--horizon must be an integer in [2, 1000], got {args.horizon}")
    if args.randomise is not None:
        if name not in ("robust", "hw"):
            raise HarnessError(f"--randomise is for the robust and hw recipes, not {name}")
        out["randomise"] = args.randomise
    if head is not None:
        if not robust_v2:
            raise HarnessError("--balance-head is for the robust variant on stage v2")
        out["balance_head"] = head
        if head["n_trials"] is not None:  # the head file may also set the run's trials and steps per trial
            out["n_trials"] = head["n_trials"]
        if head["steps"] is not None:
            out["steps"] = [head["steps"]]
    if args.budget is not None:
        if kind != "hw":
            raise HarnessError(f"--budget is for a robot (stage hw or a stage file of kind hw), not --stage {args.stage}")
        if not (args.budget > 0 and args.budget < float("inf")):
            raise HarnessError(f"--budget must be a positive number of seconds, got {args.budget:g}")
        out["robot_budget_s"] = args.budget
    if args.no_compile:
        out.setdefault("opt", {})["compile"] = False
    return out


def _init(args: argparse.Namespace, name: str) -> Any:
    """The initial policy of the run (None: a random one)."""
    spec = args.init
    if name == "report":
        if spec is not None:
            raise HarnessError("--init is for the robust, global and hw recipes (report starts from a random policy)")
        return None
    if spec is None:
        if name == "global":
            return None
        spec = f"trained_policies/{args.robot}" if name == "hw" else str(deployed_policy(args.robot, "mcpilco_report"))
    if spec.lower() == "none":
        return None
    return resolve_init(args.robot, spec, plain=name in ("global", "hw"))


def total_steps(rec: Any, init: Any) -> int:
    """The optimisation steps the recipe asks for (the bar's total; a trial that stops early leaves some out)."""
    steps = sum(rec.steps[min(k - 1, len(rec.steps) - 1)] for k in range(1, rec.n_trials + 1))
    if rec.n_starts > 1 and init is None:
        steps += rec.n_starts * rec.start_steps
    return steps


def _counted(bar: Any, desc: str, progress: Any, total: int, compiling: bool, log: Any) -> Any:
    """``progress`` with the bar's total, and the time before the first step (the first model fit and, with
    ``compiling``, torch's compilation) as its own step: the bar's clock, and so its ETA, start after it."""
    first = {"pending": True, "t0": time.perf_counter()}
    bar.total = total
    bar.set_description_str(f"{desc}: first model fit" + (" and torch compile (--no-compile skips it)"
                                                            if compiling else ""))

    def step(trial: int, k: int, J: float) -> None:
        if first["pending"]:
            first["pending"] = False
            log(f"first step after {time.perf_counter() - first['t0']:.0f} s (model fit"
                + (", torch compile)" if compiling else ")"))
            bar.set_description_str(desc)
            bar.reset(total=total)
        progress(trial, k, J)

    return step


def main(argv: Sequence[str] | None = None) -> None:
    """The command (module docstring). Training sets torch's process-wide settings (one thread, float64, the flush of
    subnormals as the recipe says); they are restored on return, so that ``main(argv)`` called in a process (the
    tests, a notebook) leaves no flushed subnormals behind (torch has no getter for that flag: back to its default,
    off)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    try:
        if args.seed < 0:
            raise HarnessError(f"--seed must be >= 0, got {args.seed}")
        stage = load_stage(args.stage)
        name = _recipe_name(args, stage.kind)
        if stage.kind == "hw" and args.robot not in stage.robots:
            raise HarnessError(f"--stage {args.stage} has no robot {args.robot} (valid: {', '.join(stage.robots)})")
        try:
            head = None if args.balance_head is None else load_head_config(args.balance_head)
        except HeadConfigError as err:
            raise HarnessError(f"--balance-head: {err}") from None
        from_file = overrides_file(args.settings, args.robot) if args.settings is not None else None
        rec = recipe(name, args.robot, from_file, _overrides(args, name, stage.kind, head))
        try:
            rec.particle_distribution()  # a bad file: before anything runs
        except HarnessError as err:
            raise HarnessError(f"--randomise: {err}") from None
        init = _init(args, name)
        if init is None and name == "hw" and rec.explore_seconds <= 0.0:
            raise HarnessError("--init none on a robot needs data before the first model: set explore_seconds > 0 "
                               "(--settings)")
        out = args.out or PROJECT_ROOT / "runs" / "train" / f"{args.robot}_{name}_seed{args.seed}"
        try:
            out.mkdir(parents=True, exist_ok=True)
            log_file = (out / "train.log").open("w")
        except OSError as err:
            raise HarnessError(f"--out '{out}': {err.strerror or err}") from None
    except (HarnessError, SettingsError, InitPolicyError) as err:
        _fail(err)
    command = "python -m controllers.mcpilco.train " + " ".join(shlex.quote(a) for a in argv)
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    try:
        torch.set_num_threads(1)
        torch.set_flush_denormal(rec.flush_subnormals)
        torch.set_default_dtype(torch.float64)
        with log_file:
            bar, log, progress = training_log(log_file, f"{args.robot} {name}")
            log(f"command: {command}")
            progress = _counted(bar, f"{args.robot} {name}", progress, total_steps(rec, init), rec.opt.compile, log)
            failed = None
            try:
                result = learn(rec, args.seed, init, out, log, progress, stage=stage)
            except RobotError as err:  # a budget without room for one trial, a stage without the robot: one line
                failed = err
            except KeyboardInterrupt:
                bar.close()
                log_file.write(f"{time.strftime('%H:%M:%S')} interrupted\n")
                print(f"interrupted: the finished trials are kept in {out / 'trials'} (log {out / 'train.log'}); "
                      "no policy.npz written", file=sys.stderr)
                sys.exit(130)
            finally:
                bar.close()
            if failed is not None:
                log(f"error: {failed}")
                _fail(failed)
            meta = training_record(rec, result, command, args.seed, init)
            write_outputs(out, result, meta)
            if name == "hw":
                write_deployment(out, args.robot, result, meta)
                log(f"deployment: {out / 'deployment.yml'} (robot time {result['interaction_seconds']:g} s)")
            log(f"saved {out / 'policy.npz'} (wall {meta['wall_time_s']:.0f} s, interaction {meta['interaction_s']:.1f} "
                f"s, of which this run {result['wall_seconds']:.0f} s, {result['interaction_seconds']:.1f} s; chosen "
                f"trial {result['chosen_trial']})")
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)
        torch.set_default_dtype(dtype)


def _fail(err: Exception) -> None:
    print(f"error: {str(err).splitlines()[0]}", file=sys.stderr)
    sys.exit(2)


if __name__ == "__main__":
    main()
