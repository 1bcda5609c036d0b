"""``python -m scoring.run``: score a controller on a robot (performance, robustness, plots), or score a trajectory.

    python -m scoring.run --controller mcpilco --robot pendubot
    python -m scoring.run --controller path/to/my_controller.py:CONTROLLER --robot acrobot --jobs 2
    python -m scoring.run --controller mcpilco --robot pendubot --seeds 0-4
    python -m scoring.run --controller tvlqr --robot acrobot --scheduler local:2
    python -m scoring.run --trajectory sim_swingup.csv --robot pendubot
    python -m scoring.run --controller mcpilco --robot pendubot --set policy=my/policy.npz --set rho_factor=1
    python -m scoring.run --list

Writes into ``--out`` (default ``results/<robot>/<controller>``): ``trajectory.csv`` (reference layout),
``scores.json``, ``robustness_runs.csv``, the robustness plots, ``timeseries.png`` and ``swingup.gif`` (stages v3
and hw: their own tables and plots); prints this controller's scores next to the stored results and the published
rows of the same stage (``scoring.comparison``), on every stage. Bad input: one-line error, exit status 2. A thin layer
over :func:`scoring.evaluate` and :func:`scoring.score_trajectory`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from simulator.common import HarnessError, one_line
from simulator.errors import ControllerFaultWarning

if TYPE_CHECKING:
    from simulator.stage import Stage

# re-exported for earlier users of scoring.run; imported on first use, so that the fork server starts first
_FROM_API = ("FINAL_OUTPUTS", "PERF_KEYS", "ROB_KEYS", "RUN_MARKER", "clear_stale_outputs", "controller_label",
             "json_safe", "open_out", "parse_seeds")


def __getattr__(name: str) -> Any:
    if name in _FROM_API:
        from scoring import api

        return getattr(api, name)
    raise AttributeError(f"module 'scoring.run' has no attribute {name!r}")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit status 2
        print(f"{self.prog}: error: {one_line(message)}", file=sys.stderr)
        sys.exit(2)


def _choices() -> tuple[list[str], list[str]]:
    from simulator.stage import available_stages, load_stage

    return list(load_stage("v2").robots), available_stages()


def list_controllers() -> str:
    from controllers.registry import CONTROLLERS, is_available

    width = max(len(n) for n in CONTROLLERS)
    lines = [f"{name:<{width}}  {desc}" + ("" if is_available(name) else " (not implemented yet)")
             for name, (_, desc) in CONTROLLERS.items()]
    own = ("or your own: path/to/file.py:NAME (an object with get_control(t, x), the reference's "
           "get_control_output(x, t), or a factory of the robot name)")
    return "\n".join([*lines, "", own])


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    robots, stages = _choices()
    ap = _Parser(prog="python -m scoring.run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", help="registered name (see --list) or path/to/file.py:NAME")
    ap.add_argument("--trajectory", help="score an existing trajectory CSV (performance only), print JSON")
    ap.add_argument("--list", action="store_true", help="print the registered controllers and exit")
    ap.add_argument("--robot", help=f"one of: {', '.join(robots)}")
    ap.add_argument("--criteria", choices=["all", "performance", "robustness"], default="all")
    ap.add_argument("--out", help="output folder (default results/<robot>/<controller>)")
    ap.add_argument("--seed", type=int, default=None, help="root seed of the robustness runs (default 0)")
    ap.add_argument("--seeds", default=None, metavar="SEEDS",
                    help="several root seeds, e.g. 0-9 or 0,3,7: the deterministic sweeps run once, the noise and "
                         "perturbation sweeps per seed; scores.json adds per_seed and mean/std/min/max")
    ap.add_argument("--jobs", type=int, default=0, help="worker processes (default: all cores)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the chunks on Dask: local or local:N (a LocalCluster of N worker processes) or a "
                         "scheduler address tcp://HOST:8786 (default: the embedded process pool)")
    ap.add_argument("--params", help="model_parameters.yml replacing the stage's nominal plant")
    ap.add_argument("--stage", default="v2", help=f"one of: {', '.join(stages)}, or a stage .yml file (default v2)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="change an option of a registered controller (repeatable; types in the controller's YAML)")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots and the GIF")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--allow-failure", action="store_true",
                    help="exit 0 even when the nominal run failed in the controller (default: exit 3)")
    for what, default, text in (("load", 120, "import and construction of a user's controller file"),
                                ("reset", 60, "one reset of a batch of runs"),
                                ("step", 10, "one control step of a batch of runs")):
        ap.add_argument(f"--{what}-timeout", type=float, default=float(default), metavar="SECONDS",
                        help=f"time limit of {text} (default {default} s); past it the runs fail 'timed out'")
    args = ap.parse_args(argv)
    if args.list:
        return args
    if args.robot is None:
        ap.error(f"the following arguments are required: --robot (one of: {', '.join(robots)})")
    if (args.controller is None) == (args.trajectory is None):
        ap.error("give exactly one of --controller SPEC or --trajectory FILE.csv")
    if args.jobs < 0:
        ap.error("--jobs must be >= 0")
    if args.out is not None and not args.out.strip():
        ap.error("--out: an empty folder name (leave the flag out for the default results/<robot>/<controller>)")
    for what in ("load", "reset", "step"):
        value = getattr(args, f"{what}_timeout")
        if not 0 < value <= 86400:  # NaN too
            ap.error(f"--{what}-timeout must be in (0, 86400] seconds, got {value:g}")
    if args.seed is not None and args.seeds is not None:
        ap.error("give --seed N or --seeds LIST, not both")
    if args.seed is not None and args.seed < 0:
        ap.error("--seed must be >= 0")
    from scoring.api import parse_seeds

    try:
        args.seed_list = parse_seeds(args.seeds) if args.seeds is not None else [args.seed or 0]
    except HarnessError as err:
        ap.error(str(err))
    if args.overrides and args.trajectory:
        ap.error("--set changes a controller's options; it does not apply to --trajectory")
    if args.scheduler is not None and args.trajectory:
        ap.error("--scheduler runs a controller's benchmark; it does not apply to --trajectory")
    return args


def score_stage(args: argparse.Namespace, stage: Stage, out: Path) -> int:
    """Stages v3 and hw (no robustness sweeps): scoring/stages_cli.py."""
    from scoring.api import evaluate
    from scoring.comparison import comparison_table

    if args.params:
        raise HarnessError(f"--params does not apply to stage {stage.name} (kind {stage.kind}): its plant is "
                           "defined by the stage file; copy and edit that instead")
    if args.criteria != "all":
        raise HarnessError(f"--criteria does not apply to stage {stage.name} (kind {stage.kind})")
    if args.scheduler is not None:
        raise HarnessError(f"--scheduler does not apply to stage {stage.name} (kind {stage.kind}) yet")
    t_start = time.perf_counter()
    ev = evaluate(args.controller, args.robot, stage=args.stage, seeds=args.seed_list, out=out,
                  progress=not args.quiet, overrides=args.overrides, plots=not args.no_plots)
    scores = ev.scores
    print(comparison_table(args.robot, ev.controller, scores))
    part = scores[stage.kind]
    if stage.kind == "v3":
        print(f"stage {stage.name}: score (uptime / {stage.t_final:g} s) {part['score_mean']:.3f} ± "
              f"{part['score_std']:.3f} over {len(scores['seeds']) * part['repetitions']} runs "
              f"[{part['score_min']:.3f}, {part['score_max']:.3f}], swing-ups {part['swingups_mean']:.1f} per run, "
              f"controller passive-joint limit {part['controller_passive_limit']:g} Nm")
        from scoring.v3 import recovery_text

        print(f"  control segments: {recovery_text(part)}")
    else:
        print(f"stage {stage.name}: {part['successes']}/{part['n_experiments']} successful experiments, "
              f"best {part['best']:.3f}, mean {part['mean']:.3f}")
    print(f"wrote {out}/ in {time.perf_counter() - t_start:.1f} s")
    return 0


def score_controller(args: argparse.Namespace) -> int:
    from scoring.api import ROB_KEYS, controller_label, evaluate
    from scoring.comparison import comparison_table
    from simulator.stage import load_stage

    label = controller_label(args.controller)
    out = Path(args.out) if args.out else Path("results") / args.robot / label
    stage = load_stage(args.stage)
    if stage.kind in ("v3", "hw"):
        return score_stage(args, stage, out)
    t_start = time.perf_counter()
    from controllers.sandbox import Limits

    limits = Limits(load=args.load_timeout, reset=args.reset_timeout, step=args.step_timeout)
    with warnings.catch_warnings(record=True) as caught:  # the API's warnings, shown as one line each on stderr
        warnings.simplefilter("always", ControllerFaultWarning)
        ev = evaluate(args.controller, args.robot, stage=args.stage, criteria=args.criteria, seeds=args.seed_list,
                      jobs=args.jobs or os.cpu_count() or 1, out=out, params=args.params, scheduler=args.scheduler,
                      progress=not args.quiet, overrides=args.overrides, plots=not args.no_plots, limits=limits)
    elapsed = time.perf_counter() - t_start
    print(comparison_table(args.robot, label, ev.scores))
    for w in caught:
        print(f"warning: {one_line(w.message)}", file=sys.stderr)
    for note in ev.notes:
        if not any(str(w.message) == note for w in caught):
            print(f"note: {note}")
    if ev.performance:
        p = ev.performance
        print(f"performance: success {p['swingup_success']}, swing-up {p['swingup_time']:.3f} s, "
              f"energy {p['energy']:.3f} J, RealAI {p['realai_score']:.4f}")
    if ev.robustness:
        if len(ev.seeds) > 1:
            print(f"robustness over {len(ev.seeds)} seeds (mean ± std [min, max]): " + ", ".join(
                f"{k} {ev.mean[k]:.3f} ± {ev.std[k]:.3f} [{ev.min[k]:.3f}, {ev.max[k]:.3f}]" for k in ROB_KEYS))
            print(f"simulated {ev.simulated} robustness runs (deterministic sweeps once for all seeds)")
        else:
            print("robustness: " + ", ".join(f"{k} {v:.3f}" for k, v in ev.robustness.items()))
    print(f"wrote {out}/ in {elapsed:.1f} s")
    if ev.scores.get("nominal_failure") and not args.allow_failure:
        print("error: the nominal run failed in the controller (see the warning above); the results are written; "
              "--allow-failure exits 0", file=sys.stderr)
        return 3
    return 0


def score_file(args: argparse.Namespace) -> int:
    import json

    from scoring.api import score_trajectory

    perf = score_trajectory(args.trajectory, args.robot, stage=args.stage, params=args.params)
    print(json.dumps(perf, indent=2))
    return 0


def _start_workers_early(argv: list[str]) -> None:
    """A benchmark on the embedded worker pool (a user's ``file.py:NAME``, or ``--jobs`` > 1 with robustness runs):
    its fork server starts loading the simulation modules now, before this process's own imports and the checks
    of its flags (a command that then fails only started it for nothing). Reads just the flags that decide it."""
    ap = argparse.ArgumentParser(add_help=False)
    for flag in ("--controller", "--trajectory", "--scheduler", "--jobs", "--criteria", "--stage"):
        ap.add_argument(flag)
    ap.add_argument("--list", action="store_true")
    if "-h" in argv or "--help" in argv:
        return
    try:
        args, _ = ap.parse_known_args(argv)
        jobs = int(args.jobs) if args.jobs is not None else 0
    except (SystemExit, ValueError):
        return
    if not args.controller or args.list or args.trajectory or args.scheduler or (args.stage or "v2") != "v2":
        return
    file_spec = ":" in args.controller and args.controller.split(":", 1)[0].endswith(".py")  # registry.is_file_spec
    if file_spec or (args.criteria != "performance" and (jobs or os.cpu_count() or 1) > 1):
        from scoring.pool import start_fork_server

        start_fork_server()


def main(argv: list[str] | None = None) -> int:
    _start_workers_early(sys.argv[1:] if argv is None else argv)
    try:
        args = parse_args(argv)
    except SystemExit as done:  # a bad flag (one line, status 2) or --help (status 0): returned, not raised
        return done.code if isinstance(done.code, int) else 2
    try:
        if args.list:
            print(list_controllers())
            return 0
        return score_file(args) if args.trajectory else score_controller(args)
    except HarnessError as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished robustness chunks are kept; rerun the same command to resume", file=sys.stderr)
        return 130
    except Exception as err:  # a bug of ours: one line (DPBENCH_DEBUG=1 shows the traceback)
        if os.environ.get("DPBENCH_DEBUG"):
            raise
        text = one_line(f"{type(err).__name__}: {err}")
        print(f"internal error: {text} (please report it; DPBENCH_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
