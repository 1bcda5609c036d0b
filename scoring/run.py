"""``python -m scoring.run``: score a controller on a robot (performance, robustness, plots), or score a trajectory.

    python -m scoring.run --controller mcpilco --robot pendubot
    python -m scoring.run --controller path/to/my_controller.py:CONTROLLER --robot acrobot --jobs 2
    python -m scoring.run --trajectory sim_swingup.csv --robot pendubot

Writes into ``--out`` (default ``results/<robot>/<controller>``): ``trajectory.csv`` (reference layout),
``scores.json``, ``robustness_runs.csv``, the robustness plots, ``timeseries.png`` and ``swingup.gif``; prints this
controller's scores next to the stored baseline results. Bad input: one-line error, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from simulator.errors import HarnessError

ROOT = Path(__file__).resolve().parents[1]
PERF_KEYS = ("swingup_success", "swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost",
             "realai_score")
ROB_KEYS = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation", "overall")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit status 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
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
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots and the GIF")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if (args.controller is None) == (args.trajectory is None):
        ap.error("give exactly one of --controller SPEC or --trajectory FILE.csv")
    if args.jobs < 0:
        ap.error("--jobs must be >= 0")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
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


def comparison_table(robot: str, label: str, scores: dict[str, Any]) -> str:
    """This controller next to the stored baseline results and the published ones."""
    import yaml

    from controllers.registry import BASELINES, is_available

    published = yaml.safe_load((ROOT / "leaderboard" / "published_v2.yml").read_text()).get(robot, {})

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


def score_controller(args: argparse.Namespace) -> int:
    from controllers.registry import load_controller_spec
    from scoring.performance import score_trajectory
    from scoring.robustness import sub_scores
    from scoring.runner import rows_to_csv, run_robustness
    from simulator.parameters import ModelParameters
    from simulator.simulate import SimConfig, simulate_batch
    from simulator.stage import load_stage
    from simulator.trajectory import write_atomic

    stage = load_stage(args.stage)
    params = ModelParameters.load(args.params) if args.params else stage.robot_parameters(args.robot)
    if args.params and args.robot not in stage.robots:
        stage.robot_parameters(args.robot)  # raises with the valid names
    label = controller_label(args.controller)
    out = Path(args.out) if args.out else Path("results") / args.robot / label
    jobs = args.jobs or os.cpu_count() or 1
    t_start = time.perf_counter()
    controller = load_controller_spec(args.controller, args.robot, params=params, stage=stage.name)
    out.mkdir(parents=True, exist_ok=True)
    scores: dict[str, Any] = {"robot": args.robot, "controller": label, "stage": stage.name, "seed": args.seed,
                              "performance": None, "robustness": None, "average": None}
    notes: list[str] = []
    traj = None
    if args.criteria in ("all", "performance"):
        nominal = simulate_batch(controller, params, config=SimConfig.from_stage(stage))
        traj = nominal.trajectory(0)
        traj.save_csv(out / "trajectory.csv")
        if nominal.failure[0] is not None:
            notes.append(f"nominal run failed: {nominal.failure[0]}")
            perf = {k: 0.0 for k in PERF_KEYS} | {"swingup_success": 0}
        else:
            perf = score_trajectory(traj, params, stage=stage.name)
        scores["performance"] = {k: perf[k] for k in PERF_KEYS}
    rows = None
    if args.criteria in ("all", "robustness"):
        rows = run_robustness(args.controller, args.robot, params, stage, args.seed, jobs,
                              checkpoint=out / ".checkpoint", controller=controller, progress_bar=not args.quiet)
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
    from simulator.parameters import ModelParameters
    from simulator.stage import load_stage

    stage = load_stage(args.stage)
    params = ModelParameters.load(args.params) if args.params else stage.robot_parameters(args.robot)
    perf = score_trajectory(args.trajectory, params, stage=stage.name)
    print(json.dumps(_json_safe({k: perf[k] for k in PERF_KEYS}), indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return score_file(args) if args.trajectory else score_controller(args)
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished robustness chunks are kept; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
