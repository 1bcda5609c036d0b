"""Train every policy file of an ``mcpilco`` deployment from nothing, with one command, and time it.

    python -m controllers.mcpilco.learning.pipeline --robot acrobot [--seed 0] [--out DIR] [--jobs 2] [--plan YAML] [--dry-run]

The plan (``pipeline.yml`` beside this module, one entry per robot) is a set of steps, each a
``python -m controllers.mcpilco.train`` run with its arguments, and the ``deploy.yml`` options whose files the
steps make. A step starts once the steps it comes ``after`` have finished; up to ``--jobs`` steps run at once (each
training run is single-threaded, so ``--jobs 2`` uses both cores of the development machine). Every step writes
``OUT/<step>/`` (its ``policy.npz``, ``policy.json``, ``train.log``, ``trials/``) and its console output to
``OUT/<step>/console.log``.

A step whose ``policy.json`` already records the step's command, and whose ``after`` steps are reused too, is not run again (a rerun after a failure or an
interruption keeps what was computed; ``deployment.json`` then says which steps were reused and its wall time is not
a fresh run's). A failing step stops the pipeline once the steps already running have finished (exit 1, naming the
step and its log); a bad plan or option is a one-line error with exit 2, and so is a second pipeline on an ``--out``
that a running one holds (:func:`scoring.api.open_out`'s lock; ``--dry-run`` writes nothing and takes no lock).

At the end, a ``choose: validation`` option takes the step's trial with the highest validation avg (the runs of
:mod:`controllers.mcpilco.learning.validate`, their own seed family) under ``deploy.yml``'s deployment with the pipeline's
other files, and ``OUT/deployment.json`` records the options, each step's command, wall time and interaction, the
whole pipeline's wall time and interaction (each step's own, so a shared initial policy counts once), the commit
and the command that scores the deployment.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from simulator.errors import HarnessError, PipelineError, StepFailed, YAMLInputError
from simulator.yaml_loader import load_yaml

ROOT = Path(__file__).resolve().parents[3]
PLAN_FILE = Path(__file__).with_name("pipeline.yml")
TRAIN_MODULE = "controllers.mcpilco.train"
#: the validation of ``choose: validation`` (the settings of the deployment rounds, docs/notebook/mcpilco/deployments.md)
CHOICE_VALIDATION = {"seed": 0, "n": 100, "n_perf": 100, "perf_spread": 0.01}


# ------------------------------------------------------------------------------------------------------- the plan
def load_plan(robot: str, path: Path = PLAN_FILE) -> dict[str, Any]:
    """The plan of ``robot`` from ``path``: ``{"steps": {name: {"args": [...], "after": [...], "module": str}},
    "deploy": {option: {"step": name, "file": str} | {"step": name, "choose": "validation"}}}``, checked (unknown
    keys, unknown or cyclic ``after``, options that are not policy files of ``deploy.yml``)."""
    try:
        raw = load_yaml(Path(path).read_text())
    except (OSError, YAMLInputError) as err:
        raise PipelineError(f"plan {path}: {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict) or robot not in raw:
        raise PipelineError(f"plan {path}: no entry for robot {robot!r}")
    entry = raw[robot]
    if not isinstance(entry, dict) or set(entry) != {"steps", "deploy"}:
        raise PipelineError(f"plan {path}: the {robot} entry must have exactly 'steps' and 'deploy'")
    steps_raw, deploy_raw = entry["steps"], entry["deploy"]
    if not isinstance(steps_raw, dict) or not steps_raw:
        raise PipelineError(f"plan {path}: {robot}.steps must be a non-empty mapping")
    steps: dict[str, dict[str, Any]] = {}
    for name, step in steps_raw.items():
        where = f"plan {path}: step {name!r}"
        if not isinstance(name, str) or not name.isidentifier():
            raise PipelineError(f"plan {path}: step name {name!r} must be a plain word")
        if not isinstance(step, dict) or not set(step) <= {"args", "after", "module"} or "args" not in step:
            raise PipelineError(f"{where} must be a mapping with args (and optionally after, module)")
        args, after = step["args"], step.get("after", [])
        if not isinstance(args, list) or not all(isinstance(a, (str, int, float)) and not isinstance(a, bool)
                                                 for a in args):
            raise PipelineError(f"{where}: args must be a list of strings")
        if "--out" in args:
            raise PipelineError(f"{where}: args must not set --out (every step writes OUT/<step>)")
        if not isinstance(after, list) or not all(a in steps_raw and a != name for a in after):
            raise PipelineError(f"{where}: after must list other steps of the plan, got {after!r}")
        module = step.get("module", TRAIN_MODULE)
        if not isinstance(module, str) or not all(p.isidentifier() for p in module.split(".")):
            raise PipelineError(f"{where}: module must be a dotted module name, got {module!r}")
        steps[name] = {"args": [str(a) for a in args], "after": list(after), "module": module}
    order(steps)  # raises on a cycle
    from controllers.registry import option_types

    types = option_types("mcpilco")
    if not isinstance(deploy_raw, dict) or not deploy_raw:
        raise PipelineError(f"plan {path}: {robot}.deploy must be a non-empty mapping")
    deploy: dict[str, dict[str, str]] = {}
    for option, spec in deploy_raw.items():
        where = f"plan {path}: deploy option {option!r}"
        if types.get(option) != "path":
            raise PipelineError(f"{where} is not a policy file option of deploy.yml")
        if (not isinstance(spec, dict) or spec.get("step") not in steps
                or set(spec) not in ({"step", "file"}, {"step", "choose"})
                or spec.get("choose", "validation") != "validation" or not isinstance(spec.get("file", ""), str)):
            raise PipelineError(f"{where} must be {{step: <a step>, file: <path>}} or "
                                "{step: <a step>, choose: validation}")
        deploy[option] = dict(spec)
    if sum("choose" in s for s in deploy.values()) > 1:
        raise PipelineError(f"plan {path}: at most one deploy option may be chosen by validation")
    return {"steps": steps, "deploy": deploy}


def order(steps: dict[str, dict[str, Any]]) -> list[str]:
    """The steps in an order in which each comes after its ``after`` steps (the plan's order where it can)."""
    done: list[str] = []
    left = list(steps)
    while left:
        ready = [s for s in left if all(a in done for a in steps[s]["after"])]
        if not ready:
            raise PipelineError(f"the plan's steps wait for each other: {', '.join(left)}")
        done.append(ready[0])
        left.remove(ready[0])
    return done


def step_argv(step: dict[str, Any], seed: int, out: Path) -> list[str]:
    """The step's arguments with ``{seed}`` and ``{out}`` filled in (:func:`commands` adds ``--out OUT/<step>``)."""
    return [a.replace("{seed}", str(seed)).replace("{out}", str(out)) for a in step["args"]]


def plan_lines(plan: dict[str, Any], seed: int, out: Path) -> list[str]:
    """What ``--dry-run`` prints: each step in order with its command, what it waits for and whether it would be
    reused, then the deploy options."""
    steps, lines = plan["steps"], []
    for name, (argv, reused) in commands(plan, seed, out).items():
        after = ", ".join(steps[name]["after"]) or "nothing"
        command = _command(steps[name]["module"], argv)
        lines.append(f"{name} (after {after}{'; finished, would be reused' if reused else ''}): {command}")
    for opt, spec in plan["deploy"].items():
        lines.append(f"deploy {opt}: {spec['step']}: {spec.get('file', 'the trial with the highest validation avg')}")
    return lines


def commands(plan: dict[str, Any], seed: int, out: Path) -> dict[str, tuple[list[str], bool]]:
    """Per step, in order: its arguments (``--out OUT/<step>`` added) and whether it is reused: its policy json
    records its command and every step it comes after is reused too (a step run again may write other inputs)."""
    steps, found = plan["steps"], {}
    for name in order(steps):
        argv = [*step_argv(steps[name], seed, out), "--out", str(out / name)]
        meta = _policy_json(out / name)
        reused = (meta is not None and meta.get("training_command") == _command(steps[name]["module"], argv)
                  and all(found[a][1] for a in steps[name]["after"]))
        found[name] = (argv, reused)
    return found


def _command(module: str, argv: Sequence[str]) -> str:
    # as controllers.mcpilco.train records it in the policy json (training_command)
    return f"python -m {module} " + " ".join(shlex.quote(a) for a in argv)


# ---------------------------------------------------------------------------------------------------- the steps
def run_steps(plan: dict[str, Any], seed: int, out: Path, jobs: int,
              log: Callable[[str], None] | None = None, status_every: float = 60.0) -> dict[str, dict[str, Any]]:
    """Run the plan's steps (up to ``jobs`` at once); returns per step its command, wall time [s], start and end [s
    after the pipeline's start], whether it was reused, and its policy json's own wall time and interaction.
    Raises :class:`StepFailed` after the running steps have finished if one fails; on Ctrl-C the running steps are
    stopped (the finished ones stay, and a rerun reuses them)."""
    log = log or _say
    steps = plan["steps"]
    found = commands(plan, seed, out)
    names = list(found)  # in order
    t0 = time.perf_counter()
    info: dict[str, dict[str, Any]] = {}
    running: dict[str, tuple[subprocess.Popen, Any, float]] = {}
    failed: list[tuple[str, int]] = []
    for name, (argv, reused) in found.items():
        info[name] = {"command": _command(steps[name]["module"], argv), "argv": argv}
        if reused:
            info[name].update(reused=True, start_s=None, end_s=None, wall_s=None)
            log(f"{name}: reused {out / name / 'policy.json'} (its command is the step's)")
    pending = [n for n in names if not info[n].get("reused")]

    def elapsed() -> float:
        return time.perf_counter() - t0

    try:
        _loop(steps, info, pending, running, failed, out, jobs, elapsed, log, status_every)
    except KeyboardInterrupt:
        for proc, _, _ in running.values():
            proc.terminate()
        for proc, console, _ in running.values():
            proc.wait()
            console.close()
        raise
    if failed:
        raise StepFailed(failed, out)
    for name in names:
        meta = _policy_json(out / name)
        if meta is None:
            raise StepFailed([(name, 0)], out, f"step {name!r} finished but wrote no {out / name / 'policy.json'}")
        own = meta.get("own_interaction_s", meta.get("interaction_s"))
        info[name].update(own_wall_time_s=meta.get("own_wall_time_s", meta.get("wall_time_s")),
                          interaction_s=None if own is None else float(own))
        del info[name]["argv"]
    return info


def _loop(steps, info, pending, running, failed, out, jobs, elapsed, log, status_every):
    """The schedule of :func:`run_steps`: start what is ready, collect what ended, and every ``status_every`` s a
    line with the last line of each running step's ``train.log``."""
    last_status = elapsed()
    while pending or running:
        for name in [n for n in pending if not failed]:
            if len(running) >= jobs:
                break
            if all(a not in pending and a not in running for a in steps[name]["after"]):
                (out / name).mkdir(parents=True, exist_ok=True)
                console = (out / name / "console.log").open("w")
                proc = subprocess.Popen([sys.executable, "-m", steps[name]["module"], *info[name]["argv"]], cwd=ROOT,
                                        stdout=console, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
                running[name] = (proc, console, elapsed())
                pending.remove(name)
                log(f"[{elapsed():6.0f} s] {name}: started: {info[name]['command']}")
        if failed and not running:
            break
        time.sleep(0.2)
        if running and elapsed() - last_status >= status_every:
            last_status = elapsed()
            log(f"[{last_status:6.0f} s] running: " + "; ".join(
                f"{n} ({_last_line(out / n / 'train.log')})" for n in running))
        for name, (proc, console, start) in list(running.items()):
            rc = proc.poll()
            if rc is None:
                continue
            console.close()
            del running[name]
            end = elapsed()
            info[name].update(reused=False, start_s=round(start, 1), end_s=round(end, 1), wall_s=round(end - start, 1))
            if rc != 0:
                failed.append((name, rc))
                log(f"[{end:6.0f} s] {name}: FAILED (exit {rc}); see {out / name / 'console.log'}")
            else:
                log(f"[{end:6.0f} s] {name}: finished in {end - start:.0f} s")


def _say(line: str) -> None:
    print(line, flush=True)  # flushed: the lines of a long run show at once in a log file too


def _last_line(path: Path) -> str:
    try:
        lines = path.read_text().strip().splitlines()
    except OSError:
        return "starting"
    return lines[-1][9:] if lines else "starting"  # without the log's time stamp


def _policy_json(folder: Path) -> dict[str, Any] | None:
    try:
        meta = json.loads((folder / "policy.json").read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and (folder / "policy.npz").is_file() else None


# ------------------------------------------------------------------------------------------------- the choice
def trial_files(folder: Path) -> list[Path]:
    """``trials/trial_k.npz`` of a step with k >= 1, in the order of k."""
    found = [(int(p.stem.split("_")[1]), p) for p in (folder / "trials").glob("trial_*.npz")
             if p.stem.split("_")[1].isdigit()]
    return [p for k, p in sorted(found) if k >= 1]


def choose_by_validation(robot: str, candidates: Sequence[Path], option: str, fixed: dict[str, str],
                         seed: int = 0, n: int = 100, n_perf: int = 100, perf_spread: float = 0.01,
                         log: Callable[[str], None] | None = None) -> tuple[Path, list[dict[str, Any]]]:
    """The candidate file for ``option`` with the highest validation avg (the first of equals) under deploy.yml's
    ``mcpilco`` deployment with ``fixed`` options replaced; returns it and the table (one row per candidate)."""
    from controllers.mcpilco.deployment import deploy
    from controllers.mcpilco.learning.validate import FAMILIES, evaluate, validation_runs
    from controllers.registry import controller_config
    from simulator.stage import load_stage

    log = log or _say
    if not candidates:
        raise PipelineError(f"no candidate files for {option}")
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = validation_runs(stage, params, n, n_perf, seed, perf_spread)
    table = []
    for path in candidates:
        cfg = {**controller_config("mcpilco", robot), **fixed, option: str(path)}
        res = evaluate(lambda cfg=cfg: deploy.build(robot, params, cfg), runs, stage)
        table.append({option: _rel(path), **{k: res[k] for k in ("perf", "perf_success", "rob", *FAMILIES, "avg")}})
        log(f"validation {option} = {_rel(path)}: perf {res['perf']:.3f} rob {res['rob']:.3f} avg {res['avg']:.3f}")
    best = max(range(len(table)), key=lambda i: (table[i]["avg"], -i))
    return Path(candidates[best]), table


def _rel(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


# ------------------------------------------------------------------------------------------------- the command
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controllers.mcpilco.learning.pipeline",
                                     description="Train every policy file of an mcpilco deployment (pipeline.yml), "
                                     "choose by validation, and record the wall time and interaction.")
    parser.add_argument("--robot", required=True, choices=("acrobot", "pendubot"))
    parser.add_argument("--seed", type=int, default=0, help="every training step's seed (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/pipeline/<robot>_seed<N>)")
    parser.add_argument("--jobs", type=int, default=2, help="steps at once (default 2: the development machine's cores)")
    parser.add_argument("--plan", type=Path, default=PLAN_FILE, help="the plan YAML (default: pipeline.yml)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the steps (in order, with what they wait for and whether a finished step would be "
                        "reused) and the deploy options, and run nothing")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    try:
        if args.seed < 0:
            raise PipelineError(f"--seed must be >= 0, got {args.seed}")
        if args.jobs < 1:
            raise PipelineError(f"--jobs must be >= 1, got {args.jobs}")
        plan = load_plan(args.robot, args.plan)
        out = (args.out or ROOT / "runs" / "pipeline" / f"{args.robot}_seed{args.seed}").resolve()
        if out.exists() and not out.is_dir():
            raise PipelineError(f"--out {out} is a file, not a folder")
        if not args.dry_run:
            from scoring.api import open_out

            try:  # created and locked for the whole run: a second pipeline on the same folder is refused
                lock = open_out(out, "controllers.mcpilco.learning.pipeline")  # noqa: F841 - held until the process ends
            except HarnessError as err:
                raise PipelineError(str(err)) from None
    except PipelineError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.dry_run:
        for line in plan_lines(plan, args.seed, out):
            print(line)
        return 0
    try:
        steps = run_steps(plan, args.seed, out, args.jobs)
    except StepFailed as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: the running steps were stopped; the finished ones are kept in {out} and a rerun of the "
              "same command reuses them", file=sys.stderr)
        return 130
    fixed = {opt: _rel(out / spec["step"] / spec["file"]) for opt, spec in plan["deploy"].items() if "file" in spec}
    for opt, path in fixed.items():
        if not (ROOT / path).is_file():  # _rel: relative to ROOT, or absolute
            print(f"error: step {plan['deploy'][opt]['step']!r} wrote no {path} (deploy option {opt})", file=sys.stderr)
            return 1
    options, choice = dict(fixed), None
    for opt, spec in plan["deploy"].items():
        if "choose" in spec:
            t_choice = time.perf_counter()
            try:
                best, table = choose_by_validation(args.robot, trial_files(out / spec["step"]), opt, fixed,
                                                   **CHOICE_VALIDATION)
            except PipelineError as err:
                print(f"error: {err}", file=sys.stderr)
                return 1
            options[opt] = _rel(best)
            choice = {"option": opt, "rule": "highest validation avg", **CHOICE_VALIDATION, "table": table,
                      "chosen": _rel(best), "seconds": round(time.perf_counter() - t_choice, 1)}
    from controllers.mcpilco.learning.records import git_commit

    wall = time.perf_counter() - t0
    interaction = sum(s["interaction_s"] or 0.0 for s in steps.values())
    record = {
        "robot": args.robot, "seed": args.seed, "jobs": args.jobs,
        "command": "python -m controllers.mcpilco.learning.pipeline " + " ".join(shlex.quote(a) for a in
                                                                        (argv if argv is not None else sys.argv[1:])),
        "commit": git_commit(),
        "plan": _rel(args.plan),
        "fresh": not any(s["reused"] for s in steps.values()),
        "wall_time_s": round(wall, 1),
        "interaction_s": interaction,
        "steps": steps,
        "choice": choice,
        "deploy": options,
        "scoring_command": f"python -m scoring.run --controller mcpilco --robot {args.robot} "
        + " ".join(f"--set {k}={shlex.quote(v)}" for k, v in options.items()),
    }
    (out / "deployment.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"deployment: {json.dumps(options)}")
    print(f"wall {wall / 60:.1f} min ({'fresh' if record['fresh'] else 'with reused steps'}), "
          f"interaction {interaction:.1f} s; {out / 'deployment.json'}")
    print(f"score it: {record['scoring_command']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
