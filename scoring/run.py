"""``python -m scoring.run``: score a controller on a robot (performance, robustness, plots), or score a trajectory.

    python -m scoring.run --controller mcpilco --robot pendubot
    python -m scoring.run --controller path/to/my_controller.py:CONTROLLER --robot acrobot --jobs 2
    python -m scoring.run --trajectory sim_swingup.csv --robot pendubot
    python -m scoring.run --controller mcpilco --robot pendubot --set policy=my/policy.npz --set rho_factor=1

Writes into ``--out`` (default ``results/<robot>/<controller>``): ``trajectory.csv`` (reference layout),
``scores.json``, ``robustness_runs.csv``, the robustness plots, ``timeseries.png`` and ``swingup.gif``; prints this
controller's scores next to the stored baseline results. Bad input: one-line error, exit status 2.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from simulator.common import HarnessError, one_line

ROOT = Path(__file__).resolve().parents[1]
PERF_KEYS = ("swingup_success", "swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost",
             "realai_score")
ROB_KEYS = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation", "overall")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit status 2
        print(f"{self.prog}: error: {one_line(message)}", file=sys.stderr)
        sys.exit(2)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = _Parser(prog="python -m scoring.run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", help="registered name (see --list) or path/to/file.py:NAME")
    ap.add_argument("--trajectory", help="score an existing trajectory CSV (performance only), print JSON")
    ap.add_argument("--robot", required=True, help="pendubot or acrobot")
    ap.add_argument("--criteria", choices=["all", "performance", "robustness"], default="all")
    ap.add_argument("--out", help="output folder (default results/<robot>/<controller>)")
    ap.add_argument("--seed", type=int, default=0, help="root seed of the robustness runs (default 0)")
    ap.add_argument("--jobs", type=int, default=0, help="worker processes (default: all cores)")
    ap.add_argument("--params", help="model_parameters.yml replacing the stage's nominal plant")
    ap.add_argument("--stage", default="v2")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="change an option of a registered controller (repeatable; types in the controller's YAML)")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots and the GIF")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if (args.controller is None) == (args.trajectory is None):
        ap.error("give exactly one of --controller SPEC or --trajectory FILE.csv")
    if args.jobs < 0:
        ap.error("--jobs must be >= 0")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
    if args.overrides and args.trajectory:
        ap.error("--set changes a controller's options; it does not apply to --trajectory")
    return args


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if hasattr(value, "item"):
        return _json_safe(value.item())
    return value


def controller_label(spec: str) -> str:
    if ":" in spec and spec.split(":", 1)[0].endswith(".py"):
        path, name = spec.rsplit(":", 1)
        return f"{Path(path).stem}.{name}"
    return spec


def stored_scores(robot: str, name: str) -> dict[str, Any] | None:
    path = ROOT / "leaderboard" / "results" / robot / name / "scores.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None
    return None


@functools.cache
def _published() -> dict[str, Any]:
    import yaml

    return yaml.safe_load((ROOT / "leaderboard" / "published_v2.yml").read_text()) or {}


def comparison_table(robot: str, label: str, scores: dict[str, Any]) -> str:
    """This controller next to the stored baseline results and the published ones."""

    from controllers.registry import BASELINES, is_available

    published = _published().get(robot, {})

    def fmt(v: Any) -> str:
        return "   -  " if v is None else f"{v:6.3f}"

    lines = [f"{'controller':<28} {'perf.':>6} {'rob.':>6} {'avg.':>6}   source"]
    perf = (scores.get("performance") or {}).get("realai_score")
    rob = (scores.get("robustness") or {}).get("overall")
    lines.append(f"{label:<28} {fmt(perf)} {fmt(rob)} {fmt(scores.get('average'))}   this run")
    for name in BASELINES:
        if name == label:
            continue
        stored = stored_scores(robot, name)
        if stored is not None:
            p = (stored.get("performance") or {}).get("realai_score")
            r = (stored.get("robustness") or {}).get("overall")
            lines.append(f"{name:<28} {fmt(p)} {fmt(r)} {fmt(stored.get('average'))}   ours (stored, seed {stored.get('seed')})")
        else:
            state = "not computed (python -m leaderboard.build)" if is_available(name) else "not implemented yet"
            lines.append(f"{name:<28} {fmt(None)} {fmt(None)} {fmt(None)}   ours: {state}")
    for name, row in published.items():
        avg = (row["performance"] + row["robustness"]) / 2
        lines.append(f"{name + ' (published)':<28} {fmt(row['performance'])} {fmt(row['robustness'])} {fmt(avg)}   reference v2")
    return "\n".join(lines)


#: the final outputs of a run in --out (removed when a run with another fingerprint starts there)
FINAL_OUTPUTS = ("trajectory.csv", "scores.json", "robustness_runs.csv", "model_robustness.png",
                 "meas_noise_robustness.png", "u_noise_robustness.png", "u_responsivenesses.png",
                 "delay_robustness.png", "score_plot.png", "timeseries.png", "swingup.gif")
RUN_MARKER = ".run.json"


def open_out(out: Path) -> Any:
    """Create ``out`` and take its lock (held until the process ends): a second concurrent run is an error."""
    import fcntl

    if out.exists() and not out.is_dir():
        raise HarnessError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / ".lock", "a+")  # noqa: SIM115 - held for the whole run
    except OSError as err:
        raise HarnessError(f"--out {out}: cannot write there ({err.strerror or err})") from None
    if not os.access(out, os.W_OK):
        raise HarnessError(f"--out {out}: cannot write there (permission denied)")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.seek(0)
        pid = lock.read().strip() or "?"
        lock.close()
        raise HarnessError(f"--out {out}: another scoring.run (pid {pid}) is writing there; wait for it or use "
                           "another --out") from None
    lock.seek(0)
    lock.truncate()
    lock.write(str(os.getpid()))
    lock.flush()
    return lock


def clear_stale_outputs(out: Path, fp_hash: str, criteria: str) -> None:
    """Remove the final outputs of an earlier run with another fingerprint (or other criteria) from ``out`` and
    record this run's fingerprint. (The checkpoint verifies itself chunk by chunk, see :mod:`scoring.runner`.)"""
    from simulator.common import write_atomic

    marker = out / RUN_MARKER
    try:
        old = json.loads(marker.read_text())
        old = old if isinstance(old, dict) else {}
    except (OSError, ValueError):
        old = {}
    if old.get("fingerprint") != fp_hash or old.get("criteria") != criteria:
        present = [name for name in FINAL_OUTPUTS if (out / name).exists()]
        for name in present:
            (out / name).unlink()
        if present:
            print(f"note: removed {len(present)} outputs of an earlier run with other inputs from {out}/",
                  file=sys.stderr)
    write_atomic(marker, json.dumps({"fingerprint": fp_hash, "criteria": criteria}) + "\n")


def load_params(args: argparse.Namespace, stage: Any) -> Any:
    """The nominal plant: the stage's robot, or ``--params`` (which must fit the robot's actuation)."""
    from simulator.common import ParameterError
    from simulator.parameters import ModelParameters

    default = stage.robot_parameters(args.robot)  # raises with the valid robot names
    if not args.params:
        return default
    params = ModelParameters.load(args.params)
    if params.actuation != default.actuation:
        raise ParameterError(
            f"{args.params}: torque limits tl1={params.tl1:g}, tl2={params.tl2:g} make {_article(params.robot)}, "
            f"not {_article(args.robot)} (the {args.robot} has tl1={default.tl1:g}, tl2={default.tl2:g})")
    return params


def _article(robot: str) -> str:
    return {"full": "a fully actuated robot", "acrobot": "an acrobot"}.get(robot, f"a {robot}")


def score_controller(args: argparse.Namespace) -> int:
    from scoring.runner import Benchmark, fingerprint_hash
    from simulator.stage import load_stage

    stage = load_stage(args.stage)
    params = load_params(args, stage)
    label = controller_label(args.controller)
    out = Path(args.out) if args.out else Path("results") / args.robot / label
    jobs = args.jobs or os.cpu_count() or 1
    t_start = time.perf_counter()
    lock = open_out(out)
    try:
        with Benchmark(args.controller, args.robot, params, stage, args.seed, jobs, overrides=args.overrides,
                       progress_bar=not args.quiet) as bench:
            bench.prepare()
            clear_stale_outputs(out, fingerprint_hash(bench.fingerprint()), args.criteria)
            return _score(args, bench, stage, params, label, out, t_start)
    finally:
        lock.close()


def _score(args: argparse.Namespace, bench: Any, stage: Any, params: Any, label: str, out: Path, t_start: float) -> int:
    from scoring.performance import score_trajectory
    from scoring.robustness import sub_scores
    from scoring.runner import rows_to_csv
    from simulator.common import write_atomic

    scores: dict[str, Any] = {"robot": args.robot, "controller": label, "stage": stage.name, "seed": args.seed,
                              "performance": None, "robustness": None, "average": None}
    if bench.overrides:
        scores["set"] = bench.overrides
    notes: list[str] = []
    traj = None
    if args.criteria in ("all", "performance"):
        nominal, failure = bench.nominal()
        if nominal is not None:
            traj = nominal.trajectory(0)
            traj.save_csv(out / "trajectory.csv")
        if failure is not None:
            notes.append(f"nominal run failed: {failure}")
            scores["nominal_failure"] = failure
            perf = {k: 0.0 for k in PERF_KEYS} | {"swingup_success": 0}
        else:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged run scores inf, shown as null
                perf = score_trajectory(traj, params, stage=stage.source)
        scores["performance"] = {k: perf[k] for k in PERF_KEYS}
    rows = None
    if args.criteria in ("all", "robustness"):
        rows = bench.robustness(out / ".checkpoint")
        write_atomic(out / "robustness_runs.csv", rows_to_csv(rows))
        shutil.rmtree(out / ".checkpoint", ignore_errors=True)  # complete: the checkpoints have done their job
        scores["robustness"] = sub_scores(rows, stage)
        failed = [r for r in rows if r["failure"]]
        if failed:
            reasons: dict[str, int] = {}
            for r in failed:
                reason = r["failure"].split(": ", 1)[-1]
                reasons[reason] = reasons.get(reason, 0) + 1
            top = "; ".join(f"{n}x {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:3])
            notes.append(f"{len(failed)} of {len(rows)} robustness runs failed in the controller ({top})")
    if scores["performance"] and scores["robustness"]:
        scores["average"] = 0.5 * (scores["performance"]["realai_score"] + scores["robustness"]["overall"])
    write_atomic(out / "scores.json", json.dumps(_json_safe(scores), indent=2) + "\n")
    if not args.no_plots:
        import pandas as pd

        from scoring.animation import animate_swingup
        from scoring.plots import plot_robustness, plot_timeseries

        if rows is not None:
            plot_robustness(pd.DataFrame(rows), scores["robustness"], params, out)
        if traj is not None:
            plot_timeseries(traj, params, out / "timeseries.png")
            animate_swingup(traj, params, out / "swingup.gif")
    elapsed = time.perf_counter() - t_start
    print(comparison_table(args.robot, label, scores))
    for note in notes:
        print(f"note: {note}")
    if scores["performance"]:
        p = scores["performance"]
        print(f"performance: success {p['swingup_success']}, swing-up {p['swingup_time']:.3f} s, "
              f"energy {p['energy']:.3f} J, RealAI {p['realai_score']:.4f}")
    if scores["robustness"]:
        print("robustness: " + ", ".join(f"{k} {v:.3f}" for k, v in scores["robustness"].items()))
    print(f"wrote {out}/ in {elapsed:.1f} s")
    return 0


def score_file(args: argparse.Namespace) -> int:
    from scoring.performance import score_trajectory
    from simulator.stage import load_stage
    from simulator.trajectory import read_trajectory_csv

    stage = load_stage(args.stage)
    params = load_params(args, stage)
    traj = read_trajectory_csv(args.trajectory)
    if traj.T[-1] < 0.99 * stage.t_final:
        print(f"warning: {args.trajectory} ends at t = {traj.T[-1]:g} s, before the stage's {stage.t_final:g} s: "
              "scored as it is (a run shorter than the stage never counts as swung up, as in the reference)",
              file=sys.stderr)
    with np.errstate(over="ignore", invalid="ignore"):  # huge values give inf criteria, shown as null
        perf = score_trajectory(traj, params, stage=stage.source)
    print(json.dumps(_json_safe({k: perf[k] for k in PERF_KEYS}), indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except SystemExit as done:  # a bad flag (one line, status 2) or --help (status 0): returned, not raised
        return done.code if isinstance(done.code, int) else 2
    try:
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
